//! The malformed corpus: every file in `tests/malformed/` has one problem (its header says
//! which, and how many diagnostics it must produce). Each must fail with located diagnostics
//! whose rendering is pinned by an insta snapshot. New files are picked up automatically.

use model_spec::{Diagnostics, parse_str};
use std::path::PathBuf;

fn corpus() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/malformed");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

/// The `# diagnostics: N` header line.
fn expected_count(source: &str) -> usize {
    source
        .lines()
        .find_map(|l| l.strip_prefix("# diagnostics: "))
        .and_then(|n| n.trim().parse().ok())
        .expect("each malformed spec states `# diagnostics: N` in its header")
}

/// Every diagnostic points inside the file: a real line, a column within it (or just after
/// its last character), a span inside the source.
fn assert_located(d: &Diagnostics, source: &str) {
    assert!(!d.is_empty());
    let lines: Vec<&str> = source.split('\n').collect();
    for diag in d {
        assert!(
            diag.line >= 1 && diag.line <= lines.len(),
            "{}",
            diag.one_line()
        );
        let width = lines[diag.line - 1].chars().count();
        assert!(
            diag.col >= 1 && diag.col <= width + 1,
            "{}",
            diag.one_line()
        );
        assert!(diag.span.start <= diag.span.end && diag.span.end <= source.len());
        assert!(
            !diag.message.contains('\n'),
            "one-line message: {}",
            diag.message
        );
        let one = diag.one_line();
        assert!(one.starts_with(&format!(
            "{}:{}:{}: error: ",
            diag.file, diag.line, diag.col
        )));
    }
}

#[test]
fn malformed_corpus_is_large_enough() {
    assert!(corpus().len() >= 25, "{} files", corpus().len());
}

#[test]
fn every_malformed_spec_fails_with_located_diagnostics() {
    let mut failures = Vec::new();
    for path in corpus() {
        let source = std::fs::read_to_string(&path).unwrap();
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        let file = format!("tests/malformed/{stem}.toml");
        let diagnostics = match parse_str(&source, &file) {
            Ok(_) => {
                failures.push(format!("{stem}: parsed without error"));
                continue;
            }
            Err(d) => d,
        };
        assert_located(&diagnostics, &source);
        let want = expected_count(&source);
        if diagnostics.len() != want {
            failures.push(format!(
                "{stem}: {} diagnostics, expected {want}:\n{}",
                diagnostics.len(),
                diagnostics.one_line()
            ));
        }
        let rendered = format!("{}\n\n{}", diagnostics.one_line(), diagnostics.render());
        insta::assert_snapshot!(stem, rendered);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

//! The committed reports of the shipped knee specs (`docs/reports/<spec>/`) must equal what
//! `model-gen report` renders now, so that every change to an equation shows up in review.
//! Refresh them with `cargo run -p model-gen --features cli -- report
//! model-spec/specs/<spec>.toml --out docs/reports/<spec>` or `UPDATE_REPORTS=1 cargo test -p
//! model-gen --test report_docs`, and commit the result. Also: `write_report` writes the same
//! files and leaves unchanged ones alone.

use model_gen::report::{FILES, ReportError, refresh_command, render, write_report};
use std::path::{Path, PathBuf};

const COMMITTED: [&str; 2] = ["knee_5bar", "knee_5bar_leg"];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rendered(spec: &str, shown: &str) -> Vec<(&'static str, String)> {
    let path = model_spec::shipped_specs_dir().join(format!("{spec}.toml"));
    let source = std::fs::read_to_string(&path).expect("shipped spec");
    // Parsed at its real place, so that a spec it extends is found whatever the test's
    // working directory; `shown` only names it in the report.
    let linkage = model_spec::parse_at(&source, shown, &path).expect("valid spec");
    render(&linkage).expect("report renders")
}

#[test]
fn committed_reports_are_up_to_date() {
    let update = std::env::var_os("UPDATE_REPORTS").is_some();
    let mut stale = Vec::new();
    for spec in COMMITTED {
        let shown = format!("model-spec/specs/{spec}.toml");
        let dir = workspace().join("docs").join("reports").join(spec);
        for (file, contents) in rendered(spec, &shown) {
            let path = dir.join(file);
            if std::fs::read_to_string(&path).ok().as_deref() != Some(contents.as_str()) {
                if update {
                    std::fs::create_dir_all(&dir).expect("create the report directory");
                    std::fs::write(&path, &contents).expect("write the report");
                } else {
                    stale.push(format!(
                        "docs/reports/{spec}/{file} (refresh: `{}`)",
                        refresh_command(&shown, spec)
                    ));
                }
            }
        }
    }
    assert!(
        stale.is_empty(),
        "not up to date:\n  {}\nrun the refresh commands (or `UPDATE_REPORTS=1 cargo test -p model-gen --test report_docs`) and commit",
        stale.join("\n  ")
    );
}

#[test]
fn write_report_writes_every_file_once() {
    let out = std::env::temp_dir().join(format!("model-gen-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let spec = model_spec::shipped_specs_dir().join("four_bar.toml");
    let paths = write_report(&spec, &out).expect("report written");
    assert_eq!(paths.len(), FILES.len());
    // The provenance line names the spec as given (relative to the working directory when it
    // is inside it).
    let shown = spec
        .strip_prefix(std::env::current_dir().unwrap())
        .map(Path::to_path_buf)
        .unwrap_or_else(|_| spec.clone());
    let expected = rendered("four_bar", &shown.to_string_lossy());
    let mut modified = Vec::new();
    for ((file, contents), path) in expected.iter().zip(&paths) {
        assert_eq!(path.file_name().unwrap().to_str().unwrap(), *file);
        assert_eq!(&std::fs::read_to_string(path).unwrap(), contents, "{file}");
        modified.push(std::fs::metadata(path).unwrap().modified().unwrap());
    }
    std::thread::sleep(std::time::Duration::from_millis(20));
    write_report(&spec, &out).expect("rewritten");
    for (path, before) in paths.iter().zip(&modified) {
        let after = std::fs::metadata(path).unwrap().modified().unwrap();
        assert_eq!(&after, before, "{} was rewritten unchanged", path.display());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_missing_or_invalid_spec_is_a_clear_error() {
    let out = std::env::temp_dir().join(format!("model-gen-report-bad-{}", std::process::id()));
    let err = write_report(Path::new("no/such/spec.toml"), &out).unwrap_err();
    assert!(matches!(err, ReportError::Spec(_)), "{err}");
    assert!(err.to_string().contains("no/such/spec.toml"), "{err}");
    let bad =
        std::env::temp_dir().join(format!("model-gen-report-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "[model]\nname = \"x\"\n").unwrap();
    let err = write_report(&bad, &out).unwrap_err();
    assert!(matches!(err, ReportError::Spec(_)), "{err}");
    assert!(
        err.to_string().contains("kind"),
        "the diagnostic says what is missing: {err}"
    );
    let _ = std::fs::remove_file(&bad);
    assert!(!out.exists(), "nothing is written for a bad spec");
}

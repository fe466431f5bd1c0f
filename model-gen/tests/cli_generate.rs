//! `model-gen generate`: the emitted module on stdout or in a file that is rewritten only when
//! its contents change; a malformed spec gets its located diagnostics.

mod cli_support;

use cli_support::{run, spec};
use std::path::Path;

#[test]
fn generates_to_stdout_and_to_a_file_only_when_changed() {
    let dp = spec("double_pendulum").to_string_lossy().into_owned();
    let out = run(&["generate", &dp]);
    assert!(out.ok(), "{}", out.stderr);
    assert!(
        out.stdout.starts_with("// @generated"),
        "{}",
        &out.stdout[..200.min(out.stdout.len())]
    );
    assert!(out.stdout.contains("double_pendulum"));
    let dir = std::env::temp_dir().join(format!("model-gen-cli-generate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir
        .join("double_pendulum.rs")
        .to_string_lossy()
        .into_owned();
    let first = run(&["generate", &dp, "-o", &file]);
    assert!(
        first.ok() && first.stderr.contains("wrote"),
        "{}",
        first.stderr
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), out.stdout);
    let stamp = std::fs::metadata(&file).unwrap().modified().unwrap();
    let second = run(&["generate", &dp, "--output", &file]);
    assert!(
        second.ok() && second.stderr.contains("up to date"),
        "{}",
        second.stderr
    );
    assert_eq!(std::fs::metadata(&file).unwrap().modified().unwrap(), stamp);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_specs_get_their_diagnostics() {
    let bad = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../model-spec/tests/malformed/06_unknown_body.toml");
    let bad = bad.to_string_lossy().into_owned();
    let out = run(&["generate", &bad]);
    assert_eq!(out.code, Some(1));
    assert!(out.stdout.is_empty());
    assert!(out.stderr.contains(&format!("{bad}:")), "{}", out.stderr);
    assert!(out.stderr.contains(": error: "), "{}", out.stderr);
}

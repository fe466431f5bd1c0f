//! `model-gen check`: clean on every shipped spec; on every malformed spec of model-spec's
//! corpus a non-zero exit, the rendered diagnostics and one `file:line:col: error: reason` line
//! per problem (as many as the file's header announces); and neither a panic nor a hang on
//! garbage.

mod cli_support;

use cli_support::{run, shipped};
use std::path::{Path, PathBuf};

fn malformed() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model-spec/tests/malformed");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 50, "malformed corpus: {} files", files.len());
    files
}

/// The `file:line:col: error: reason` lines of `stderr` for `file`.
fn one_line_errors<'a>(stderr: &'a str, file: &str) -> Vec<&'a str> {
    stderr
        .lines()
        .filter(|l| {
            let Some(rest) = l.strip_prefix(file).and_then(|r| r.strip_prefix(':')) else {
                return false;
            };
            let mut parts = rest.splitn(3, ':');
            let line = parts
                .next()
                .is_some_and(|p| p.parse::<usize>().is_ok_and(|n| n >= 1));
            let col = parts
                .next()
                .is_some_and(|p| p.parse::<usize>().is_ok_and(|n| n >= 1));
            let reason = parts
                .next()
                .and_then(|p| p.strip_prefix(" error: "))
                .is_some_and(|r| !r.trim().is_empty());
            line && col && reason
        })
        .collect()
}

#[test]
fn every_shipped_spec_is_clean() {
    for spec in shipped() {
        let out = run(&[Path::new("check"), &spec]);
        assert!(out.ok(), "{}:\n{}", spec.display(), out.stderr);
        assert!(out.stderr.contains("ok: "), "{}", out.stderr);
        assert!(!out.stderr.contains("warning:"), "{}", out.stderr);
        assert!(
            out.stderr.contains("checked 1 spec: 1 ok, 0 with problems"),
            "{}",
            out.stderr
        );
    }
    let mut args = vec![PathBuf::from("check")];
    args.extend(shipped());
    let out = run(&args);
    assert!(out.ok(), "{}", out.stderr);
    let n = shipped().len();
    assert!(
        out.stderr.contains(&format!(
            "checked {n} specs: {n} ok, 0 with problems (0 errors)"
        )),
        "{}",
        out.stderr
    );
}

#[test]
fn every_malformed_spec_fails_with_located_errors() {
    for spec in malformed() {
        let source = std::fs::read_to_string(&spec).unwrap();
        let expected: usize = source
            .lines()
            .find_map(|l| l.strip_prefix("# diagnostics: "))
            .and_then(|n| n.trim().parse().ok())
            .expect("header `# diagnostics: N`");
        let out = run(&[Path::new("check"), &spec]);
        let file = spec.to_string_lossy();
        assert_eq!(out.code, Some(1), "{file}:\n{}", out.stderr);
        let lines = one_line_errors(&out.stderr, &file);
        assert_eq!(
            lines.len(),
            expected,
            "{file}: expected {expected} located errors:\n{}",
            out.stderr
        );
        // The rendered form too: rustc-style title and location arrow.
        assert!(out.stderr.contains("error: "), "{}", out.stderr);
        assert!(
            out.stderr.contains(&format!("--> {file}:")),
            "{}",
            out.stderr
        );
        assert!(
            out.stderr.contains(&format!(
                "{file}: {expected} error{}",
                if expected == 1 { "" } else { "s" }
            )),
            "{}",
            out.stderr
        );
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn all_problems_of_all_files_are_reported_in_one_run() {
    let bad = malformed();
    let mut args = vec![PathBuf::from("check"), cli_support::spec("knee_5bar")];
    args.extend(bad.iter().take(5).cloned());
    let out = run(&args);
    assert_eq!(out.code, Some(1));
    for spec in bad.iter().take(5) {
        assert!(!one_line_errors(&out.stderr, &spec.to_string_lossy()).is_empty());
    }
    assert!(
        out.stderr
            .contains("checked 6 specs: 1 ok, 5 with problems"),
        "{}",
        out.stderr
    );
}

#[test]
fn missing_files_and_usage_errors_are_reported() {
    let out = run(&["check", "/nonexistent/spec.toml"]);
    assert_eq!(out.code, Some(1));
    assert!(
        out.stderr
            .contains("/nonexistent/spec.toml: error: cannot read"),
        "{}",
        out.stderr
    );
    let out = run(&["check"]);
    assert_eq!(out.code, Some(2), "{}", out.stderr);
    assert!(out.stderr.contains("SPEC"), "{}", out.stderr);
}

#[test]
fn garbage_never_panics_or_hangs() {
    let dir = std::env::temp_dir().join(format!("model-gen-cli-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", Vec::new()),
        ("binary", (0..=255u8).cycle().take(4096).collect()),
        (
            "deep_array",
            format!("x = {}", "[".repeat(100_000)).into_bytes(),
        ),
        ("deep_table", "[a.".repeat(20_000).into_bytes()),
        (
            "long_line",
            format!("[model]\nname = \"{}\"", "a".repeat(1_000_000)).into_bytes(),
        ),
        ("deep_expression", {
            let e = format!("{}1{}", "(".repeat(50_000), ")".repeat(50_000));
            format!("[parameters.p]\nexpr = \"{e}\"\n").into_bytes()
        }),
    ];
    // A valid spec with its tail cut at a few places.
    let knee = std::fs::read(cli_support::spec("knee_5bar")).unwrap();
    for cut in [1, knee.len() / 3, knee.len() / 2, knee.len() - 7] {
        cases.push(("truncated", knee[..cut].to_vec()));
    }
    for (i, (name, bytes)) in cases.iter().enumerate() {
        let path = dir.join(format!("{i}_{name}.toml"));
        std::fs::write(&path, bytes).unwrap();
        let out = run(&[Path::new("check"), &path]);
        assert_eq!(out.code, Some(1), "{name}: {}", out.stderr);
        assert!(
            !out.stderr.contains("internal error"),
            "{name}: {}",
            out.stderr
        );
        assert!(out.stderr.contains("error"), "{name}: {}", out.stderr);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `eval`, `export` and `bench` refuse an override that breaks a rule of the spec (a mass,
/// an inertia or a length marked `positive`), before any output, naming the parameter.
#[test]
fn overrides_that_break_the_spec_rules_are_refused() {
    let spec = model_spec::shipped_specs_dir().join("knee_5bar.toml");
    let spec = spec.to_str().expect("UTF-8 path");
    for (args, name) in [
        (
            vec!["eval", spec, "--q", "1.0,2.0", "--param", "m1=-1"],
            "m1",
        ),
        (
            vec!["export", spec, "--format", "mjcf", "--param", "J1=-1"],
            "J1",
        ),
        (vec!["bench", spec, "--param", "L1=0"], "L1"),
    ] {
        let out = cli_support::run(&args);
        assert_eq!(out.code, Some(1), "{args:?}: {}", out.stderr);
        assert!(
            out.stdout.is_empty(),
            "{args:?} wrote output: {}",
            out.stdout
        );
        assert!(
            out.stderr.contains(&format!("parameter `{name}`"))
                && out.stderr.contains("positive = true"),
            "{args:?}: {}",
            out.stderr
        );
    }
}

const UNUSED_MODES: &str = r#"
[model]
name = "slider_arm"
kind = "planar"
gravity = [0.0, -9.81]

[[bodies]]
name = "carriage"
mass = 1.0
com = [0.0, 0.0]
inertia = 0.01

[[bodies]]
name = "arm"
mass = 0.5
com = [0.2, 0.0]
inertia = 0.01
points = { tip = [0.4, 0.0] }

[[joints]]
coordinate = "s"
type = "prismatic"
parent = "ground"
child = "carriage"
actuated = true

[[joints]]
coordinate = "q"
type = "revolute"
parent = "carriage"
child = "arm"
actuated = true

[[task_points]]
name = "tip"
body = "arm"
point = "tip"
working_modes = ["positive"]
"#;

/// `working_modes` no generated IK will use (a prismatic-revolute chain has none) is a warning
/// at the task point, from `check` and from `generate`; the spec is still valid.
#[test]
fn unused_working_modes_are_a_located_warning() {
    let dir = std::env::temp_dir().join(format!("model-gen-check-modes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("slider_arm.toml");
    std::fs::write(&spec, UNUSED_MODES).unwrap();
    let line = UNUSED_MODES
        .lines()
        .position(|l| l == "name = \"tip\"")
        .unwrap()
        + 1;
    let out = run(&[Path::new("check"), &spec]);
    assert!(out.ok(), "{}", out.stderr);
    let expected = format!(
        "{}:{line}:8: warning: task point `tip` gives `working_modes`, but no inverse kinematics is generated for it",
        spec.display()
    );
    assert!(out.stderr.contains(&expected), "{}", out.stderr);
    let out = run(&[
        Path::new("generate"),
        &spec,
        Path::new("-o"),
        &dir.join("m.rs"),
    ]);
    assert!(out.ok(), "{}", out.stderr);
    assert!(out.stderr.contains(&expected), "{}", out.stderr);
    // Without the key, no warning.
    let plain = dir.join("plain.toml");
    std::fs::write(
        &plain,
        UNUSED_MODES.replace("working_modes = [\"positive\"]\n", ""),
    )
    .unwrap();
    let out = run(&[Path::new("check"), &plain]);
    assert!(
        out.ok() && !out.stderr.contains("warning:"),
        "{}",
        out.stderr
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A step that takes longer than the quiet period says what it is doing and when it is done
/// (the period is 2 s; the test sets it to 0 so that a fast machine shows it too).
#[test]
fn slow_steps_show_progress() {
    let spec = shipped()
        .into_iter()
        .find(|p| p.ends_with("ur5.toml"))
        .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_model-gen"))
        .arg("check")
        .arg(&spec)
        .env("MODEL_GEN_PROGRESS_AFTER", "0")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{}: deriving the mechanics… (0 s)",
            spec.display()
        )),
        "{stderr}"
    );
    assert!(
        stderr.contains("deriving the mechanics: done in "),
        "{stderr}"
    );
    // Without the override a quick check (the double pendulum derives in milliseconds) says
    // nothing of the kind.
    let quick = shipped()
        .into_iter()
        .find(|p| p.ends_with("double_pendulum.toml"))
        .unwrap();
    let out = run(&[Path::new("check"), &quick]);
    assert!(
        !out.stderr.contains("deriving the mechanics"),
        "{}",
        out.stderr
    );
}

//! `model-gen bench`: on an open chain (double_pendulum) and a closed one (four_bar), `--json`
//! is one object whose keys are exactly the public free functions of the generated module
//! (enumerated here independently, by parsing `model-gen generate`'s output), each a positive
//! finite median ns per call; the human table lists the same functions; bad input is one clear
//! message with a non-zero exit. The hidden `--states`/`--rounds` keep it quick (the default
//! is more rounds, never fewer than 1000 states).

mod cli_support;

use cli_support::Output;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The first run builds the kernel and a harness in release (LTO) on a shared machine.
const DEADLINE: Duration = Duration::from_secs(900);

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs `model-gen ARGS` from the workspace root, killed at the deadline.
fn run(args: &[&str]) -> Output {
    cli_support::run_in(args, Some(&workspace()), DEADLINE)
}

/// The public free functions of SPEC's generated module.
fn public_functions(spec: &str) -> BTreeSet<String> {
    let out = run(&["generate", spec]);
    assert_eq!(out.code, Some(0), "generate {spec}: {}", out.stderr);
    let file = syn::parse_file(&out.stdout).expect("the generated module parses");
    let names: BTreeSet<String> = file
        .items
        .iter()
        .filter_map(|item| match item {
            syn::Item::Fn(f) if matches!(f.vis, syn::Visibility::Public(_)) => {
                Some(f.sig.ident.to_string())
            }
            _ => None,
        })
        .collect();
    for f in [
        "mass_matrix",
        "inverse_dynamics",
        "forward_dynamics",
        "passive_coordinates",
    ] {
        assert!(names.contains(f), "{spec}: no `{f}` in {names:?}");
    }
    names
}

/// `bench SPEC --json` (quick): every public function a key with a positive finite number.
fn check_json(spec: &str) -> BTreeSet<String> {
    let expected = public_functions(spec);
    let start = Instant::now();
    let out = run(&["bench", spec, "--json", "--states", "1000", "--rounds", "3"]);
    eprintln!("bench {spec} --json: {:.1?}", start.elapsed());
    assert_eq!(out.code, Some(0), "bench {spec}: {}", out.stderr);
    let json: Value = serde_json::from_str(&out.stdout)
        .unwrap_or_else(|e| panic!("bench {spec}: not JSON ({e}): {}", out.stdout));
    let object = json.as_object().expect("one JSON object");
    let keys: BTreeSet<String> = object.keys().cloned().collect();
    assert_eq!(
        keys, expected,
        "bench {spec}: the keys are the public functions"
    );
    for (name, value) in object {
        let ns = value
            .as_f64()
            .unwrap_or_else(|| panic!("{spec}: `{name}` is {value}, not a number"));
        assert!(
            ns.is_finite() && ns > 0.0,
            "{spec}: `{name}` = {ns} ns is not a positive finite time"
        );
    }
    expected
}

#[test]
fn double_pendulum_times_every_function() {
    let spec = "model-spec/specs/double_pendulum.toml";
    let expected = check_json(spec);
    // The table: a header, a column header, one row per function sorted by name, each with
    // its median and (no larger) min ns per call.
    let out = run(&["bench", spec, "--states", "1000", "--rounds", "3"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let lines: Vec<&str> = out.stdout.lines().collect();
    assert!(lines[0].starts_with("double_pendulum: "), "{}", out.stdout);
    assert!(lines[1].contains("median ns") && lines[1].contains("min ns"));
    let rows: Vec<Vec<&str>> = lines[2..]
        .iter()
        .map(|l| l.split_whitespace().collect())
        .collect();
    let names: Vec<String> = rows.iter().map(|r| r[0].to_string()).collect();
    assert_eq!(
        names,
        expected.iter().cloned().collect::<Vec<_>>(),
        "sorted by name"
    );
    for r in &rows {
        let (median, min): (f64, f64) = (r[1].parse().unwrap(), r[2].parse().unwrap());
        assert!(min <= median && min >= 0.0, "{r:?}");
    }
}

#[test]
fn four_bar_times_every_function() {
    let keys = check_json("model-spec/specs/four_bar.toml");
    assert!(keys.contains("closure_jacobian") && keys.contains("constraint_forces"));
}

#[test]
fn bad_input_is_a_clear_error() {
    let spec = "model-spec/specs/four_bar.toml";
    for (args, code, message) in [
        (
            vec!["bench", spec, "--param", "nope=1"],
            1,
            "unknown parameter `nope`",
        ),
        (
            vec!["bench", "model-spec/specs/missing.toml"],
            1,
            "missing.toml",
        ),
        (
            vec!["bench", spec, "--states", "0"],
            2,
            "must be at least 1",
        ),
        (
            vec!["bench", spec, "--param", "a=-1"],
            1,
            "breaks the spec's rule `positive = true`",
        ),
    ] {
        let out = run(&args);
        assert_eq!(out.code, Some(code), "{args:?}: {}", out.stderr);
        assert!(
            out.stderr.contains(message) && !out.stderr.contains("internal error"),
            "{args:?}: {}",
            out.stderr
        );
        assert!(out.stdout.is_empty(), "{args:?}: {}", out.stdout);
    }
}

//! A scratch cargo project that builds emitted modules the way a user's crate would: under
//! `CARGO_TARGET_TMPDIR`, depending on `model-kernel` (by path) and `libm` only, locked to the
//! workspace's `Cargo.lock` and built offline in the release profile, outside the workspace.
//! Shared by the tests that compile emitted code (`cut_joints`, `drives`, `renaming`; included
//! with `mod scratch_crate;`), with the labelled-output convention the numeric comparisons use:
//! the scratch `main` prints `label v0 v1 …` lines through [`SHOW`], the test reads them back
//! with [`shown`].
//!
//! Files are written only when their text changes, so that a rerun rebuilds nothing.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The scratch crate's `show(label, values)`: one line per call, values in `{:e}` (exact).
pub const SHOW: &str = r#"
fn show(label: &str, v: &[f64]) {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
    println!("{label} {}", parts.join(" "));
}
"#;

/// A scratch crate named `name` under the test's `CARGO_TARGET_TMPDIR`.
pub struct ScratchCrate {
    root: PathBuf,
}

impl ScratchCrate {
    /// Creates (or reuses) the crate's directories, its manifest and its lock file.
    pub fn new(name: &str) -> ScratchCrate {
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
        std::fs::create_dir_all(root.join("src"))
            .unwrap_or_else(|e| panic!("{}: {e}", root.display()));
        let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let kernel = workspace.join("generated").join("kernel");
        let scratch = ScratchCrate { root };
        scratch.write(
            "Cargo.toml",
            &format!(
                "[package]\nname = \"{name}\"\nversion = \"0.0.0\"\nedition = \"2024\"\n\
                 publish = false\n\n[dependencies]\nmodel-kernel = {{ path = {:?} }}\nlibm = \"0.2\"\n\n\
                 # Not a member of the model-gen workspace.\n[workspace]\n",
                kernel.display().to_string()
            ),
        );
        // The workspace's lock: the same libm as the generated crate, and no network.
        let lock = std::fs::read_to_string(workspace.join("Cargo.lock")).unwrap();
        scratch.write("Cargo.lock", &lock);
        scratch
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes `text` to `relative` (e.g. `src/main.rs`) unless it already holds it.
    pub fn write(&self, relative: &str, text: &str) {
        let path = self.root.join(relative);
        if std::fs::read_to_string(&path).ok().as_deref() != Some(text) {
            std::fs::write(&path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }

    /// Builds and runs the crate's binary (`cargo run --release --offline --quiet`), in its own
    /// target directory whatever the test's environment sets.
    pub fn run(&self) -> Output {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
        Command::new(cargo)
            .args([
                "run",
                "--release",
                "--offline",
                "--quiet",
                "--manifest-path",
            ])
            .arg(self.root.join("Cargo.toml"))
            .arg("--target-dir")
            .arg(self.root.join("target"))
            .env_remove("CARGO_TARGET_DIR")
            .env_remove("CARGO_BUILD_TARGET_DIR")
            .output()
            .expect("runs cargo")
    }

    /// [`ScratchCrate::run`], failing the test with the compiler's or the program's output
    /// when it does not build or run; its standard output otherwise.
    pub fn run_ok(&self) -> String {
        let output = self.run();
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        assert!(
            output.status.success(),
            "the scratch crate at {} does not build or run:\n{}\n{stdout}",
            self.root.display(),
            String::from_utf8_lossy(&output.stderr)
        );
        stdout
    }
}

/// A Rust array literal of `v`, exact (`{:e}` round-trips).
pub fn array(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
    format!("[{}]", items.join(", "))
}

/// The values [`SHOW`] printed, by label.
pub fn shown(stdout: &str) -> BTreeMap<&str, Vec<f64>> {
    stdout
        .lines()
        .filter_map(|l| {
            let mut parts = l.split(' ');
            let label = parts.next()?;
            let values = parts.filter(|x| !x.is_empty()).map(|x| {
                x.parse::<f64>()
                    .unwrap_or_else(|e| panic!("`{x}` in the line `{l}`: {e}"))
            });
            Some((label, values.collect()))
        })
        .collect()
}

/// Compares what the scratch crate showed with `expected` (label, values) by `distance` (a
/// relative error), each below `tolerance`; `what` names the comparison in messages. Every
/// expected label must be shown, and nothing else. Returns the worst distance.
pub fn compare_shown(
    stdout: &str,
    expected: &[(String, Vec<f64>)],
    tolerance: f64,
    distance: impl Fn(&[f64], &[f64]) -> f64,
) -> f64 {
    compare_shown_except(stdout, expected, 0, tolerance, distance)
}

/// [`compare_shown`] where `unchecked` more lines are shown than compared (values printed
/// for the record that the reference does not define the same way).
pub fn compare_shown_except(
    stdout: &str,
    expected: &[(String, Vec<f64>)],
    unchecked: usize,
    tolerance: f64,
    distance: impl Fn(&[f64], &[f64]) -> f64,
) -> f64 {
    let got = shown(stdout);
    assert_eq!(got.len(), expected.len() + unchecked, "{stdout}");
    let mut worst: f64 = 0.0;
    for (label, want) in expected {
        let have = got
            .get(label.as_str())
            .unwrap_or_else(|| panic!("the scratch crate showed no {label}"));
        let e = distance(have, want);
        assert!(
            e < tolerance,
            "{label}: generated {have:?} vs numeric {want:?}"
        );
        worst = worst.max(e);
    }
    worst
}

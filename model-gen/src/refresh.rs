//! `model-gen refresh`: one command that brings every committed copy of a derived value up to
//! date after a spec or the generator changes — the generated modules' golden copies, the audit
//! reports in `docs/reports/`, the report snapshots and the malformed-spec snapshots — each by
//! running the test that owns it in its update mode, in the release profile (the profile the
//! README's test command builds, so nothing is compiled twice). It runs them in turn, says
//! which command it ran and what it changed (per `git status`, when git is there), and stops at
//! the first that fails. Review the changes and commit them.

use std::path::{Path, PathBuf};
use std::process::Command;

/// One refresh step: the test that owns a set of committed files, and its update switch.
pub struct Step {
    pub what: &'static str,
    /// `cargo test` arguments after `--release`.
    pub args: &'static [&'static str],
    /// Environment that puts the test in update mode.
    pub env: &'static [(&'static str, &'static str)],
    /// Where its files are, relative to the workspace.
    pub files: &'static str,
}

/// Every step, in the order that lets later ones see earlier ones' results.
pub const STEPS: &[Step] = &[
    Step {
        what: "golden copies of the generated modules",
        args: &["-p", "generated", "--test", "golden"],
        env: &[("UPDATE_GOLDEN", "1")],
        files: "generated/golden",
    },
    Step {
        what: "audit reports and report snapshots",
        args: &[
            "-p",
            "model-gen",
            "--test",
            "report_docs",
            "--test",
            "report_snapshots",
        ],
        env: &[("UPDATE_REPORTS", "1"), ("INSTA_UPDATE", "always")],
        files: "docs/reports model-gen/tests/snapshots",
    },
    Step {
        what: "malformed-spec snapshots",
        args: &[
            "-p",
            "model-spec",
            "--test",
            "malformed",
            "--test",
            "many_problems",
        ],
        env: &[("INSTA_UPDATE", "always")],
        files: "model-spec/tests/snapshots",
    },
];

/// The workspace this binary was built from.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The command line of a step, as printed.
pub fn command_line(step: &Step) -> String {
    let env: Vec<String> = step.env.iter().map(|(k, v)| format!("{k}={v}")).collect();
    format!(
        "{} cargo test --release {}",
        env.join(" "),
        step.args.join(" ")
    )
}

/// Runs every step in `root`; `log` receives one line per thing done. Stops at the first step
/// that fails, with its command line.
pub fn run(root: &Path, log: &mut dyn FnMut(String)) -> Result<(), String> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    for step in STEPS {
        log(format!(
            "refreshing the {}: {}",
            step.what,
            command_line(step)
        ));
        let mut command = Command::new(&cargo);
        command
            .current_dir(root)
            .args(["test", "--release"])
            .args(step.args);
        for (k, v) in step.env {
            command.env(k, v);
        }
        let status = command
            .status()
            .map_err(|e| format!("cannot run cargo for the {}: {e}", step.what))?;
        if !status.success() {
            return Err(format!(
                "refreshing the {} failed ({status}): `{}` in {}",
                step.what,
                command_line(step),
                root.display()
            ));
        }
        let changed = Command::new("git")
            .current_dir(root)
            .args(["status", "--porcelain", "--"])
            .args(step.files.split(' '))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).lines().count());
        log(match changed {
            Some(0) => format!("  {}: unchanged", step.files),
            Some(n) => format!("  {}: {n} file(s) differ from the last commit", step.files),
            None => format!("  {}: written", step.files),
        });
    }
    log("done: review the changes (git diff) and commit them".into());
    Ok(())
}

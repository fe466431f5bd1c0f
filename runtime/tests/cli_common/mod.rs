//! What the tests that drive the `knee-rehab` binary share: the binary itself and a fresh
//! output directory per test under cargo's scratch directory for integration tests.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// The `knee-rehab` binary cargo built for these tests.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
}

/// An empty directory `name` for one test's outputs (what an earlier run left is removed).
pub fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

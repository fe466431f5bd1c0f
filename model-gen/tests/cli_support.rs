//! Shared by the `cli_*` tests (included with `mod cli_support;`): runs the built `model-gen`
//! binary with a deadline, so that a hang fails the test instead of stalling the suite.

#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long one invocation may take (debug builds on a shared machine).
const DEADLINE: Duration = Duration::from_secs(180);

#[derive(Debug)]
pub struct Output {
    /// None when killed by a signal.
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Output {
    pub fn ok(&self) -> bool {
        self.code == Some(0)
    }
}

pub fn run<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    run_in(args, None, DEADLINE)
}

/// [`run`] from the directory `dir` (the test's own by default), killed after `deadline`.
pub fn run_in<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    dir: Option<&Path>,
    deadline: Duration,
) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_model-gen"));
    if let Some(dir) = dir {
        command.current_dir(dir);
    }
    let mut child = command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("model-gen starts");
    let reader = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            pipe.read_to_string(&mut s).expect("output is UTF-8");
            s
        })
    };
    let out = reader(Box::new(child.stdout.take().unwrap()));
    let err = reader(Box::new(child.stderr.take().unwrap()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > deadline {
            let _ = child.kill();
            let args: Vec<_> = args
                .iter()
                .map(|a| a.as_ref().to_string_lossy().into_owned())
                .collect();
            panic!(
                "model-gen {} did not finish within {deadline:?}",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Output {
        code: status.code(),
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

/// The shipped specs' directory, found from this crate (not from `model_spec`'s build, whose
/// recorded path may be another checkout's when build artifacts are shared).
pub fn specs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../model-spec/specs")
}

pub fn spec(name: &str) -> PathBuf {
    specs_dir().join(format!("{name}.toml"))
}

pub fn shipped() -> Vec<PathBuf> {
    let mut specs: Vec<PathBuf> = std::fs::read_dir(specs_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    specs.sort();
    assert!(specs.len() >= 7, "shipped specs found: {specs:?}");
    specs
}

//! What the store tests share: where their store is (a fresh SQLite file per test, or the
//! PostgreSQL server named by `KNEE_REHAB_TEST_PG`, as `runtime/scripts/postgres-tests.sh`
//! sets it), a unique patient per test (tests share one server database), and the binary.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{SystemTime, UNIX_EPOCH};

use serde_json::Value;

/// One test's store.
pub struct TestStore {
    /// What `--db` is given.
    pub db: String,
    /// The SQLite file, when the store is one.
    pub file: Option<PathBuf>,
    /// A scratch directory for the sessions' outputs.
    pub dir: PathBuf,
}

/// The PostgreSQL server to test against, if any.
pub fn postgres_url() -> Option<String> {
    std::env::var("KNEE_REHAB_TEST_PG")
        .ok()
        .filter(|u| !u.is_empty())
}

pub fn test_store(name: &str) -> TestStore {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("store_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    match postgres_url() {
        Some(url) => TestStore {
            db: url,
            file: None,
            dir,
        },
        None => {
            let file = dir.join("sessions.db");
            TestStore {
                db: file.display().to_string(),
                file: Some(file),
                dir,
            }
        }
    }
}

/// A patient identifier no other test (nor an earlier run on the same server) uses.
pub fn unique_patient(name: &str) -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    // Short: identifiers are at most 64 characters, and some tests add a payload.
    format!("{name}-{}-{:x}", std::process::id(), nanos % (1 << 40))
}

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

pub fn run_ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "knee-rehab {args:?} failed ({}): {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `knee-rehab patients add ID --height H --mass M --db DB`.
pub fn add_patient(store: &TestStore, id: &str, height: &str, mass: &str) {
    run_ok(&[
        "patients", "add", id, "--height", height, "--mass", mass, "--db", &store.db,
    ]);
}

/// A short heel slide (20–60°, 230°/min, one repetition: about 40 s simulated, a fraction of
/// a second of wall time) for `patient`, with `extra` options.
pub fn short_session(store: &TestStore, patient: &str, out: &str, extra: &[&str]) -> Output {
    let out = store.dir.join(out);
    let out = out.display().to_string();
    let mut args = vec![
        "simulate",
        "--routine",
        "knee-flexion",
        "--knee-max",
        "60",
        "--speed",
        "230",
        "--reps",
        "1",
        "--warm-up",
        "0",
        "--quiet",
        "--patient",
        patient,
        "--db",
        &store.db,
        "--out",
        &out,
    ];
    args.extend_from_slice(extra);
    run(&args)
}

/// `history --patient ID --json`, parsed.
pub fn history_json(store: &TestStore, patient: &str) -> Value {
    let text = run_ok(&["history", "--patient", patient, "--db", &store.db, "--json"]);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("history --json: {e}\n{text}"))
}

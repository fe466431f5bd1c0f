//! The session store end to end, through the real `knee-rehab` binary: a patient through a
//! completed, a fault-stopped and a killed session (SIGKILL mid-session: the next open marks it
//! `interrupted` and keeps its events and samples; SQLite's own integrity check passes);
//! readers in other threads while a session writes; a patient the capacity check refuses is
//! recorded as refused, not as a session; hostile identifiers and bad stores get clear errors.
//!
//! Against the embedded SQLite store by default; against PostgreSQL when `KNEE_REHAB_TEST_PG`
//! names a server (`runtime/scripts/postgres-tests.sh` starts one and sets it).

mod store_common;

use std::process::Stdio;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use runtime::store::{Store, StoreLocation};
use serde_json::Value;
use store_common::*;

fn open(store: &TestStore) -> Store {
    Store::open_existing(&StoreLocation::parse(&store.db).unwrap()).unwrap()
}

/// The contract of `history --json`'s sessions: these keys, these types.
fn check_contract(session: &Value) {
    for key in [
        "id",
        "started",
        "routine",
        "status",
        "cause",
        "rom_reached",
        "peak_foot_force_n",
        "events",
    ] {
        assert!(session.get(key).is_some(), "no {key:?} in {session}");
    }
    assert!(session["id"].is_i64());
    assert!(session["started"].is_string());
    for joint in ["hip_deg", "knee_deg"] {
        let r = session["rom_reached"][joint].as_array().unwrap();
        assert_eq!(r.len(), 2, "{session}");
    }
    for e in session["events"].as_array().unwrap() {
        assert!(e["t"].is_f64() && e["kind"].is_string() && e["cause"].is_string());
    }
}

fn kinds_of(events: &[runtime::store::history::StoredEvent]) -> Vec<&str> {
    events.iter().map(|e| e.kind.as_str()).collect()
}

fn kinds(session: &Value) -> Vec<&str> {
    session["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap())
        .collect()
}

#[test]
fn a_patient_through_completed_stopped_and_killed_sessions() {
    let store = test_store("three_sessions");
    let patient = unique_patient("three");
    add_patient(&store, &patient, "1.70", "65");

    let completed = short_session(&store, &patient, "completed", &[]);
    assert!(completed.status.success(), "{completed:?}");
    let stopped = short_session(&store, &patient, "stopped", &["--fault", "motor-fault@5"]);
    assert!(stopped.status.success(), "{stopped:?}");

    // A long session (about 11 simulated minutes, 5 s of wall time), killed once it has
    // committed 20 s of the routine.
    let out = store.dir.join("killed").display().to_string();
    let mut child = bin()
        .args([
            "simulate",
            "--routine",
            "knee-flexion",
            "--speed",
            "120",
            "--reps",
            "3",
            "--quiet",
            "--patient",
            &patient,
            "--db",
            &store.db,
            "--out",
            &out,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let committed = loop {
        let h = open(&store).history(&patient).unwrap();
        if let Some(s) = h.sessions.get(2)
            && s.recorded_s.unwrap_or(0.0) >= 20.0
        {
            assert_eq!(
                s.status, "running",
                "the session ended before the kill: {s:?}"
            );
            break s.clone();
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the session ended before it could be killed"
        );
        assert!(
            Instant::now() < deadline,
            "20 s of session not committed in 60 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    child.kill().unwrap(); // SIGKILL: no handler, no clean-up, mid-transaction or not
    let status = child.wait().unwrap();
    assert!(!status.success());
    if let Some(file) = &store.file {
        // The killed writer left its write-ahead log behind: it too is the owner's only.
        use std::os::unix::fs::PermissionsExt;
        for suffix in ["", "-wal", "-shm"] {
            let path = format!("{}{suffix}", file.display());
            let meta = std::fs::metadata(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
            let mode = meta.permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{path}: {mode:o}");
        }
    }

    // The next open marks it interrupted; everything committed is there.
    let mut reopened = open(&store);
    let history = reopened.history(&patient).unwrap();
    let killed = &history.sessions[2];
    assert_eq!(killed.status, "interrupted", "{killed:?}");
    let cause = killed.cause.as_deref().unwrap();
    assert!(cause.contains("ended before the session did"), "{cause}");
    assert_eq!(kinds_of(&killed.events), ["session_start"]);
    assert_eq!(killed.events, committed.events);
    let recorded = killed.recorded_s.unwrap();
    assert!(recorded >= committed.recorded_s.unwrap(), "{killed:?}");
    let samples = reopened.samples(killed.id).unwrap();
    assert!(samples.len() >= 190, "{} samples", samples.len());
    assert!(samples.windows(2).all(|w| w[0].t_s < w[1].t_s));
    // Samples, figures and the time recorded are of one commit.
    let last = samples.last().unwrap().t_s;
    assert!(
        last <= recorded + 1e-9 && last >= recorded - 1.0,
        "{last} vs {recorded}"
    );
    let knee_hi = samples.iter().map(|s| s.knee_deg).fold(f64::MIN, f64::max);
    assert!((killed.rom_reached.knee_deg[1].unwrap() - knee_hi).abs() < 1.0);
    assert!(knee_hi > 25.0, "{knee_hi}");
    assert_eq!(reopened.integrity_check().unwrap(), "ok");
    if let Some(file) = &store.file {
        // SQLite's own check, not through the store's code.
        let conn = rusqlite::Connection::open(file).unwrap();
        let check: String = conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .unwrap();
        assert_eq!(check, "ok");
        let mode: String = conn
            .query_row("PRAGMA journal_mode", [], |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal");
    }

    // The JSON contract, in start order, as the binary prints it.
    let json = history_json(&store, &patient);
    assert_eq!(json["patient"], Value::from(patient.as_str()));
    let sessions = json["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 3);
    for s in sessions {
        check_contract(s);
    }
    let ids: Vec<i64> = sessions.iter().map(|s| s["id"].as_i64().unwrap()).collect();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "{ids:?}");
    let statuses: Vec<&str> = sessions
        .iter()
        .map(|s| s["status"].as_str().unwrap())
        .collect();
    assert_eq!(statuses, ["completed", "stopped", "interrupted"]);
    let [first, second, _] = [&sessions[0], &sessions[1], &sessions[2]];
    assert!(first["cause"].is_null());
    assert_eq!(first["settings"]["speed_deg_per_min"], 230.0);
    assert_eq!(first["settings"]["knee_rom_deg"][1], 60.0);
    assert!(
        first["params"]["L5"].as_f64().unwrap() > 0.0,
        "{}",
        first["params"]
    );
    assert_eq!(second["faults"][0], "motor-fault@5");
    assert_eq!(kinds(first), ["session_start", "session_end"]);
    let knee = first["rom_reached"]["knee_deg"].as_array().unwrap();
    assert!((knee[0].as_f64().unwrap() - 20.0).abs() < 0.5, "{knee:?}");
    assert!((knee[1].as_f64().unwrap() - 60.0).abs() < 0.5, "{knee:?}");
    assert!(first["peak_foot_force_n"].as_f64().unwrap() > 50.0);
    let cause = second["cause"].as_str().unwrap();
    assert!(cause.contains("drive Q1"), "{cause}");
    assert!(kinds(second).contains(&"protective_stop"));
    // The stopped session's figures are its own: it never got far past the start.
    let knee_hi = second["rom_reached"]["knee_deg"][1].as_f64().unwrap();
    assert!(knee_hi < 40.0, "{knee_hi}");
    // The files of the finished sessions are linked; the killed one wrote none.
    let files = first["files"].as_array().unwrap();
    assert!(
        files
            .iter()
            .any(|f| f.as_str().unwrap().ends_with("summary.json"))
    );
    assert!(sessions[2]["files"].as_array().unwrap().is_empty());
}

#[test]
fn readers_see_a_session_as_it_is_written() {
    let store = test_store("concurrent_readers");
    let patient = unique_patient("readers");
    add_patient(&store, &patient, "1.70", "65");
    let out = store.dir.join("live").display().to_string();
    // About 70 simulated seconds: half a second of wall time or more, a commit every 0.25 s.
    let mut child = bin()
        .args([
            "simulate",
            "--routine",
            "knee-flexion",
            "--knee-max",
            "90",
            "--speed",
            "230",
            "--warm-up",
            "0",
            "--reps",
            "2",
            "--quiet",
            "--patient",
            &patient,
            "--db",
            &store.db,
            "--out",
            &out,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let readers: Vec<_> = (0..3)
        .map(|_| {
            let (db, patient, done) = (store.db.clone(), patient.clone(), done.clone());
            std::thread::spawn(move || {
                let location = StoreLocation::parse(&db).unwrap();
                let (mut reads, mut live, mut last) = (0, 0, (0usize, 0.0f64));
                while !done.load(Ordering::SeqCst) {
                    // A therapist's screen refreshing, not a busy loop taking the CPU from
                    // the session.
                    std::thread::sleep(Duration::from_millis(20));
                    let mut store = Store::open_existing(&location)
                        .unwrap_or_else(|e| panic!("open while a session writes: {e}"));
                    let h = store
                        .history(&patient)
                        .unwrap_or_else(|e| panic!("history while a session writes: {e}"));
                    reads += 1;
                    let Some(s) = h.sessions.first() else {
                        continue;
                    };
                    let n = store
                        .samples(s.id)
                        .unwrap_or_else(|e| panic!("samples while a session writes: {e}"))
                        .len();
                    let t = s.recorded_s.unwrap_or(0.0);
                    // Each read is one commit or a later one, never half of one.
                    assert!(n >= last.0 && t >= last.1, "went back: {last:?} → {n}, {t}");
                    assert!(
                        matches!(s.status.as_str(), "running" | "completed"),
                        "{s:?}"
                    );
                    if s.status == "running" && n > 0 {
                        live += 1;
                    }
                    last = (n, t);
                }
                (reads, live)
            })
        })
        .collect();
    let status = child.wait().unwrap();
    done.store(true, Ordering::SeqCst);
    let seen: Vec<(i32, i32)> = readers.into_iter().map(|r| r.join().unwrap()).collect();
    assert!(status.success());
    eprintln!("readers (reads, reads of the running session with samples): {seen:?}");
    let live: i32 = seen.iter().map(|s| s.1).sum();
    assert!(
        live >= 2,
        "readers saw the running session with samples {live} times: {seen:?}"
    );
    let h = open(&store).history(&patient).unwrap();
    assert_eq!(h.sessions.len(), 1);
    assert_eq!(h.sessions[0].status, "completed");
}

#[test]
fn a_refused_patient_is_recorded_as_refused_not_as_a_session() {
    let store = test_store("refused");
    let patient = unique_patient("heavy");
    // Within the tables' heights, beyond what the actuators hold through the heel slide.
    add_patient(&store, &patient, "1.90", "125");
    let refused = short_session(&store, &patient, "refused", &[]);
    assert_eq!(refused.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("capacity"), "{stderr}");
    assert!(stderr.contains("the refusal is recorded"), "{stderr}");
    assert!(
        !store.dir.join("refused").exists(),
        "a refused set-up wrote outputs"
    );

    let json = history_json(&store, &patient);
    assert!(json["sessions"].as_array().unwrap().is_empty(), "{json}");
    let refusals = json["refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 1);
    assert_eq!(refusals[0]["routine"], "knee-flexion");
    let reason = refusals[0]["reason"].as_str().unwrap();
    assert!(reason.contains("cannot serve this patient"), "{reason}");
    let show = run_ok(&["patients", "show", &patient, "--json", "--db", &store.db]);
    let show: Value = serde_json::from_str(&show).unwrap();
    assert_eq!(
        (show["sessions"].as_i64(), show["refusals"].as_i64()),
        (Some(0), Some(1))
    );

    // Run anyway (the flag): then it is a session, and no second refusal.
    let forced = short_session(&store, &patient, "forced", &["--allow-over-capacity"]);
    assert!(forced.status.code().is_some(), "{forced:?}");
    let json = history_json(&store, &patient);
    assert_eq!(json["sessions"].as_array().unwrap().len(), 1);
    assert_eq!(json["refusals"].as_array().unwrap().len(), 1);
}

#[test]
fn hostile_identifiers_are_data() {
    let store = test_store("hostile");
    let nasty = format!("x'); DROP TABLE patients; -- <b>{}", unique_patient(""));
    add_patient(&store, &nasty, "1.70", "65");
    let other = unique_patient("other");
    add_patient(&store, &other, "1.60", "55");
    let list = run_ok(&["patients", "list", "--json", "--db", &store.db]);
    let list: Value = serde_json::from_str(&list).unwrap();
    let ids: Vec<&str> = list["patients"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["patient"]["id"].as_str().unwrap())
        .collect();
    assert!(
        ids.contains(&nasty.as_str()) && ids.contains(&other.as_str()),
        "{ids:?}"
    );
    // A second add of the same identifier is refused, not duplicated.
    let again = run(&[
        "patients", "add", &nasty, "--height", "1.7", "--mass", "65", "--db", &store.db,
    ]);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));
    // An unknown patient is a clear error everywhere.
    for args in [
        vec!["history", "--patient", "nobody-at-all", "--db", &store.db],
        vec!["patients", "show", "nobody-at-all", "--db", &store.db],
    ] {
        let out = run(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("no patient \"nobody-at-all\""), "{stderr}");
    }
    let out = short_session(&store, "nobody-at-all", "none", &[]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no patient"));
    let out = run(&[
        "patients", "add", "a\u{7}b", "--height", "1.7", "--mass", "65", "--db", &store.db,
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("control characters"));
}

#[test]
fn the_sqlite_file_is_private_and_bad_stores_are_refused_with_where_and_why() {
    if postgres_url().is_some() {
        eprintln!("SKIPPED here: this test is about SQLite files");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let store = test_store("files");
    let file = store.file.clone().unwrap();
    add_patient(&store, "P", "1.70", "65");
    let mode = std::fs::metadata(&file).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{mode:o}");
    // A looser file is tightened on open.
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o644)).unwrap();
    run_ok(&["patients", "list", "--db", &store.db]);
    let mode = std::fs::metadata(&file).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{mode:o}");

    let refuse = |db: &str, expect: &str| {
        let out = run(&["history", "--patient", "P", "--db", db]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{db}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.contains(expect),
            "{db}: expected {expect:?} in {stderr}"
        );
    };
    let garbage = store.dir.join("garbage.db");
    std::fs::write(&garbage, "not a database at all, just text\n").unwrap();
    refuse(&garbage.display().to_string(), "not an SQLite database");
    let foreign = store.dir.join("foreign.db");
    rusqlite::Connection::open(&foreign)
        .unwrap()
        .execute_batch("CREATE TABLE invoices (n INTEGER)")
        .unwrap();
    refuse(
        &foreign.display().to_string(),
        "not a knee-rehab session store",
    );
    // A store from a newer program.
    rusqlite::Connection::open(&file)
        .unwrap()
        .execute_batch("INSERT INTO schema_migrations VALUES (99, 'future', 'later')")
        .unwrap();
    refuse(&store.db, "schema is version 99");
    // A damaged database: the page holding the tables overwritten.
    let damaged = store.dir.join("damaged.db");
    {
        let s2 = TestStore {
            db: damaged.display().to_string(),
            file: Some(damaged.clone()),
            dir: store.dir.clone(),
        };
        add_patient(&s2, "P", "1.70", "65");
    }
    let mut bytes = std::fs::read(&damaged).unwrap();
    for b in bytes.iter_mut().skip(100).take(3000) {
        *b = 0xA5;
    }
    std::fs::write(&damaged, bytes).unwrap();
    refuse(
        &damaged.display().to_string(),
        &damaged.display().to_string(),
    );
    refuse(
        &store.dir.join("missing.db").display().to_string(),
        "no such file",
    );
    refuse("mysql://root:hunter2@localhost/x", "unknown scheme");
    let out = run(&[
        "patients",
        "list",
        "--db",
        "postgres://u:hunter2@127.0.0.1:1/x",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("hunter2"), "the password leaked: {stderr}");
    assert!(
        stderr.contains("cannot connect") || stderr.contains("not compiled in"),
        "{stderr}"
    );
}

#[test]
fn the_default_store_is_in_the_users_data_directory() {
    use std::os::unix::fs::PermissionsExt;
    let store = test_store("default_location");
    let xdg = store.dir.join("xdg");
    let home = store.dir.join("home");
    let added = bin()
        .args(["patients", "add", "D1", "--height", "1.70", "--mass", "65"])
        .env("XDG_DATA_HOME", &xdg)
        .output()
        .unwrap();
    assert!(added.status.success(), "{added:?}");
    let file = xdg.join("knee-rehab").join("sessions.db");
    assert!(String::from_utf8_lossy(&added.stdout).contains(&file.display().to_string()));
    let dir_mode = std::fs::metadata(file.parent().unwrap())
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(dir_mode & 0o777, 0o700);
    // Without XDG_DATA_HOME: ~/.local/share.
    let added = bin()
        .args(["patients", "add", "D2", "--height", "1.70", "--mass", "65"])
        .env_remove("XDG_DATA_HOME")
        .env("HOME", &home)
        .output()
        .unwrap();
    assert!(added.status.success(), "{added:?}");
    assert!(home.join(".local/share/knee-rehab/sessions.db").is_file());
    // Neither: a clear error asking for --db.
    let none = bin()
        .args(["patients", "list"])
        .env_remove("XDG_DATA_HOME")
        .env_remove("HOME")
        .output()
        .unwrap();
    assert_eq!(none.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&none.stderr).contains("give --db PATH"));
}

#[test]
fn a_session_cut_short_by_max_time_is_interrupted_with_that_cause() {
    let store = test_store("max_time");
    let patient = unique_patient("cut");
    add_patient(&store, &patient, "1.70", "65");
    let out = short_session(&store, &patient, "cut", &["--max-time", "5"]);
    assert!(out.status.success(), "{out:?}");
    let json = history_json(&store, &patient);
    let s = &json["sessions"][0];
    check_contract(s);
    assert_eq!(s["status"], "interrupted");
    assert_eq!(s["cause"], "cut short by --max-time 5 s");
    let recorded = s["recorded_s"].as_f64().unwrap();
    assert!((recorded - 5.0).abs() < 0.01, "{recorded}");
}

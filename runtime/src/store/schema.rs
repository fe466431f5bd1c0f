//! The store's schema and its migrations: an ordered list of versioned steps, each applied once
//! in its own transaction and recorded in `schema_migrations`. A store newer than this program
//! is refused rather than guessed at. One text serves both backends; only an identity column is
//! spelt per dialect (SQLite's rowid alias, PostgreSQL's identity).

use super::{Dialect, SqlValue, Store, StoreError, now_utc};

/// One step of the schema.
struct Migration {
    version: i64,
    name: &'static str,
    /// Statements separated by `;`; `{ID}` is the dialect's auto-numbered primary key.
    sql: &'static str,
}

/// The steps, oldest first. Never edit a released step: add one.
const MIGRATIONS: &[Migration] = &[Migration {
    version: 1,
    name: "patients, sessions, their events, samples and files, refused set-ups",
    sql: "
CREATE TABLE patients (
    id TEXT PRIMARY KEY,
    created TEXT NOT NULL,
    height_m DOUBLE PRECISION NOT NULL,
    body_mass_kg DOUBLE PRECISION NOT NULL,
    measured_thigh_m DOUBLE PRECISION,
    measured_leg_m DOUBLE PRECISION,
    force_height BIGINT NOT NULL DEFAULT 0
);
CREATE TABLE sessions (
    id {ID},
    patient_id TEXT NOT NULL REFERENCES patients (id),
    started TEXT NOT NULL,
    ended TEXT,
    backend TEXT NOT NULL,
    routine TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    model TEXT NOT NULL,
    params_json TEXT NOT NULL,
    faults_json TEXT NOT NULL,
    prescribed_hip_lo_deg DOUBLE PRECISION NOT NULL,
    prescribed_hip_hi_deg DOUBLE PRECISION NOT NULL,
    prescribed_knee_lo_deg DOUBLE PRECISION NOT NULL,
    prescribed_knee_hi_deg DOUBLE PRECISION NOT NULL,
    speed_deg_per_min DOUBLE PRECISION NOT NULL,
    warm_up_cycles BIGINT NOT NULL,
    repetitions BIGINT NOT NULL,
    status TEXT NOT NULL
        CHECK (status IN ('running', 'completed', 'stopped', 'interrupted', 'failed')),
    cause TEXT,
    recorded_s DOUBLE PRECISION NOT NULL DEFAULT 0,
    hip_lo_deg DOUBLE PRECISION,
    hip_hi_deg DOUBLE PRECISION,
    knee_lo_deg DOUBLE PRECISION,
    knee_hi_deg DOUBLE PRECISION,
    peak_foot_force_n DOUBLE PRECISION,
    peak_link_torque_q1_nm DOUBLE PRECISION,
    peak_link_torque_q2_nm DOUBLE PRECISION,
    peak_motor_torque_q1_nm DOUBLE PRECISION,
    peak_motor_torque_q2_nm DOUBLE PRECISION,
    max_tracking_error_q1_deg DOUBLE PRECISION,
    max_tracking_error_q2_deg DOUBLE PRECISION,
    outcome_json TEXT,
    out_dir TEXT,
    writer_host TEXT NOT NULL,
    writer_pid BIGINT NOT NULL,
    heartbeat_ms BIGINT NOT NULL
);
CREATE INDEX sessions_by_patient ON sessions (patient_id, id);
CREATE INDEX sessions_running ON sessions (status);
CREATE TABLE session_events (
    session_id BIGINT NOT NULL REFERENCES sessions (id),
    seq BIGINT NOT NULL,
    t_s DOUBLE PRECISION NOT NULL,
    kind TEXT NOT NULL,
    cause TEXT NOT NULL,
    PRIMARY KEY (session_id, seq)
);
CREATE TABLE session_samples (
    session_id BIGINT NOT NULL REFERENCES sessions (id),
    seq BIGINT NOT NULL,
    t_s DOUBLE PRECISION NOT NULL,
    hip_deg DOUBLE PRECISION,
    knee_deg DOUBLE PRECISION,
    ref_hip_deg DOUBLE PRECISION,
    ref_knee_deg DOUBLE PRECISION,
    heel_force_n DOUBLE PRECISION,
    link_torque_q1_nm DOUBLE PRECISION,
    link_torque_q2_nm DOUBLE PRECISION,
    PRIMARY KEY (session_id, seq)
);
CREATE TABLE session_files (
    session_id BIGINT NOT NULL REFERENCES sessions (id),
    path TEXT NOT NULL,
    PRIMARY KEY (session_id, path)
);
CREATE TABLE refusals (
    id {ID},
    patient_id TEXT NOT NULL REFERENCES patients (id),
    at TEXT NOT NULL,
    routine TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    reason TEXT NOT NULL
);
CREATE INDEX refusals_by_patient ON refusals (patient_id, id);
",
}];

/// The PostgreSQL advisory lock that serialises migrations (an arbitrary, fixed number).
const MIGRATION_LOCK: i64 = 1_488_214;

/// The schema version this program writes and reads.
pub const SCHEMA_VERSION: i64 = 1;

fn identity(dialect: Dialect) -> &'static str {
    match dialect {
        Dialect::Sqlite => "INTEGER PRIMARY KEY AUTOINCREMENT",
        Dialect::Postgres => "BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY",
    }
}

/// The version the store is at (0: new).
fn current_version(store: &mut Store) -> Result<i64, StoreError> {
    let rows = store.query(
        "reading the schema version",
        "SELECT COALESCE(MAX(version), 0) FROM schema_migrations",
        &[],
    )?;
    Ok(rows
        .first()
        .and_then(|r| r.first())
        .and_then(SqlValue::as_i64)
        .unwrap_or(0))
}

/// Brings the store to [`SCHEMA_VERSION`]; refuses a newer one.
pub(super) fn migrate(store: &mut Store) -> Result<(), StoreError> {
    debug_assert_eq!(MIGRATIONS.last().map(|m| m.version), Some(SCHEMA_VERSION));
    let create = "CREATE TABLE IF NOT EXISTS schema_migrations (version BIGINT PRIMARY KEY, \
                  name TEXT NOT NULL, applied TEXT NOT NULL)";
    let r = match store.dialect() {
        // SQLite serialises schema changes itself.
        Dialect::Sqlite => store.conn.batch(create),
        // PostgreSQL's IF NOT EXISTS races between two sessions creating the table at once
        // (a duplicate type): the first creates it under the lock, the second finds it.
        Dialect::Postgres => store.conn.batch(&format!(
            "BEGIN; SELECT pg_advisory_xact_lock({MIGRATION_LOCK}); {create}; COMMIT"
        )),
    };
    r.map_err(store.query_error("creating the migrations table"))?;
    let found = current_version(store)?;
    if found > SCHEMA_VERSION {
        return Err(StoreError::SchemaTooNew {
            location: store.location.clone(),
            found,
            known: SCHEMA_VERSION,
        });
    }
    for m in MIGRATIONS.iter().filter(|m| m.version > found) {
        let what = format!("migrating to schema version {} ({})", m.version, m.name);
        store.transaction(&what, |s| {
            if s.dialect() == Dialect::Postgres {
                // Two programs opening a new server store at once: the second waits here,
                // then finds the step applied.
                s.query(
                    &what,
                    &format!("SELECT pg_advisory_xact_lock({MIGRATION_LOCK})"),
                    &[],
                )?;
            }
            // Re-read under the writer's lock: another program may have migrated meanwhile.
            if current_version(s)? >= m.version {
                return Ok(());
            }
            let sql = m.sql.replace("{ID}", identity(s.dialect()));
            let r = s.conn.batch(&sql);
            r.map_err(s.query_error(&what))?;
            s.execute(
                &what,
                "INSERT INTO schema_migrations (version, name, applied) VALUES ($1, $2, $3)",
                &[
                    SqlValue::int(m.version),
                    SqlValue::text(m.name),
                    SqlValue::text(now_utc()),
                ],
            )?;
            Ok(())
        })?;
    }
    Ok(())
}

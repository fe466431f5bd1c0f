//! The patient and session store: who the patients are (a pseudonymous identifier, their
//! anthropometry and measured lengths), every session they had (routine and settings, model and
//! parameters, ROM reached, peaks, tracking, every event, the final status, the session's
//! files) and every set-up that was refused. A session is written as it happens (see
//! [`recorder`]), so that a session killed at any moment leaves a consistent store whose row
//! reads `interrupted` on the next open.
//!
//! One set of SQL statements serves both backends: the embedded SQLite database (always built,
//! compiled in by `rusqlite`'s `bundled` feature) and, behind the `postgres` feature, a
//! PostgreSQL server. Both speak through [`Connection`]: parameters are always bound (`$1`,
//! `$2`, … in the text, which SQLite reads as named parameters in order), never spliced in,
//! because every string here (a patient identifier above all) comes from a user.

pub mod history;
pub mod html;
#[cfg(feature = "postgres")]
mod postgres;
pub mod recorder;
mod schema;
mod sqlite;

use std::fmt;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use thiserror::Error;

use crate::patient::{Patient, PatientError, PatientSpec};

pub use schema::SCHEMA_VERSION;

/// Where the store is: a file (SQLite) or a PostgreSQL server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoreLocation {
    Sqlite(PathBuf),
    Postgres(String),
}

impl StoreLocation {
    /// Reads `--db`: `postgres://…` or `postgresql://…` is a server, anything else without a
    /// `scheme://` is a file path.
    pub fn parse(db: &str) -> Result<Self, StoreError> {
        if db.trim().is_empty() {
            return Err(StoreError::BadLocation {
                given: db.to_string(),
                reason: "it is empty".into(),
            });
        }
        if db.starts_with("postgres://") || db.starts_with("postgresql://") {
            return Ok(Self::Postgres(db.to_string()));
        }
        if let Some((scheme, _)) = db.split_once("://")
            && !scheme.is_empty()
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '+')
        {
            return Err(StoreError::BadLocation {
                given: redact(db),
                reason: format!("unknown scheme {scheme:?}: give a file path or a postgres:// URL"),
            });
        }
        Ok(Self::Sqlite(PathBuf::from(db)))
    }

    /// The default store: `$XDG_DATA_HOME/knee-rehab/sessions.db`, else
    /// `$HOME/.local/share/knee-rehab/sessions.db`.
    pub fn default_path() -> Result<PathBuf, StoreError> {
        let from = |var: &str| {
            std::env::var_os(var)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        let base = from("XDG_DATA_HOME")
            .filter(|p| p.is_absolute())
            .or_else(|| from("HOME").map(|h| h.join(".local").join("share")))
            .ok_or(StoreError::NoDefaultLocation)?;
        Ok(base.join("knee-rehab").join("sessions.db"))
    }

    /// `--db` if given, else the default.
    pub fn from_option(db: Option<&str>) -> Result<Self, StoreError> {
        match db {
            Some(d) => Self::parse(d),
            None => Ok(Self::Sqlite(Self::default_path()?)),
        }
    }
}

impl fmt::Display for StoreLocation {
    /// A path as it is; a URL without its password.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sqlite(p) => write!(f, "{}", p.display()),
            Self::Postgres(url) => write!(f, "{}", redact(url)),
        }
    }
}

/// A URL with any password replaced by `***` (error messages must not leak it).
fn redact(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_string();
    };
    let (authority, tail) = match rest.find(['/', '?']) {
        Some(i) => rest.split_at(i),
        None => (rest, ""),
    };
    match authority.rsplit_once('@') {
        Some((user_info, host)) => match user_info.split_once(':') {
            Some((user, _)) => format!("{scheme}://{user}:***@{host}{tail}"),
            None => url.to_string(),
        },
        None => url.to_string(),
    }
}

/// What went wrong with the store, with where and why.
#[derive(Debug, Error)]
pub enum StoreError {
    #[error("--db {given:?}: {reason}")]
    BadLocation { given: String, reason: String },
    #[error("no default session store: neither XDG_DATA_HOME nor HOME is set; give --db PATH")]
    NoDefaultLocation,
    #[error("session store {location}: {reason}")]
    Open { location: String, reason: String },
    #[error("session store {location}: {what}: {reason}")]
    Query {
        location: String,
        what: String,
        reason: String,
    },
    #[error(
        "session store {location}: its schema is version {found}, newer than this program's \
         {known}: use a newer knee-rehab"
    )]
    SchemaTooNew {
        location: String,
        found: i64,
        known: i64,
    },
    #[error(
        "session store {location}: no patient {id:?} (add them with `knee-rehab patients add`)"
    )]
    UnknownPatient { location: String, id: String },
    #[error("session store {location}: patient {id:?} already exists")]
    PatientExists { location: String, id: String },
    #[error("patient identifier {id:?}: {reason}")]
    BadPatientId { id: String, reason: String },
    #[error("session store {location}: patient {id:?}: {source}")]
    Patient {
        location: String,
        id: String,
        #[source]
        source: PatientError,
    },
    #[error("{0}: PostgreSQL support is not compiled in (build with --features postgres)")]
    PostgresNotBuilt(String),
    #[error("session store {location}: the session writer stopped: {reason}")]
    Writer { location: String, reason: String },
}

/// A bound parameter or a column read back. Typed even when NULL: PostgreSQL checks the type
/// of every parameter against its column.
#[derive(Debug, Clone, PartialEq)]
pub enum SqlValue {
    Int(Option<i64>),
    Real(Option<f64>),
    Text(Option<String>),
}

impl SqlValue {
    pub fn int(v: i64) -> Self {
        Self::Int(Some(v))
    }
    pub fn real(v: f64) -> Self {
        // NaN and ±∞ have no SQL representation that both backends read back: NULL (unknown).
        Self::Real(Some(v).filter(|v| v.is_finite()))
    }
    pub fn text(v: impl Into<String>) -> Self {
        Self::Text(Some(v.into()))
    }
    fn as_i64(&self) -> Option<i64> {
        match self {
            Self::Int(v) => *v,
            Self::Real(v) => v.map(|x| x as i64),
            Self::Text(_) => None,
        }
    }
    fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Real(v) => *v,
            Self::Int(v) => v.map(|x| x as f64),
            Self::Text(_) => None,
        }
    }
    fn as_str(&self) -> Option<&str> {
        match self {
            Self::Text(v) => v.as_deref(),
            _ => None,
        }
    }
}

/// Which SQL dialect a connection speaks where the two differ (only the DDL of an identity
/// column, how a writer takes its lock and the integrity check).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

/// One open connection to a backend.
pub(crate) trait Connection: Send {
    fn dialect(&self) -> Dialect;
    /// Runs one statement; returns the rows it changed.
    fn execute(&mut self, sql: &str, params: &[SqlValue]) -> Result<u64, String>;
    /// Runs one query; returns its rows.
    fn query(&mut self, sql: &str, params: &[SqlValue]) -> Result<Vec<Vec<SqlValue>>, String>;
    /// Runs statements without parameters (DDL, BEGIN, COMMIT).
    fn batch(&mut self, sql: &str) -> Result<(), String>;
}

/// A patient as stored: the identifier and what the anthropometry is built from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatientRecord {
    pub id: String,
    pub created: String,
    pub height_m: f64,
    pub body_mass_kg: f64,
    /// Measured hip–knee length, m (else the table's estimate).
    pub measured_thigh_m: Option<f64>,
    /// Measured knee–ankle length, m.
    pub measured_leg_m: Option<f64>,
    /// Accept a height outside the tables' range.
    pub force_height: bool,
}

impl PatientRecord {
    /// The patient's estimated leg, as `simulate` builds it from the same numbers.
    pub fn spec(&self) -> PatientSpec {
        let mut spec = PatientSpec::new(self.height_m, self.body_mass_kg);
        if let Some(t) = self.measured_thigh_m {
            spec = spec.measured_thigh(t);
        }
        if let Some(l) = self.measured_leg_m {
            spec = spec.measured_leg(l);
        }
        if self.force_height {
            spec = spec.force_height();
        }
        spec
    }
}

/// A set-up refused before any motion (the capacity check): not a session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Refusal {
    pub at: String,
    pub routine: String,
    pub reason: String,
}

/// Longest patient identifier accepted.
pub const MAX_PATIENT_ID_LEN: usize = 64;

/// Checks a patient identifier: 1–64 characters, no control characters. Anything else is
/// allowed (and made harmless by bound parameters and escaping): the identifier is the
/// clinic's pseudonym, whatever its scheme.
pub fn check_patient_id(id: &str) -> Result<(), StoreError> {
    let bad = |reason: &str| StoreError::BadPatientId {
        id: id.to_string(),
        reason: reason.to_string(),
    };
    if id.is_empty() {
        return Err(bad("it is empty"));
    }
    if id.chars().count() > MAX_PATIENT_ID_LEN {
        return Err(bad(&format!("longer than {MAX_PATIENT_ID_LEN} characters")));
    }
    if id.chars().any(char::is_control) {
        return Err(bad("it contains control characters"));
    }
    if id.trim() != id {
        return Err(bad("it starts or ends with white space"));
    }
    Ok(())
}

/// The store, open.
pub struct Store {
    conn: Box<dyn Connection>,
    location: String,
}

impl Store {
    /// Opens (creating it if needed) the store at `location`, brings its schema up to date, and
    /// marks every session whose writer is gone `interrupted`.
    pub fn open(location: &StoreLocation) -> Result<Self, StoreError> {
        Self::connect(location)
    }

    /// Opens a store that must exist already (what the commands that only read take, so that
    /// a mistyped `--db` says so instead of showing a new, empty store).
    pub fn open_existing(location: &StoreLocation) -> Result<Self, StoreError> {
        if let StoreLocation::Sqlite(path) = location
            && !path.exists()
        {
            return Err(StoreError::Open {
                location: location.to_string(),
                reason: "no such file: nothing recorded there yet (`knee-rehab patients add`                          creates the store)"
                    .into(),
            });
        }
        Self::connect(location)
    }

    fn connect(location: &StoreLocation) -> Result<Self, StoreError> {
        let conn: Box<dyn Connection> = match location {
            StoreLocation::Sqlite(path) => Box::new(sqlite::open(path)?),
            #[cfg(feature = "postgres")]
            StoreLocation::Postgres(url) => Box::new(postgres::open(url)?),
            #[cfg(not(feature = "postgres"))]
            StoreLocation::Postgres(_) => {
                return Err(StoreError::PostgresNotBuilt(location.to_string()));
            }
        };
        let mut store = Self {
            conn,
            location: location.to_string(),
        };
        schema::migrate(&mut store)?;
        recorder::mark_interrupted(&mut store)?;
        Ok(store)
    }

    /// Where the store is (a URL without its password), for messages.
    pub fn location(&self) -> &str {
        &self.location
    }

    pub fn dialect(&self) -> Dialect {
        self.conn.dialect()
    }

    fn query_error(&self, what: &str) -> impl Fn(String) -> StoreError + '_ {
        let what = what.to_string();
        move |reason| StoreError::Query {
            location: self.location.clone(),
            what: what.clone(),
            reason,
        }
    }

    pub(crate) fn execute(
        &mut self,
        what: &str,
        sql: &str,
        params: &[SqlValue],
    ) -> Result<u64, StoreError> {
        let r = self.conn.execute(sql, params);
        r.map_err(self.query_error(what))
    }

    pub(crate) fn query(
        &mut self,
        what: &str,
        sql: &str,
        params: &[SqlValue],
    ) -> Result<Vec<Vec<SqlValue>>, StoreError> {
        let r = self.conn.query(sql, params);
        r.map_err(self.query_error(what))
    }

    /// Runs `body` in one transaction (a writer's lock taken at once on SQLite, so that two
    /// writers queue instead of failing on a lock upgrade); rolled back if it fails.
    pub(crate) fn transaction<T>(
        &mut self,
        what: &str,
        body: impl FnOnce(&mut Self) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let begin = match self.dialect() {
            Dialect::Sqlite => "BEGIN IMMEDIATE",
            Dialect::Postgres => "BEGIN",
        };
        let r = self.conn.batch(begin);
        r.map_err(self.query_error(what))?;
        match body(self) {
            Ok(v) => {
                let r = self.conn.batch("COMMIT");
                r.map_err(self.query_error(what))?;
                Ok(v)
            }
            Err(e) => {
                // The error that matters is the body's; a failed rollback leaves the
                // transaction to die with the connection.
                let _ = self.conn.batch("ROLLBACK");
                Err(e)
            }
        }
    }

    /// Adds a patient; refuses an identifier already there.
    pub fn add_patient(
        &mut self,
        id: &str,
        spec: &PatientSpec,
    ) -> Result<PatientRecord, StoreError> {
        check_patient_id(id)?;
        // The anthropometry must build now, not at the first session.
        let record = PatientRecord {
            id: id.to_string(),
            created: now_utc(),
            height_m: spec.height_m,
            body_mass_kg: spec.body_mass_kg,
            measured_thigh_m: spec.measured.thigh_m,
            measured_leg_m: spec.measured.leg_m,
            force_height: spec.force_height,
        };
        record
            .spec()
            .build()
            .map_err(|source| StoreError::Patient {
                location: self.location.clone(),
                id: id.to_string(),
                source,
            })?;
        self.transaction("adding a patient", |s| {
            if s.find_patient(id)?.is_some() {
                return Err(StoreError::PatientExists {
                    location: s.location.clone(),
                    id: id.to_string(),
                });
            }
            s.execute(
                "adding a patient",
                "INSERT INTO patients (id, created, height_m, body_mass_kg, measured_thigh_m, \
                 measured_leg_m, force_height) VALUES ($1, $2, $3, $4, $5, $6, $7)",
                &[
                    SqlValue::text(id),
                    SqlValue::text(&record.created),
                    SqlValue::real(record.height_m),
                    SqlValue::real(record.body_mass_kg),
                    SqlValue::Real(record.measured_thigh_m),
                    SqlValue::Real(record.measured_leg_m),
                    SqlValue::int(i64::from(record.force_height)),
                ],
            )?;
            Ok(())
        })?;
        Ok(record)
    }

    /// The patient `id`, if stored.
    pub fn find_patient(&mut self, id: &str) -> Result<Option<PatientRecord>, StoreError> {
        let rows = self.query(
            "reading a patient",
            &format!("SELECT {PATIENT_COLUMNS} FROM patients WHERE id = $1"),
            &[SqlValue::text(id)],
        )?;
        Ok(rows.first().map(|r| patient_from_row(r)))
    }

    /// The patient `id`, or a clear error naming the store.
    pub fn patient(&mut self, id: &str) -> Result<PatientRecord, StoreError> {
        self.find_patient(id)?
            .ok_or_else(|| StoreError::UnknownPatient {
                location: self.location.clone(),
                id: id.to_string(),
            })
    }

    /// The patient's leg, built from the stored anthropometry.
    pub fn build_patient(&mut self, id: &str) -> Result<(PatientRecord, Patient), StoreError> {
        let record = self.patient(id)?;
        let patient = record
            .spec()
            .build()
            .map_err(|source| StoreError::Patient {
                location: self.location.clone(),
                id: id.to_string(),
                source,
            })?;
        Ok((record, patient))
    }

    /// Every patient, by identifier.
    pub fn patients(&mut self) -> Result<Vec<PatientRecord>, StoreError> {
        let rows = self.query(
            "listing patients",
            &format!("SELECT {PATIENT_COLUMNS} FROM patients ORDER BY id"),
            &[],
        )?;
        Ok(rows.iter().map(|r| patient_from_row(r)).collect())
    }

    /// How many sessions and refusals the patient has.
    pub fn counts(&mut self, id: &str) -> Result<(i64, i64), StoreError> {
        let count = |s: &mut Self, table: &str| -> Result<i64, StoreError> {
            let rows = s.query(
                "counting",
                &format!("SELECT COUNT(*) FROM {table} WHERE patient_id = $1"),
                &[SqlValue::text(id)],
            )?;
            Ok(rows
                .first()
                .and_then(|r| r.first())
                .and_then(SqlValue::as_i64)
                .unwrap_or(0))
        };
        Ok((count(self, "sessions")?, count(self, "refusals")?))
    }

    /// Records that the set-up refused this patient (no session was started).
    pub fn record_refusal(
        &mut self,
        patient_id: &str,
        routine: &str,
        settings_json: &str,
        reason: &str,
    ) -> Result<(), StoreError> {
        self.patient(patient_id)?;
        self.transaction("recording a refusal", |s| {
            s.execute(
                "recording a refusal",
                "INSERT INTO refusals (patient_id, at, routine, settings_json, reason) \
                 VALUES ($1, $2, $3, $4, $5)",
                &[
                    SqlValue::text(patient_id),
                    SqlValue::text(now_utc()),
                    SqlValue::text(routine),
                    SqlValue::text(settings_json),
                    SqlValue::text(reason),
                ],
            )?;
            Ok(())
        })
    }

    /// The patient's refusals, oldest first.
    pub fn refusals(&mut self, patient_id: &str) -> Result<Vec<Refusal>, StoreError> {
        let rows = self.query(
            "reading refusals",
            "SELECT at, routine, reason FROM refusals WHERE patient_id = $1 ORDER BY id",
            &[SqlValue::text(patient_id)],
        )?;
        Ok(rows
            .iter()
            .map(|r| Refusal {
                at: text(&r[0]),
                routine: text(&r[1]),
                reason: text(&r[2]),
            })
            .collect())
    }

    /// The backend's own consistency check: SQLite's `PRAGMA integrity_check` ("ok" when
    /// sound); PostgreSQL keeps its own (it answers "ok" once the connection works).
    pub fn integrity_check(&mut self) -> Result<String, StoreError> {
        match self.dialect() {
            Dialect::Sqlite => {
                let rows = self.query("checking integrity", "PRAGMA integrity_check", &[])?;
                Ok(rows
                    .iter()
                    .map(|r| text(&r[0]))
                    .collect::<Vec<_>>()
                    .join("; "))
            }
            Dialect::Postgres => {
                self.query("checking the connection", "SELECT 1", &[])?;
                Ok("ok".into())
            }
        }
    }
}

const PATIENT_COLUMNS: &str =
    "id, created, height_m, body_mass_kg, measured_thigh_m, measured_leg_m, force_height";

fn patient_from_row(r: &[SqlValue]) -> PatientRecord {
    PatientRecord {
        id: text(&r[0]),
        created: text(&r[1]),
        height_m: r[2].as_f64().unwrap_or(f64::NAN),
        body_mass_kg: r[3].as_f64().unwrap_or(f64::NAN),
        measured_thigh_m: r[4].as_f64(),
        measured_leg_m: r[5].as_f64(),
        force_height: r[6].as_i64().unwrap_or(0) != 0,
    }
}

fn text(v: &SqlValue) -> String {
    v.as_str().unwrap_or_default().to_string()
}

/// Milliseconds since the Unix epoch, now.
pub(crate) fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Now, as ISO 8601 UTC to the millisecond.
pub(crate) fn now_utc() -> String {
    iso_utc(now_ms())
}

/// A Unix time in ms as `YYYY-MM-DDTHH:MM:SS.mmmZ` (proleptic Gregorian; Howard Hinnant's
/// days-to-civil), so that text order is time order in both backends.
pub(crate) fn iso_utc(ms: i64) -> String {
    let (days, rem) = (ms.div_euclid(86_400_000), ms.rem_euclid(86_400_000));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let (h, m, s, milli) = (
        rem / 3_600_000,
        rem / 60_000 % 60,
        rem / 1000 % 60,
        rem % 1000,
    );
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{milli:03}Z")
}

/// The host this process runs on (to tell a live writer on this machine from a dead one).
pub(crate) fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_dates_are_civil_dates() {
        assert_eq!(iso_utc(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(iso_utc(951_782_400_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(iso_utc(1_797_500_000_123), "2026-12-17T09:33:20.123Z");
    }

    #[test]
    fn locations_are_read_and_passwords_hidden() {
        assert_eq!(
            StoreLocation::parse("a/b.db").unwrap(),
            StoreLocation::Sqlite("a/b.db".into())
        );
        let pg = StoreLocation::parse("postgres://u:secret@localhost/db").unwrap();
        assert_eq!(pg.to_string(), "postgres://u:***@localhost/db");
        let err = StoreLocation::parse("mysql://u:secret@h/db")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("unknown scheme") && !err.contains("secret"),
            "{err}"
        );
        assert!(StoreLocation::parse("").is_err());
    }

    #[test]
    fn patient_ids_are_checked() {
        assert!(check_patient_id("P-001").is_ok());
        assert!(check_patient_id("'; DROP TABLE patients; --").is_ok());
        assert!(check_patient_id("").is_err());
        assert!(check_patient_id("a\nb").is_err());
        assert!(check_patient_id(&"x".repeat(65)).is_err());
    }
}

//! The embedded backend: one SQLite file (the library compiled in), in WAL mode so that readers
//! never wait for the session writing, with full synchronous commits so that what a commit
//! returned for is on disk. The file is created readable and writable by its owner only
//! (SQLite gives its `-wal` and `-shm` files the same mode), and an existing file that is not
//! an SQLite database, or is another program's, is refused with its path rather than written.

use std::fs::{self, OpenOptions};
use std::io::Read;
#[cfg(unix)]
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::Path;
use std::time::Duration;

use rusqlite::types::{Value, ValueRef};
use rusqlite::{OpenFlags, params_from_iter};

use super::{Connection, Dialect, SqlValue, StoreError};

/// How long a writer waits for another's transaction before giving up.
const BUSY_TIMEOUT: Duration = Duration::from_secs(10);

pub(super) struct Sqlite {
    conn: rusqlite::Connection,
}

fn open_error(path: &Path, reason: impl std::fmt::Display) -> StoreError {
    StoreError::Open {
        location: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// Creates the file (mode 0600) and its directory (0700) if needed; tightens an existing
/// file's mode to 0600.
fn prepare_file(path: &Path) -> Result<(), StoreError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.exists()
    {
        let mut builder = fs::DirBuilder::new();
        builder.recursive(true);
        #[cfg(unix)]
        builder.mode(0o700);
        builder
            .create(dir)
            .map_err(|e| open_error(path, format!("cannot create its directory: {e}")))?;
    }
    let mut options = OpenOptions::new();
    options.read(true).write(true).create(true).truncate(false);
    #[cfg(unix)]
    options.mode(0o600);
    let mut file = options
        .open(path)
        .map_err(|e| open_error(path, format!("cannot open it: {e}")))?;
    let meta = file
        .metadata()
        .map_err(|e| open_error(path, format!("cannot read its metadata: {e}")))?;
    if !meta.is_file() {
        return Err(open_error(path, "not a regular file"));
    }
    #[cfg(unix)]
    if meta.permissions().mode() & 0o077 != 0 {
        fs::set_permissions(path, fs::Permissions::from_mode(0o600))
            .map_err(|e| open_error(path, format!("cannot make it private to its owner: {e}")))?;
    }
    // An existing file must be an SQLite database: SQLite would otherwise only say so at the
    // first statement, in its own words.
    let mut header = [0u8; 16];
    let n = file
        .read(&mut header)
        .map_err(|e| open_error(path, format!("cannot read it: {e}")))?;
    if n > 0 && header[..n] != b"SQLite format 3\0"[..n] {
        return Err(open_error(
            path,
            "not an SQLite database (its header is not \"SQLite format 3\"): \
             not a knee-rehab session store",
        ));
    }
    Ok(())
}

pub(super) fn open(path: &Path) -> Result<Sqlite, StoreError> {
    prepare_file(path)?;
    let flags = OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let conn = rusqlite::Connection::open_with_flags(path, flags)
        .map_err(|e| open_error(path, format!("cannot open it as SQLite: {e}")))?;
    conn.busy_timeout(BUSY_TIMEOUT)
        .map_err(|e| open_error(path, e))?;
    let pragma = |sql: &str| {
        conn.execute_batch(sql)
            .map_err(|e| open_error(path, format!("{sql}: {e}")))
    };
    // WAL: readers see the last commit while a session writes; FULL: a commit survives a
    // power cut, not only a killed process.
    let mode: String = conn
        .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
        .map_err(|e| open_error(path, format!("cannot use it: {e}")))?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(open_error(
            path,
            format!("cannot switch it to WAL (journal mode stays {mode:?})"),
        ));
    }
    pragma("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON")?;
    // Someone else's database is not ours to add tables to.
    let tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_schema WHERE type = 'table'")
        .and_then(|mut s| {
            s.query_map([], |r| r.get::<_, String>(0))?
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| open_error(path, format!("cannot read its schema: {e}")))?;
    if !tables.is_empty() && !tables.iter().any(|t| t == "schema_migrations") {
        return Err(open_error(
            path,
            format!(
                "an SQLite database but not a knee-rehab session store (tables {}, no \
                 schema_migrations)",
                tables.join(", ")
            ),
        ));
    }
    Ok(Sqlite { conn })
}

fn to_sqlite(v: &SqlValue) -> Value {
    match v {
        SqlValue::Int(Some(i)) => Value::Integer(*i),
        SqlValue::Real(Some(x)) => Value::Real(*x),
        SqlValue::Text(Some(s)) => Value::Text(s.clone()),
        SqlValue::Int(None) | SqlValue::Real(None) | SqlValue::Text(None) => Value::Null,
    }
}

fn from_sqlite(v: ValueRef<'_>) -> SqlValue {
    match v {
        ValueRef::Null => SqlValue::Text(None),
        ValueRef::Integer(i) => SqlValue::Int(Some(i)),
        ValueRef::Real(x) => SqlValue::Real(Some(x)),
        ValueRef::Text(t) => SqlValue::Text(Some(String::from_utf8_lossy(t).into_owned())),
        ValueRef::Blob(b) => SqlValue::Text(Some(format!("<{} bytes>", b.len()))),
    }
}

/// The statements are written with `$1`, `$2`, … for both backends; SQLite reads those as
/// named parameters numbered in order of first appearance, so a statement must introduce them
/// in order for positional binding to be right. Checked on every statement (cheap: a few
/// names), so that a statement written out of order fails loudly instead of binding wrongly.
fn check_parameter_order(stmt: &rusqlite::Statement<'_>) -> Result<(), String> {
    for i in 1..=stmt.parameter_count() {
        let expected = format!("${i}");
        if stmt.parameter_name(i) != Some(expected.as_str()) {
            return Err(format!(
                "parameter {i} is {:?}, expected {expected} (parameters must appear in order)",
                stmt.parameter_name(i)
            ));
        }
    }
    Ok(())
}

impl Connection for Sqlite {
    fn dialect(&self) -> Dialect {
        Dialect::Sqlite
    }

    fn execute(&mut self, sql: &str, params: &[SqlValue]) -> Result<u64, String> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| e.to_string())?;
        check_parameter_order(&stmt)?;
        let n = stmt
            .execute(params_from_iter(params.iter().map(to_sqlite)))
            .map_err(|e| e.to_string())?;
        Ok(n as u64)
    }

    fn query(&mut self, sql: &str, params: &[SqlValue]) -> Result<Vec<Vec<SqlValue>>, String> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| e.to_string())?;
        check_parameter_order(&stmt)?;
        let width = stmt.column_count();
        let mut rows = stmt
            .query(params_from_iter(params.iter().map(to_sqlite)))
            .map_err(|e| e.to_string())?;
        let mut out = Vec::new();
        while let Some(row) = rows.next().map_err(|e| e.to_string())? {
            let mut values = Vec::with_capacity(width);
            for i in 0..width {
                values.push(from_sqlite(row.get_ref(i).map_err(|e| e.to_string())?));
            }
            out.push(values);
        }
        Ok(out)
    }

    fn batch(&mut self, sql: &str) -> Result<(), String> {
        self.conn.execute_batch(sql).map_err(|e| e.to_string())
    }
}

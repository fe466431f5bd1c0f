//! The server backend (feature `postgres`): the same schema and statements on a PostgreSQL
//! server, for a clinic whose devices share one store. A connection string
//! `postgres://user:password@host:port/database` is parsed by the `postgres` crate; errors name
//! the server without its password. Columns are read back by their declared types, the only
//! ones the schema uses (BIGINT, DOUBLE PRECISION, TEXT).

use std::str::FromStr;

use postgres::types::{ToSql, Type};
use postgres::{Client, Config, NoTls};

use super::{Connection, Dialect, SqlValue, StoreError, redact};

pub(super) struct Postgres {
    client: Client,
}

pub(super) fn open(url: &str) -> Result<Postgres, StoreError> {
    let location = redact(url);
    let config = Config::from_str(url).map_err(|e| StoreError::BadLocation {
        given: location.clone(),
        reason: format!("not a PostgreSQL connection string: {e}"),
    })?;
    let mut client = config.connect(NoTls).map_err(|e| StoreError::Open {
        location: location.clone(),
        reason: format!("cannot connect: {}", describe(e)),
    })?;
    // Warnings (an object that already exists) are not the user's business.
    client
        .batch_execute("SET client_min_messages = WARNING")
        .map_err(|e| StoreError::Open {
            location,
            reason: describe(e),
        })?;
    Ok(Postgres { client })
}

fn bind(params: &[SqlValue]) -> Vec<Box<dyn ToSql + Sync>> {
    params
        .iter()
        .map(|p| -> Box<dyn ToSql + Sync> {
            match p {
                SqlValue::Int(v) => Box::new(*v),
                SqlValue::Real(v) => Box::new(*v),
                SqlValue::Text(v) => Box::new(v.clone()),
            }
        })
        .collect()
}

/// The server's message with its detail (the bare `Display` often says only "db error").
fn describe(e: postgres::Error) -> String {
    match e.as_db_error() {
        Some(db) => match db.detail() {
            Some(d) => format!("{}: {d}", db.message()),
            None => db.message().to_string(),
        },
        None => {
            // The client's own errors ("error connecting to server") say why in their source.
            let mut text = e.to_string();
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                text.push_str(&format!(": {s}"));
                source = s.source();
            }
            text
        }
    }
}

impl Connection for Postgres {
    fn dialect(&self) -> Dialect {
        Dialect::Postgres
    }

    fn execute(&mut self, sql: &str, params: &[SqlValue]) -> Result<u64, String> {
        let boxed = bind(params);
        let refs: Vec<&(dyn ToSql + Sync)> = boxed.iter().map(|b| b.as_ref()).collect();
        self.client.execute(sql, &refs).map_err(describe)
    }

    fn query(&mut self, sql: &str, params: &[SqlValue]) -> Result<Vec<Vec<SqlValue>>, String> {
        let boxed = bind(params);
        let refs: Vec<&(dyn ToSql + Sync)> = boxed.iter().map(|b| b.as_ref()).collect();
        let rows = self.client.query(sql, &refs).map_err(describe)?;
        let mut out = Vec::with_capacity(rows.len());
        for row in rows {
            let mut values = Vec::with_capacity(row.len());
            for (i, column) in row.columns().iter().enumerate() {
                let t = column.type_();
                let v = if *t == Type::INT8 {
                    SqlValue::Int(row.try_get(i).map_err(describe)?)
                } else if *t == Type::INT4 {
                    SqlValue::Int(
                        row.try_get::<_, Option<i32>>(i)
                            .map_err(describe)?
                            .map(i64::from),
                    )
                } else if *t == Type::FLOAT8 {
                    SqlValue::Real(row.try_get(i).map_err(describe)?)
                } else if *t == Type::TEXT || *t == Type::VARCHAR {
                    SqlValue::Text(row.try_get(i).map_err(describe)?)
                } else if *t == Type::VOID {
                    SqlValue::Text(None)
                } else {
                    return Err(format!(
                        "column {} has type {t}, which the store does not use",
                        column.name()
                    ));
                };
                values.push(v);
            }
            out.push(values);
        }
        Ok(out)
    }

    fn batch(&mut self, sql: &str) -> Result<(), String> {
        self.client.batch_execute(sql).map_err(describe)
    }
}

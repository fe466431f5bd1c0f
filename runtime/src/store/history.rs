//! A patient's progress as the therapist reads it: every session in start order with its
//! status and cause, the ROM reached against the ROM prescribed, speed, repetitions, peak heel
//! force and every event, plus the set-ups that were refused. `knee-rehab history --json`
//! prints [`PatientHistory`] as it is: its first keys (`patient`, and per session `id`,
//! `started`, `routine`, `status`, `cause`, `rom_reached`, `peak_foot_force_n`, `events`) are
//! a contract; keys are only ever added after them.
//!
//! Everything is read in one snapshot, so that a session writing meanwhile is seen as of one
//! of its commits, never half of one.

use serde::Serialize;

use super::recorder::StoredSample;
use super::{Dialect, Refusal, SqlValue, Store, StoreError};

/// [lo, hi] of one joint, degrees; `null`s when nothing was recorded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointRanges {
    pub hip_deg: [Option<f64>; 2],
    pub knee_deg: [Option<f64>; 2],
}

/// One logged event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StoredEvent {
    /// Session time, s.
    pub t: f64,
    pub kind: String,
    pub cause: String,
}

/// One session as the store has it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionHistory {
    pub id: i64,
    pub started: String,
    pub routine: String,
    /// "running" (still being written), "completed", "stopped", "interrupted" or "failed".
    pub status: String,
    /// Why it stopped, was interrupted or failed; `null` when it completed.
    pub cause: Option<String>,
    /// Reached by the plant (every control cycle).
    pub rom_reached: JointRanges,
    pub peak_foot_force_n: Option<f64>,
    pub events: Vec<StoredEvent>,
    pub ended: Option<String>,
    pub backend: String,
    /// What the routine prescribed.
    pub rom_prescribed: JointRanges,
    pub speed_deg_per_min: Option<f64>,
    pub warm_up_cycles: Option<i64>,
    pub repetitions: Option<i64>,
    /// Session time recorded, s.
    pub recorded_s: Option<f64>,
    pub peak_link_torque_nm: [Option<f64>; 2],
    pub peak_motor_torque_nm: [Option<f64>; 2],
    pub max_tracking_error_deg: [Option<f64>; 2],
    pub model: String,
    /// The model's parameters, by the spec's names.
    pub params: serde_json::Value,
    /// The routine's settings, as `summary.json` has them.
    pub settings: serde_json::Value,
    pub faults: Vec<String>,
    pub out_dir: Option<String>,
    pub files: Vec<String>,
}

impl SessionHistory {
    /// Whether a protective stop ended or interrupted it.
    pub fn protective_stops(&self) -> impl Iterator<Item = &StoredEvent> {
        self.events.iter().filter(|e| e.kind == "protective_stop")
    }
}

/// A patient's sessions and refusals.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatientHistory {
    pub patient: String,
    pub sessions: Vec<SessionHistory>,
    /// Set-ups refused before any motion (the capacity check): not sessions.
    pub refusals: Vec<Refusal>,
}

const SESSION_COLUMNS: &str = "id, started, routine, status, cause, hip_lo_deg, hip_hi_deg, \
    knee_lo_deg, knee_hi_deg, peak_foot_force_n, ended, backend, prescribed_hip_lo_deg, \
    prescribed_hip_hi_deg, prescribed_knee_lo_deg, prescribed_knee_hi_deg, speed_deg_per_min, \
    warm_up_cycles, repetitions, recorded_s, peak_link_torque_q1_nm, peak_link_torque_q2_nm, \
    peak_motor_torque_q1_nm, peak_motor_torque_q2_nm, max_tracking_error_q1_deg, \
    max_tracking_error_q2_deg, model, faults_json, out_dir, params_json, settings_json";

fn text(v: &SqlValue) -> String {
    v.as_str().unwrap_or_default().to_string()
}

fn session_from_row(r: &[SqlValue]) -> SessionHistory {
    let f = |i: usize| r[i].as_f64();
    SessionHistory {
        id: r[0].as_i64().unwrap_or(0),
        started: text(&r[1]),
        routine: text(&r[2]),
        status: text(&r[3]),
        cause: r[4].as_str().map(str::to_owned),
        rom_reached: JointRanges {
            hip_deg: [f(5), f(6)],
            knee_deg: [f(7), f(8)],
        },
        peak_foot_force_n: f(9),
        events: Vec::new(),
        ended: r[10].as_str().map(str::to_owned),
        backend: text(&r[11]),
        rom_prescribed: JointRanges {
            hip_deg: [f(12), f(13)],
            knee_deg: [f(14), f(15)],
        },
        speed_deg_per_min: f(16),
        warm_up_cycles: r[17].as_i64(),
        repetitions: r[18].as_i64(),
        recorded_s: f(19),
        peak_link_torque_nm: [f(20), f(21)],
        peak_motor_torque_nm: [f(22), f(23)],
        max_tracking_error_deg: [f(24), f(25)],
        model: text(&r[26]),
        params: serde_json::from_str(&text(&r[29])).unwrap_or_default(),
        settings: serde_json::from_str(&text(&r[30])).unwrap_or_default(),
        faults: serde_json::from_str(&text(&r[27])).unwrap_or_default(),
        out_dir: r[28].as_str().map(str::to_owned),
        files: Vec::new(),
    }
}

impl Store {
    /// Runs `body` on one consistent snapshot (a read transaction).
    pub(crate) fn snapshot<T>(
        &mut self,
        what: &str,
        body: impl FnOnce(&mut Self) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let begin = match self.dialect() {
            // Deferred: the snapshot is taken at the first read and holds to COMMIT.
            Dialect::Sqlite => "BEGIN DEFERRED",
            Dialect::Postgres => "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY",
        };
        let r = self.conn.batch(begin);
        r.map_err(self.query_error(what))?;
        let out = body(self);
        let end = if out.is_ok() { "COMMIT" } else { "ROLLBACK" };
        let r = self.conn.batch(end);
        if out.is_ok() {
            r.map_err(self.query_error(what))?;
        }
        out
    }

    /// The patient's sessions in start order, with their events and files, and refusals.
    pub fn history(&mut self, patient_id: &str) -> Result<PatientHistory, StoreError> {
        self.snapshot("reading the patient's history", |s| {
            s.patient(patient_id)?;
            let rows = s.query(
                "reading sessions",
                &format!(
                    "SELECT {SESSION_COLUMNS} FROM sessions WHERE patient_id = $1 ORDER BY id"
                ),
                &[SqlValue::text(patient_id)],
            )?;
            let mut sessions: Vec<SessionHistory> =
                rows.iter().map(|r| session_from_row(r)).collect();
            for session in &mut sessions {
                let id = SqlValue::int(session.id);
                session.events = s
                    .query(
                        "reading events",
                        "SELECT t_s, kind, cause FROM session_events WHERE session_id = $1 \
                         ORDER BY seq",
                        std::slice::from_ref(&id),
                    )?
                    .iter()
                    .map(|r| StoredEvent {
                        t: r[0].as_f64().unwrap_or(f64::NAN),
                        kind: text(&r[1]),
                        cause: text(&r[2]),
                    })
                    .collect();
                session.files = s
                    .query(
                        "reading files",
                        "SELECT path FROM session_files WHERE session_id = $1 ORDER BY path",
                        &[id],
                    )?
                    .iter()
                    .map(|r| text(&r[0]))
                    .collect();
            }
            let refusals = s.refusals(patient_id)?;
            Ok(PatientHistory {
                patient: patient_id.to_string(),
                sessions,
                refusals,
            })
        })
    }

    /// The stored samples of one session, in time order.
    pub fn samples(&mut self, session_id: i64) -> Result<Vec<StoredSample>, StoreError> {
        let rows = self.query(
            "reading samples",
            "SELECT t_s, hip_deg, knee_deg, ref_hip_deg, ref_knee_deg, heel_force_n, \
             link_torque_q1_nm, link_torque_q2_nm FROM session_samples WHERE session_id = $1 \
             ORDER BY seq",
            &[SqlValue::int(session_id)],
        )?;
        Ok(rows
            .iter()
            .map(|r| {
                let f = |i: usize| r[i].as_f64().unwrap_or(f64::NAN);
                StoredSample {
                    t_s: f(0),
                    hip_deg: f(1),
                    knee_deg: f(2),
                    ref_deg: r[3].as_f64().zip(r[4].as_f64()).map(|(h, k)| [h, k]),
                    heel_force_n: f(5),
                    link_torque_nm: [f(6), f(7)],
                }
            })
            .collect())
    }
}

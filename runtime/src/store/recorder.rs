//! A session written as it happens. The row is created `running` before the first motion; the
//! control loop hands samples and events to a writer thread (the loop never waits for a disk),
//! which commits them with the figures so far and a heartbeat in one transaction every
//! [`COMMIT_PERIOD`] and at once after every event; the session's end replaces the row's
//! figures by the final ones and its events by the final merged list.
//!
//! A session whose program died (killed, crashed, power cut) leaves its row `running` with
//! everything committed up to then. The next open of the store marks it `interrupted`: at once
//! when its writer was a process on this host that no longer exists, otherwise when its
//! heartbeat is older than [`STALE_AFTER`] (another device of the clinic, whose process this
//! host cannot see).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::Value;

use super::{SqlValue, Store, StoreError, host_name, iso_utc, now_ms, now_utc};
use crate::routine::{Exercise, TherapySettings};
use crate::safety::events::{Event, EventKind};
use crate::session::{Record, SessionObserver, SessionRun, SessionStats, SessionStatus};

/// Longest time between two commits of a running session (wall clock).
pub const COMMIT_PERIOD: Duration = Duration::from_millis(250);
/// A running session whose heartbeat is older than this is taken as dead.
pub const STALE_AFTER: Duration = Duration::from_secs(60);
/// Session time between two stored samples (the progress page's plots), s.
pub const SAMPLE_PERIOD_S: f64 = 0.1;

/// A session's final status in the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredStatus {
    /// The routine ran to its end.
    Completed,
    /// A protective stop ended it and held the leg (the cause says why it stopped).
    Stopped,
    /// Cut short: by `--max-time`, or the program died before closing the session.
    Interrupted,
    /// It ran and failed (the leg not held, the simulation failed, or it could not start).
    Failed,
}

impl StoredStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Stopped => "stopped",
            Self::Interrupted => "interrupted",
            Self::Failed => "failed",
        }
    }
}

/// The routine's name as the command line spells it.
pub fn routine_name(settings: &TherapySettings) -> &'static str {
    match settings.exercise {
        Exercise::HeelSlide => "knee-flexion",
        Exercise::StraightLegRaise => "leg-raise",
    }
}

/// What is known when a session starts.
#[derive(Debug, Clone)]
pub struct SessionStart<'a> {
    pub patient_id: &'a str,
    /// "simulator" or "hardware".
    pub backend: &'a str,
    pub settings: &'a TherapySettings,
    pub model: &'a str,
    /// The model's parameters, by the spec's names.
    pub params: Vec<(String, f64)>,
    /// The injected faults, as given on the command line.
    pub faults: &'a [String],
    pub out_dir: Option<&'a Path>,
}

/// How a session ended, as the store records it.
#[derive(Debug, Clone)]
pub struct SessionEnd {
    pub status: StoredStatus,
    pub cause: Option<String>,
    /// The final event list (replaces what was committed during the session).
    pub events: Option<Vec<Event>>,
    pub stats: Option<SessionStats>,
    /// `summary.json`'s `outcome`, when there is one.
    pub outcome: Option<Value>,
}

impl SessionEnd {
    /// The simulator's outcome in the store's terms: `completed`; `stopped_held` is `stopped`
    /// with the first protective stop's cause; `interrupted` (by `--max-time`); `failed` with
    /// its reasons.
    pub fn from_run(run: &SessionRun, max_time_s: Option<f64>) -> Self {
        let first_stop = run
            .events
            .iter()
            .find(|e| e.kind == EventKind::ProtectiveStop)
            .map(|e| e.cause.clone());
        let (status, cause) = match run.outcome.status {
            SessionStatus::Completed => (StoredStatus::Completed, None),
            SessionStatus::StoppedHeld => (
                StoredStatus::Stopped,
                Some(first_stop.unwrap_or_else(|| "protective stop".into())),
            ),
            SessionStatus::Interrupted => (
                StoredStatus::Interrupted,
                Some(match max_time_s {
                    Some(t) => format!("cut short by --max-time {t} s"),
                    None => "cut short before the routine's end".into(),
                }),
            ),
            SessionStatus::Failed => (StoredStatus::Failed, Some(run.outcome.reasons.join("; "))),
        };
        Self {
            status,
            cause,
            events: Some(run.events.clone()),
            stats: Some(run.stats.clone()),
            outcome: serde_json::to_value(&run.outcome).ok(),
        }
    }

    /// A session whose row was created but which could not run (the error says why).
    pub fn not_run(reason: impl Into<String>) -> Self {
        Self {
            status: StoredStatus::Failed,
            cause: Some(reason.into()),
            events: None,
            stats: None,
            outcome: None,
        }
    }
}

/// One stored sample of the plant (what the progress page plots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoredSample {
    pub t_s: f64,
    pub hip_deg: f64,
    pub knee_deg: f64,
    pub ref_deg: Option<[f64; 2]>,
    pub heel_force_n: f64,
    pub link_torque_nm: [f64; 2],
}

/// The figures so far of a running session.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Figures {
    recorded_s: f64,
    hip: [f64; 2],
    knee: [f64; 2],
    peak_foot_force_n: f64,
    peak_link_nm: [f64; 2],
    peak_motor_nm: [f64; 2],
    max_tracking_deg: [f64; 2],
}

impl Figures {
    fn of(t: f64, s: &SessionStats) -> Self {
        Self {
            recorded_s: t,
            hip: s.hip_range_deg,
            knee: s.knee_range_deg,
            peak_foot_force_n: s.peak_heel_force_n,
            peak_link_nm: s.peak_link_torque_nm,
            peak_motor_nm: s.peak_motor_torque_nm,
            max_tracking_deg: s.max_tracking_error_rad.map(f64::to_degrees),
        }
    }
}

enum Message {
    Sample(StoredSample, Figures),
    Progress(f64),
    Events(Vec<Event>),
    Finish(Box<SessionEnd>),
}

impl Store {
    /// Creates the session's row (`running`) before the first motion; returns its id.
    pub fn begin_session(&mut self, start: &SessionStart) -> Result<i64, StoreError> {
        self.patient(start.patient_id)?;
        let s = start.settings;
        let params = serde_json::Value::Object(
            start
                .params
                .iter()
                .map(|(k, v)| (k.clone(), serde_json::json!(v)))
                .collect(),
        );
        let settings = serde_json::to_string(s).unwrap_or_default();
        let faults = serde_json::to_string(start.faults).unwrap_or_default();
        let prescribed = prescribed_rom(s);
        let now = now_ms();
        let rows = self.transaction("starting a session", |st| {
            st.query(
                "starting a session",
                "INSERT INTO sessions (patient_id, started, backend, routine, settings_json, \
                 model, params_json, faults_json, prescribed_hip_lo_deg, prescribed_hip_hi_deg, \
                 prescribed_knee_lo_deg, prescribed_knee_hi_deg, speed_deg_per_min, \
                 warm_up_cycles, repetitions, status, out_dir, writer_host, writer_pid, \
                 heartbeat_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, \
                 $14, $15, 'running', $16, $17, $18, $19) RETURNING id",
                &[
                    SqlValue::text(start.patient_id),
                    SqlValue::text(iso_utc(now)),
                    SqlValue::text(start.backend),
                    SqlValue::text(routine_name(s)),
                    SqlValue::text(settings),
                    SqlValue::text(start.model),
                    SqlValue::text(params.to_string()),
                    SqlValue::text(faults),
                    SqlValue::real(prescribed[0][0]),
                    SqlValue::real(prescribed[0][1]),
                    SqlValue::real(prescribed[1][0]),
                    SqlValue::real(prescribed[1][1]),
                    SqlValue::real(s.speed_deg_per_min),
                    SqlValue::int(i64::from(s.warm_up_cycles)),
                    SqlValue::int(i64::from(s.repetitions)),
                    SqlValue::Text(start.out_dir.map(|p| p.display().to_string())),
                    SqlValue::text(host_name()),
                    SqlValue::int(i64::from(std::process::id())),
                    SqlValue::int(now),
                ],
            )
        })?;
        rows.first()
            .and_then(|r| r.first())
            .and_then(SqlValue::as_i64)
            .ok_or_else(|| StoreError::Query {
                location: self.location.clone(),
                what: "starting a session".into(),
                reason: "no id returned".into(),
            })
    }

    /// Records the files a session wrote.
    pub fn record_files(&mut self, session_id: i64, files: &[PathBuf]) -> Result<(), StoreError> {
        self.transaction("recording the session's files", |s| {
            for f in files {
                // The absolute path when it can be had: the store outlives the working
                // directory the session ran in.
                let path = std::fs::canonicalize(f).unwrap_or_else(|_| f.clone());
                s.execute(
                    "recording the session's files",
                    "INSERT INTO session_files (session_id, path) VALUES ($1, $2) \
                     ON CONFLICT DO NOTHING",
                    &[
                        SqlValue::int(session_id),
                        SqlValue::text(path.display().to_string()),
                    ],
                )?;
            }
            Ok(())
        })
    }

    /// Commits what the writer holds (samples, events, figures, heartbeat) in one
    /// transaction; on success the rows are numbered on and the buffers emptied.
    fn commit_progress(&mut self, session_id: i64, p: &mut Pending) -> Result<(), StoreError> {
        let what = "writing the running session";
        self.transaction(what, |s| {
            for (i, x) in p.samples.iter().enumerate() {
                insert_sample(s, session_id, p.next_sample + i as i64, x)?;
            }
            for (i, e) in p.events.iter().enumerate() {
                insert_event(s, session_id, p.next_event + i as i64, e)?;
            }
            if let Some(f) = p.figures {
                update_figures(s, session_id, &f)?;
            }
            // After the figures: the session's time may have run on past the last sample.
            s.execute(
                what,
                "UPDATE sessions SET heartbeat_ms = $1, recorded_s = $2 WHERE id = $3",
                &[
                    SqlValue::int(now_ms()),
                    SqlValue::real(p.recorded_s),
                    SqlValue::int(session_id),
                ],
            )?;
            Ok(())
        })?;
        p.next_sample += p.samples.len() as i64;
        p.next_event += p.events.len() as i64;
        p.samples.clear();
        p.events.clear();
        Ok(())
    }

    fn finish_session(
        &mut self,
        session_id: i64,
        end: &SessionEnd,
        p: &Pending,
    ) -> Result<(), StoreError> {
        let (samples, next_sample, figures) = (&p.samples, p.next_sample, p.figures);
        let what = "closing the session";
        self.transaction(what, |s| {
            for (i, x) in samples.iter().enumerate() {
                insert_sample(s, session_id, next_sample + i as i64, x)?;
            }
            if let Some(events) = &end.events {
                s.execute(
                    what,
                    "DELETE FROM session_events WHERE session_id = $1",
                    &[SqlValue::int(session_id)],
                )?;
                for (i, e) in events.iter().enumerate() {
                    insert_event(s, session_id, i as i64, e)?;
                }
            }
            let figures = match (&end.stats, figures) {
                (Some(stats), _) => Some(Figures::of(stats.simulated_s, stats)),
                (None, f) => f,
            };
            if let Some(f) = figures {
                update_figures(s, session_id, &f)?;
            }
            s.execute(
                what,
                "UPDATE sessions SET status = $1, cause = $2, ended = $3, outcome_json = $4, \
                 heartbeat_ms = $5 WHERE id = $6",
                &[
                    SqlValue::text(end.status.as_str()),
                    SqlValue::Text(end.cause.clone()),
                    SqlValue::text(now_utc()),
                    SqlValue::Text(end.outcome.as_ref().map(Value::to_string)),
                    SqlValue::int(now_ms()),
                    SqlValue::int(session_id),
                ],
            )?;
            Ok(())
        })
    }
}

/// The ROM the routine prescribes, [[hip lo, hi], [knee lo, hi]] in degrees: the leg raise
/// moves the hip over its range and holds the knee; the heel slide moves the knee over its
/// range (the hip follows).
pub fn prescribed_rom(s: &TherapySettings) -> [[f64; 2]; 2] {
    match s.exercise {
        Exercise::StraightLegRaise => [
            s.hip_rom_deg,
            [s.slr_knee_flexion_deg, s.slr_knee_flexion_deg],
        ],
        Exercise::HeelSlide => [s.hip_rom_deg, s.knee_rom_deg],
    }
}

fn insert_sample(
    s: &mut Store,
    session_id: i64,
    seq: i64,
    x: &StoredSample,
) -> Result<(), StoreError> {
    s.execute(
        "writing a sample",
        "INSERT INTO session_samples (session_id, seq, t_s, hip_deg, knee_deg, ref_hip_deg, \
         ref_knee_deg, heel_force_n, link_torque_q1_nm, link_torque_q2_nm) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
        &[
            SqlValue::int(session_id),
            SqlValue::int(seq),
            SqlValue::real(x.t_s),
            SqlValue::real(x.hip_deg),
            SqlValue::real(x.knee_deg),
            SqlValue::Real(x.ref_deg.map(|r| r[0])),
            SqlValue::Real(x.ref_deg.map(|r| r[1])),
            SqlValue::real(x.heel_force_n),
            SqlValue::real(x.link_torque_nm[0]),
            SqlValue::real(x.link_torque_nm[1]),
        ],
    )?;
    Ok(())
}

fn insert_event(s: &mut Store, session_id: i64, seq: i64, e: &Event) -> Result<(), StoreError> {
    let kind = serde_json::to_value(e.kind)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{:?}", e.kind));
    s.execute(
        "writing an event",
        "INSERT INTO session_events (session_id, seq, t_s, kind, cause) VALUES ($1, $2, $3, \
         $4, $5)",
        &[
            SqlValue::int(session_id),
            SqlValue::int(seq),
            SqlValue::real(e.t),
            SqlValue::text(kind),
            SqlValue::text(&e.cause),
        ],
    )?;
    Ok(())
}

fn update_figures(s: &mut Store, session_id: i64, f: &Figures) -> Result<(), StoreError> {
    // A range never touched is [+∞, −∞]: stored as unknown (NULL) by `SqlValue::real`.
    s.execute(
        "writing the session's figures",
        "UPDATE sessions SET recorded_s = $1, hip_lo_deg = $2, hip_hi_deg = $3, \
         knee_lo_deg = $4, knee_hi_deg = $5, peak_foot_force_n = $6, \
         peak_link_torque_q1_nm = $7, peak_link_torque_q2_nm = $8, \
         peak_motor_torque_q1_nm = $9, peak_motor_torque_q2_nm = $10, \
         max_tracking_error_q1_deg = $11, max_tracking_error_q2_deg = $12 WHERE id = $13",
        &[
            SqlValue::real(f.recorded_s),
            SqlValue::real(f.hip[0]),
            SqlValue::real(f.hip[1]),
            SqlValue::real(f.knee[0]),
            SqlValue::real(f.knee[1]),
            SqlValue::real(f.peak_foot_force_n),
            SqlValue::real(f.peak_link_nm[0]),
            SqlValue::real(f.peak_link_nm[1]),
            SqlValue::real(f.peak_motor_nm[0]),
            SqlValue::real(f.peak_motor_nm[1]),
            SqlValue::real(f.max_tracking_deg[0]),
            SqlValue::real(f.max_tracking_deg[1]),
            SqlValue::int(session_id),
        ],
    )?;
    Ok(())
}

/// Whether process `pid` of this host is alive: `/proc/PID` exists and is not a zombie.
/// `None` where there is no `/proc` to ask (then only the heartbeat can tell).
fn process_alive(pid: i64) -> Option<bool> {
    if !Path::new("/proc/self").exists() {
        return None;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name in parentheses, which may itself hold ')'.
        Ok(stat) => Some(
            stat.rsplit_once(')')
                .and_then(|(_, rest)| rest.trim_start().chars().next())
                .is_none_or(|state| state != 'Z' && state != 'X'),
        ),
        Err(_) => Some(false),
    }
}

/// Marks `interrupted` every running session whose writer is gone (see the module's text).
pub(super) fn mark_interrupted(store: &mut Store) -> Result<usize, StoreError> {
    let rows = store.query(
        "looking for sessions left running",
        "SELECT id, writer_host, writer_pid, heartbeat_ms, recorded_s FROM sessions \
         WHERE status = 'running'",
        &[],
    )?;
    let (host, me, now) = (host_name(), i64::from(std::process::id()), now_ms());
    let mut marked = 0;
    for r in rows {
        let (Some(id), Some(pid), Some(beat)) = (r[0].as_i64(), r[2].as_i64(), r[3].as_i64())
        else {
            continue;
        };
        let same_host = r[1].as_str() == Some(host.as_str());
        let dead = same_host && pid != me && process_alive(pid) == Some(false);
        let stale = now - beat > STALE_AFTER.as_millis() as i64;
        if !(dead || stale) {
            continue;
        }
        let recorded = r[4].as_f64().unwrap_or(0.0);
        let cause = if dead {
            format!(
                "the program recording it (process {pid}) ended before the session did; \
                 recorded up to t = {recorded:.1} s"
            )
        } else {
            format!(
                "no word from its writer since {}; recorded up to t = {recorded:.1} s",
                iso_utc(beat)
            )
        };
        // Only if it is still the row we read: a live writer's heartbeat in between wins.
        marked += store.transaction("marking a session interrupted", |s| {
            s.execute(
                "marking a session interrupted",
                "UPDATE sessions SET status = 'interrupted', cause = $1, ended = $2 \
                 WHERE id = $3 AND status = 'running' AND heartbeat_ms = $4",
                &[
                    SqlValue::text(cause.clone()),
                    SqlValue::text(iso_utc(beat)),
                    SqlValue::int(id),
                    SqlValue::int(beat),
                ],
            )
        })? as usize;
    }
    Ok(marked)
}

/// Writes one session as it runs; hand it to the session as its observer
/// ([`SessionRecorder::observer`]) and close it with [`SessionRecorder::finish`].
pub struct SessionRecorder {
    session_id: i64,
    location: String,
    sender: Option<Sender<Message>>,
    writer: Option<JoinHandle<Result<Store, StoreError>>>,
    next_sample_t: f64,
}

impl SessionRecorder {
    /// Creates the session's row and starts its writer; the store is the writer's until
    /// [`Self::finish`] hands it back.
    pub fn start(mut store: Store, start: &SessionStart) -> Result<Self, StoreError> {
        let session_id = store.begin_session(start)?;
        let location = store.location().to_string();
        let (sender, receiver) = mpsc::channel();
        let writer = std::thread::Builder::new()
            .name("session-store".into())
            .spawn(move || write_session(store, session_id, receiver))
            .map_err(|e| StoreError::Writer {
                location: location.clone(),
                reason: format!("cannot start the writer thread: {e}"),
            })?;
        Ok(Self {
            session_id,
            location,
            sender: Some(sender),
            writer: Some(writer),
            next_sample_t: 0.0,
        })
    }

    pub fn session_id(&self) -> i64 {
        self.session_id
    }

    fn send(&self, m: Message) {
        // A writer that stopped has its error waiting for `finish`; the session goes on.
        if let Some(s) = &self.sender {
            let _ = s.send(m);
        }
    }

    /// Logged events, as they happen (for a loop that is not the simulator's).
    pub fn events(&mut self, new: &[Event]) {
        if !new.is_empty() {
            self.send(Message::Events(new.to_vec()));
        }
    }

    /// Session time reached (a heartbeat with the time recorded up to).
    pub fn progress(&mut self, t: f64) {
        self.send(Message::Progress(t));
    }

    /// An observer for [`crate::session::run_session_observed`] that records and also tells
    /// `progress` (a progress bar) the session's time.
    pub fn observer<'a>(
        &'a mut self,
        progress: &'a mut dyn FnMut(f64, f64),
    ) -> impl SessionObserver + 'a {
        Observer {
            recorder: self,
            progress,
        }
    }

    /// Closes the session with its end and hands the store back.
    pub fn finish(mut self, end: SessionEnd) -> Result<(Store, i64), StoreError> {
        self.send(Message::Finish(Box::new(end)));
        self.sender = None;
        let writer = self.writer.take().ok_or_else(|| StoreError::Writer {
            location: self.location.clone(),
            reason: "finished twice".into(),
        })?;
        let store = writer.join().map_err(|_| StoreError::Writer {
            location: self.location.clone(),
            reason: "the writer thread panicked".into(),
        })??;
        Ok((store, self.session_id))
    }
}

impl Drop for SessionRecorder {
    /// A recorder dropped without [`SessionRecorder::finish`] (an error on the way out): the
    /// writer commits what it has and marks the session interrupted before the program goes on.
    fn drop(&mut self) {
        self.sender = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

struct Observer<'a> {
    recorder: &'a mut SessionRecorder,
    progress: &'a mut dyn FnMut(f64, f64),
}

impl SessionObserver for Observer<'_> {
    fn progress(&mut self, t: f64, end_planned: f64) {
        (self.progress)(t, end_planned);
    }

    fn sample(&mut self, r: &Record, stats: &SessionStats) {
        if r.t + 1e-9 < self.recorder.next_sample_t {
            return;
        }
        self.recorder.next_sample_t += SAMPLE_PERIOD_S;
        let sample = StoredSample {
            t_s: r.t,
            hip_deg: r.hip_flexion_deg,
            knee_deg: r.knee_flexion_deg,
            ref_deg: r.reference_patient_deg,
            heel_force_n: r.heel_force[0].hypot(r.heel_force[1]),
            link_torque_nm: r.tau_link,
        };
        self.recorder
            .send(Message::Sample(sample, Figures::of(r.t, stats)));
    }

    fn events(&mut self, new: &[Event]) {
        self.recorder.events(new);
    }
}

/// What the writer has received and not yet committed, and where the next rows go.
#[derive(Default)]
struct Pending {
    samples: Vec<StoredSample>,
    events: Vec<Event>,
    figures: Option<Figures>,
    recorded_s: f64,
    next_sample: i64,
    next_event: i64,
}

/// The writer thread: commits what the session sends (see the module's text).
fn write_session(
    mut store: Store,
    session_id: i64,
    receiver: Receiver<Message>,
) -> Result<Store, StoreError> {
    let mut p = Pending::default();
    let mut last_commit = Instant::now();
    loop {
        match receiver.recv_timeout(COMMIT_PERIOD) {
            Ok(Message::Sample(s, f)) => {
                p.samples.push(s);
                p.recorded_s = p.recorded_s.max(f.recorded_s);
                p.figures = Some(f);
            }
            Ok(Message::Progress(t)) => p.recorded_s = p.recorded_s.max(t),
            Ok(Message::Events(e)) => p.events.extend(e),
            Ok(Message::Finish(end)) => {
                // Events are committed as they come, so none wait here; samples may, and go
                // in with the end, in one transaction.
                store.finish_session(session_id, &end, &p)?;
                return Ok(store);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                // The recorder was dropped without an end: keep what came, and say so.
                let end = SessionEnd {
                    status: StoredStatus::Interrupted,
                    cause: Some("the program stopped recording before the session's end".into()),
                    events: None,
                    stats: None,
                    outcome: None,
                };
                store.finish_session(session_id, &end, &p)?;
                return Ok(store);
            }
        }
        if !p.events.is_empty() || last_commit.elapsed() >= COMMIT_PERIOD {
            store.commit_progress(session_id, &mut p)?;
            last_commit = Instant::now();
        }
    }
}

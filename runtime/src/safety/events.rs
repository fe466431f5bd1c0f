//! The session's event record: every start, stop, limit, fault and reversal as {t, kind, cause},
//! in time order, for the therapist's log and the summary.

use serde::Serialize;

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    SessionStart,
    SessionEnd,
    /// The supervisor latched a protective stop (the cause says why).
    ProtectiveStop,
    /// The protective stop's deceleration is over: holding the leg at rest.
    AtRest,
    ReverseOnLoad,
    JointLimit,
    RomLimit,
    Singularity,
    TorqueLimit,
    SpeedLimit,
    FootForceLimit,
    SensorTimeout,
    SensorFault,
    Plausibility,
    Deadline,
    ModelError,
    /// A drive could not be read or commanded: drive-side quick stop.
    DriveQuickStop,
    /// A request refused because the stop is latched.
    RestartRefused,
}

/// One entry of the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// Session time, s.
    pub t: f64,
    pub kind: EventKind,
    pub cause: String,
}

/// The events of one session.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EventLog {
    events: Vec<Event>,
}

impl EventLog {
    pub fn record(&mut self, t: f64, kind: EventKind, cause: impl Into<String>) {
        self.events.push(Event {
            t,
            kind,
            cause: cause.into(),
        });
    }

    pub fn events(&self) -> &[Event] {
        &self.events
    }

    pub fn contains(&self, kind: EventKind) -> bool {
        self.events.iter().any(|e| e.kind == kind)
    }
}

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
    /// After a stop came to rest the leg moved beyond the hold tolerance
    /// ([`crate::safety::hold::HOLD_TOLERANCE_DEG`]): the stop did not hold it.
    LegNotHeld,
    /// The simulated plant (or its solver) could not be advanced: the session ends there.
    SimulationFailure,
}

/// One entry of the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// Session time, s.
    pub t: f64,
    pub kind: EventKind,
    pub cause: String,
}

/// A violation seen again within this time of its last sighting is the same episode (one
/// event): a limit exceeded for a second is one entry, not a thousand, while a different check,
/// or the same one after it cleared, is a new entry.
pub const REPEAT_WINDOW_S: f64 = 0.05;

/// The events of one session.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EventLog {
    events: Vec<Event>,
    /// (kind, source, last seen) of the violations under way.
    #[serde(skip)]
    ongoing: Vec<(EventKind, &'static str, f64)>,
}

impl EventLog {
    /// Notes that the check `source` of `kind` is violated at `t`; true when this starts a new
    /// episode (to be recorded), false for an identical repeat of one under way.
    pub fn starts_episode(&mut self, t: f64, kind: EventKind, source: &'static str) -> bool {
        self.ongoing
            .retain(|(_, _, seen)| t - *seen <= REPEAT_WINDOW_S);
        match self
            .ongoing
            .iter_mut()
            .find(|(k, s, _)| *k == kind && *s == source)
        {
            Some(entry) => {
                entry.2 = t;
                false
            }
            None => {
                self.ongoing.push((kind, source, t));
                true
            }
        }
    }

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

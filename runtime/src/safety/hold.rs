//! Watching a latched stop: once the leg has come to rest (the stop profile's end, or the
//! moment the drives quick-stopped onto their brakes), the pose it rests in is noted and every
//! later cycle compares the leg with it. A leg that moves beyond [`HOLD_TOLERANCE_DEG`] is not
//! held, whatever the stop meant to do, and that is an event with the figures: the stop's
//! purpose is the leg at rest, so its failure must be reported as such, not hidden behind
//! "holding the leg (latched)".

use crate::safety::events::EventKind;
use crate::safety::{Violation, within};

/// How far hip or knee flexion may move from the rest pose before the leg counts as not held,
/// °. Above the estimate's noise and the springs' give when the brakes engage on a moving
/// motor (≈ 1° at 230°/min), well below anything a patient would call a drop.
pub const HOLD_TOLERANCE_DEG: f64 = 3.0;

/// How far hip or knee flexion may be from the stop's reference while the controller stops
/// and holds the leg before the drives are quick-stopped onto their brakes, °: tighter than the
/// hold tolerance, so that a leg pushed (a spasm) or too heavy is locked within the ROM ± 2°
/// where it can be.
pub const FOLLOW_TOLERANCE_DEG: f64 = 1.5;

/// The rest pose of a latched stop and how far the leg has moved from it.
///
/// Two poses: the one the device holds (the stop profile's end for a controller stop; the
/// leg's own pose when the drives quick-stop onto their brakes) and the one the leg is in when
/// the watch starts. A spasm can have pushed the leg off the held pose by then; the leg moving
/// back towards it is the hold working, so what counts is how much farther from the held pose
/// the leg gets than it was at the start of the watch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldWatch {
    /// When the watch started, s.
    pub since: f64,
    /// Hip and knee flexion the device holds, rad.
    pub held: [f64; 2],
    /// Hip and knee flexion of the leg when the watch started, rad.
    pub rest: [f64; 2],
    /// The latest hip and knee flexion seen, rad.
    pub latest: [f64; 2],
    /// The largest move away from the held pose beyond the start's offset, rad.
    pub worst_drift: f64,
    reported: bool,
}

/// The larger of the hip and knee differences, rad.
pub fn pose_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
}

impl HoldWatch {
    pub fn new(since: f64, held: [f64; 2], rest: [f64; 2]) -> Self {
        Self {
            since,
            held,
            rest,
            latest: rest,
            worst_drift: 0.0,
            reported: false,
        }
    }

    /// How far `patient` is beyond the start's distance from the held pose, rad.
    pub fn drift(&self, patient: [f64; 2]) -> f64 {
        pose_distance(patient, self.held) - pose_distance(self.rest, self.held)
    }

    /// Whether the leg has stayed within the tolerance so far.
    pub fn leg_held(&self) -> bool {
        !self.reported
    }

    /// Notes the leg's hip and knee flexion (rad); a violation the first time it is beyond the
    /// tolerance (NaN counts as beyond: a pose that cannot be measured is not known to be held).
    pub fn observe(&mut self, patient: [f64; 2]) -> Option<Violation> {
        self.latest = patient;
        let drift = self.drift(patient);
        let beyond = !within(drift, HOLD_TOLERANCE_DEG.to_radians());
        if drift > self.worst_drift || drift.is_nan() {
            self.worst_drift = drift;
        }
        if !beyond || self.reported {
            return None;
        }
        self.reported = true;
        Some(Violation::new(
            EventKind::LegNotHeld,
            "hold",
            format!(
                "leg not held: {}, beyond the {HOLD_TOLERANCE_DEG:.0}° hold tolerance since \
                 the rest at {:.3} s",
                describe_drift(self.rest, patient),
                self.since
            ),
        ))
    }
}

/// "knee 19.9° → 16.8°, hip 10.8° → 9.9°": the joint that moved most first.
pub fn describe_drift(rest: [f64; 2], now: [f64; 2]) -> String {
    let joint = |k: usize| {
        let name = if k == 0 { "hip" } else { "knee" };
        format!(
            "{name} {:.1}° → {:.1}°",
            rest[k].to_degrees(),
            now[k].to_degrees()
        )
    };
    if (now[0] - rest[0]).abs() > (now[1] - rest[1]).abs() {
        format!("{}, {}", joint(0), joint(1))
    } else {
        format!("{}, {}", joint(1), joint(0))
    }
}

//! A session's time trajectory: warm-up cycles, repetitions and pauses as a chain of quintic
//! segments and holds of the path coordinate, sampled at any time in patient joints (φ_h, κ)
//! and in the device's leg angles (ρ1, ρ2); and the reversal toward the extension end that the
//! controller requests when the load on the leg exceeds the threshold.
//!
//! The session starts and ends at rest at the extension end of the range (the pose in which the
//! leg is strapped in). Every cycle goes to a flexion end, pauses, returns to the extension end
//! and pauses (no pause after the last one). Warm-up cycle k of N reaches
//! min + (max − min)(1/2 + (k − 1)/(2N)): the first goes to mid-range, each later one further,
//! and the first repetition is the first at full range; the extension end is fixed, so the
//! session never starts with a jump.
//!
//! Reversal at time t, from the state (s, ṡ, s̈) there:
//! - at rest (a pause, before or after the session): a rest-to-rest segment to the extension end;
//! - moving toward the extension end: the current segment is kept (it ends there at rest);
//! - moving away: the shortest braking segment within the speed and acceleration limits, then a
//!   rest-to-rest return; if braking would not stop before the current segment's own end, the
//!   current segment is finished instead (it stops at rest at a point already planned within
//!   the range), then the return.
//!
//! The new trajectory keeps the session clock, so its state at t equals the old one exactly.

use serde::{Deserialize, Serialize};

use super::RoutineError;
use super::path::{Exercise, JointMotion, JointPath, heel_slide_hip_flexion};
use super::segment::{MotionLimits, QuinticSegment, brake, rest_to_rest};
use super::settings::TherapySettings;
use crate::patient::LegGeometry;

/// What the leg is doing within a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    Flexing,
    PauseAtFlexion,
    Extending,
    PauseAtExtension,
    /// Stopping after a reverse-on-load request.
    Braking,
}

/// The phase of a session, for logging.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "phase")]
pub enum Phase {
    /// Warm-up cycle `cycle` (1-based).
    WarmUp { cycle: u32, motion: Motion },
    /// Full-range repetition `repetition` (1-based).
    Repetition { repetition: u32, motion: Motion },
    /// Returning to the extension end after a reverse-on-load request.
    Reversal { motion: Motion },
    /// At rest after the end.
    Finished,
}

/// One phase's time span (s, session clock).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhaseSpan {
    pub start_s: f64,
    pub end_s: f64,
    pub phase: Phase,
}

/// The trajectory's state at one time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    pub time_s: f64,
    /// Hip flexion φ_h and knee flexion κ.
    pub patient: JointMotion,
    /// Thigh angle ρ1 = π − φ_h and knee angle ρ2 = κ, as the leg model uses them.
    pub leg: JointMotion,
    pub phase: Phase,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum PieceKind {
    Move(QuinticSegment),
    Hold {
        t0: f64,
        duration: f64,
        position: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    kind: PieceKind,
    phase: Phase,
}

impl Piece {
    fn start_time(&self) -> f64 {
        match self.kind {
            PieceKind::Move(seg) => seg.t0,
            PieceKind::Hold { t0, .. } => t0,
        }
    }

    fn end_time(&self) -> f64 {
        match self.kind {
            PieceKind::Move(seg) => seg.end_time(),
            PieceKind::Hold { t0, duration, .. } => t0 + duration,
        }
    }

    fn eval(&self, t: f64) -> [f64; 3] {
        match self.kind {
            PieceKind::Move(seg) => seg.eval(t),
            PieceKind::Hold { position, .. } => [position, 0.0, 0.0],
        }
    }
}

/// A planned session (or a reversal of one).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    path: JointPath,
    limits: MotionLimits,
    /// Path coordinate at the extension end (where sessions start and reversals go).
    extension_end: f64,
    /// Path coordinate range [extension end, flexion end].
    range: [f64; 2],
    pieces: Vec<Piece>,
    t_start: f64,
    t_end: f64,
    final_position: f64,
    reverse_on_load_n: f64,
}

impl Trajectory {
    /// Plans a session for a leg; the clock starts at 0.
    pub fn plan(settings: &TherapySettings, leg: &LegGeometry) -> Result<Self, RoutineError> {
        let limits = MotionLimits {
            speed: settings.speed_rad_per_s(),
            acceleration: settings.max_acceleration_rad_per_s2(),
        };
        Self::plan_within(settings, leg, limits)
    }

    /// [`Self::plan`] with the path's joint speed (rad/s) and acceleration (rad/s²) limits given
    /// instead of the therapy's: for the device alone, which has no patient to move gently
    /// (`simulate --routine device-excitation`); both must be finite and positive.
    pub fn plan_unloaded(
        settings: &TherapySettings,
        leg: &LegGeometry,
        speed_rad_per_s: f64,
        acceleration_rad_per_s2: f64,
    ) -> Result<Self, RoutineError> {
        for (what, v) in [
            ("speed", speed_rad_per_s),
            ("acceleration", acceleration_rad_per_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RoutineError::SettingOutOfRange {
                    field: what,
                    value: v,
                    lo: 0.0,
                    hi: f64::INFINITY,
                    unit: "rad/s or rad/s² (device excitation)",
                });
            }
        }
        let limits = MotionLimits {
            speed: speed_rad_per_s,
            acceleration: acceleration_rad_per_s2,
        };
        Self::plan_within(settings, leg, limits)
    }

    fn plan_within(
        settings: &TherapySettings,
        leg: &LegGeometry,
        limits: MotionLimits,
    ) -> Result<Self, RoutineError> {
        settings.validate()?;
        for (segment, value) in [("thigh", leg.thigh), ("shank", leg.shank)] {
            if !value.is_finite() || value <= 0.0 {
                return Err(RoutineError::InvalidLeg { segment, value });
            }
        }
        let hip = settings.hip_rom_deg.map(f64::to_radians);
        let knee = settings.knee_rom_deg.map(f64::to_radians);
        let (path, range) = match settings.exercise {
            Exercise::StraightLegRaise => (
                JointPath::StraightLegRaise {
                    knee_flexion: settings.slr_knee_flexion_deg.to_radians(),
                },
                hip,
            ),
            Exercise::HeelSlide => {
                check_heel_slide_hip(settings, leg, knee, hip)?;
                (JointPath::HeelSlide { leg: *leg }, knee)
            }
        };
        let [lo, hi] = range;
        let mut plan = Planner {
            path: &path,
            limits,
            pieces: Vec::new(),
            clock: 0.0,
        };
        let n = settings.warm_up_cycles;
        let cycles = (1..=n)
            .map(|k| {
                let fraction = 0.5 + 0.5 * f64::from(k - 1) / f64::from(n);
                (
                    lo + (hi - lo) * fraction,
                    Phase::WarmUp {
                        cycle: k,
                        motion: Motion::Flexing,
                    },
                )
            })
            .chain((1..=settings.repetitions).map(|r| {
                (
                    hi,
                    Phase::Repetition {
                        repetition: r,
                        motion: Motion::Flexing,
                    },
                )
            }));
        let total = n + settings.repetitions;
        for (index, (far, phase)) in cycles.enumerate() {
            plan.go(lo, far, with_motion(phase, Motion::Flexing));
            plan.hold(
                far,
                settings.pause_at_flexion_s,
                with_motion(phase, Motion::PauseAtFlexion),
            );
            plan.go(far, lo, with_motion(phase, Motion::Extending));
            if index + 1 < total as usize {
                plan.hold(
                    lo,
                    settings.pause_at_extension_s,
                    with_motion(phase, Motion::PauseAtExtension),
                );
            }
        }
        let t_end = plan.clock;
        Ok(Self {
            path,
            limits,
            extension_end: lo,
            range,
            pieces: plan.pieces,
            t_start: 0.0,
            t_end,
            final_position: lo,
            reverse_on_load_n: settings.reverse_on_load_n,
        })
    }

    /// The state at time `t` (s, session clock); before the start and after the end the leg is
    /// at rest at the first and last positions.
    pub fn sample(&self, t: f64) -> Result<TrajectorySample, RoutineError> {
        self.sample_with_hint(t, &mut 0)
    }

    /// [`Self::sample`], the piece under way looked up from `hint` first (the index it was at
    /// last time, updated): a loop sampling forward in time skips the search. Any hint gives
    /// the same sample.
    pub fn sample_with_hint(
        &self,
        t: f64,
        hint: &mut usize,
    ) -> Result<TrajectorySample, RoutineError> {
        let t = finite_time(t)?;
        let (state, phase) = self.path_state(t, hint);
        let patient = self.path.joint_motion(state[0], state[1], state[2]);
        Ok(TrajectorySample {
            time_s: t,
            patient,
            leg: patient.to_leg_angles(),
            phase,
        })
    }

    /// A trajectory that leaves this one at time `t` with the same position, velocity and
    /// acceleration and returns smoothly to the extension end within the same limits (see the
    /// module notes for the cases).
    pub fn reverse_on_load(&self, t: f64) -> Result<Trajectory, RoutineError> {
        let t = finite_time(t)?.max(self.t_start);
        let home = self.extension_end;
        let mut plan = Planner {
            path: &self.path,
            limits: self.limits,
            pieces: Vec::new(),
            clock: t,
        };
        let reversal = |motion| Phase::Reversal { motion };
        let mut rest_at = self.final_position;
        if let Some(piece) = self.piece_at(t, &mut 0) {
            let [p, v, a] = piece.eval(t);
            rest_at = p;
            if let PieceKind::Move(seg) = piece.kind {
                let toward_home = home - p;
                let moving_away = v * toward_home < 0.0 || (v == 0.0 && a * toward_home < 0.0);
                let at_rest = v == 0.0 && a == 0.0;
                if moving_away {
                    let remaining = seg.end_time() - t;
                    // A useful stop lies between home and the segment's own end.
                    let stop =
                        brake(&self.path, t, [p, v, a], self.limits, remaining).filter(|b| {
                            (seg.end - b.end) * (seg.end - p) >= 0.0
                                && (b.end - home) * (p - home) >= 0.0
                        });
                    match stop {
                        Some(b) => {
                            plan.push_move(b, reversal(Motion::Braking));
                            rest_at = b.end;
                        }
                        None => {
                            plan.push_move(seg, reversal(Motion::Flexing));
                            rest_at = seg.end;
                        }
                    }
                } else if !at_rest {
                    plan.push_move(seg, reversal(Motion::Extending));
                    rest_at = seg.end;
                }
            }
        }
        plan.go(rest_at, home, reversal(Motion::Extending));
        let t_end = plan.clock;
        Ok(Trajectory {
            path: self.path,
            limits: self.limits,
            extension_end: home,
            range: self.range,
            pieces: plan.pieces,
            t_start: t,
            t_end,
            final_position: home,
            reverse_on_load_n: self.reverse_on_load_n,
        })
    }

    /// Time the trajectory starts (0 for a session, the request time for a reversal), s.
    pub fn start_time(&self) -> f64 {
        self.t_start
    }

    /// Time the trajectory comes to rest for good, s.
    pub fn end_time(&self) -> f64 {
        self.t_end
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        self.t_end - self.t_start
    }

    /// The phases in time order (a reversal's first span may start before [`Self::start_time`]
    /// when it continues a segment already under way).
    pub fn phases(&self) -> Vec<PhaseSpan> {
        self.pieces
            .iter()
            .map(|p| PhaseSpan {
                start_s: p.start_time(),
                end_s: p.end_time(),
                phase: p.phase,
            })
            .collect()
    }

    /// The load (N) above which the controller should call [`Self::reverse_on_load`].
    pub fn reverse_on_load_threshold_n(&self) -> f64 {
        self.reverse_on_load_n
    }

    /// The exercise's path (which joint is driven, how the other follows).
    pub fn path(&self) -> &JointPath {
        &self.path
    }

    /// The pose the leg must be in, at rest, before the trajectory starts.
    pub fn start_pose(&self) -> JointMotion {
        let (state, _) = self.path_state(self.t_start, &mut 0);
        self.path.joint_motion(state[0], state[1], state[2])
    }

    /// The driven joint's range [extension end, flexion end], rad.
    pub fn path_range(&self) -> [f64; 2] {
        self.range
    }

    /// Peak joint speed and acceleration this trajectory was planned with (rad/s, rad/s²).
    pub fn limits(&self) -> (f64, f64) {
        (self.limits.speed, self.limits.acceleration)
    }

    /// The piece under way at `t`: the first whose end is after `t` (the pieces follow each
    /// other, their ends increase), tried at `hint` and the next before searching.
    fn piece_at(&self, t: f64, hint: &mut usize) -> Option<&Piece> {
        if t >= self.t_end {
            return None;
        }
        let after = |i: usize| self.pieces.get(i).map(|p| p.end_time() > t);
        for i in [*hint, *hint + 1] {
            if after(i) == Some(true) && (i == 0 || after(i - 1) == Some(false)) {
                *hint = i;
                return self.pieces.get(i);
            }
        }
        let index = self.pieces.partition_point(|p| p.end_time() <= t);
        *hint = index;
        self.pieces.get(index)
    }

    fn path_state(&self, t: f64, hint: &mut usize) -> ([f64; 3], Phase) {
        let t = t.max(self.t_start);
        match self.piece_at(t, hint) {
            Some(piece) => (piece.eval(t), piece.phase),
            None => ([self.final_position, 0.0, 0.0], Phase::Finished),
        }
    }
}

/// Appends pieces at the running clock.
struct Planner<'a> {
    path: &'a JointPath,
    limits: MotionLimits,
    pieces: Vec<Piece>,
    clock: f64,
}

impl Planner<'_> {
    fn go(&mut self, from: f64, to: f64, phase: Phase) {
        if let Some(seg) = rest_to_rest(self.path, self.clock, from, to, self.limits) {
            self.push_move(seg, phase);
        }
    }

    fn push_move(&mut self, seg: QuinticSegment, phase: Phase) {
        self.clock = seg.end_time();
        self.pieces.push(Piece {
            kind: PieceKind::Move(seg),
            phase,
        });
    }

    fn hold(&mut self, position: f64, duration: f64, phase: Phase) {
        if duration > 0.0 {
            self.pieces.push(Piece {
                kind: PieceKind::Hold {
                    t0: self.clock,
                    duration,
                    position,
                },
                phase,
            });
            self.clock += duration;
        }
    }
}

fn with_motion(phase: Phase, motion: Motion) -> Phase {
    match phase {
        Phase::WarmUp { cycle, .. } => Phase::WarmUp { cycle, motion },
        Phase::Repetition { repetition, .. } => Phase::Repetition { repetition, motion },
        Phase::Reversal { .. } => Phase::Reversal { motion },
        Phase::Finished => Phase::Finished,
    }
}

fn finite_time(t: f64) -> Result<f64, RoutineError> {
    if t.is_finite() {
        Ok(t)
    } else {
        Err(RoutineError::NonFinite {
            field: "time",
            value: t,
        })
    }
}

/// The hip flexion a heel slide over `knee` needs must lie in the patient's hip range. Its
/// extremes are at the ends of the knee range or where dφ_h/dκ = S (S + T cos κ)/d² vanishes,
/// κ* = acos(−S/T), which exists when the thigh is longer than the shank.
fn check_heel_slide_hip(
    settings: &TherapySettings,
    leg: &LegGeometry,
    knee: [f64; 2],
    hip: [f64; 2],
) -> Result<(), RoutineError> {
    let turning = (leg.shank < leg.thigh)
        .then(|| (-leg.shank / leg.thigh).acos())
        .filter(|k| (knee[0]..=knee[1]).contains(k));
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for kappa in [knee[0], knee[1]].into_iter().chain(turning) {
        let phi = heel_slide_hip_flexion(leg, kappa);
        lo = lo.min(phi);
        hi = hi.max(phi);
    }
    let slack = 1e-9;
    if lo < hip[0] - slack || hi > hip[1] + slack {
        return Err(RoutineError::HeelSlideOutsideHipRom {
            knee_min: settings.knee_rom_deg[0],
            knee_max: settings.knee_rom_deg[1],
            hip_min: lo.to_degrees(),
            hip_max: hi.to_degrees(),
            hip_rom_min: settings.hip_rom_deg[0],
            hip_rom_max: settings.hip_rom_deg[1],
        });
    }
    Ok(())
}

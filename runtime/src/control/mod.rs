//! The control loop: one call of [`Controller::step`] per period reads every sensor through the
//! driver traits, estimates the state, asks the supervisor, and commands both drives.
//!
//! Law, per actuated joint i (link side):
//! τ_d = τ_ff(t + t_lead) + K_p (q_d − q̂) + K_d (q̇_d − q̂̇), with τ_ff the computed-torque
//! feedforward of device + leg at the reference ([`feedforward`]). The SEA's torque loop
//! (`sea::TorqueController`) turns τ_d into the motor torque; it follows a demand like
//! ω²/(s² + 2ζωs + ω²), so the feedforward is taken t_lead = 2ζ/ω ahead on the reference (the
//! loop's low-frequency delay). The reference comes from the routine's trajectory through the
//! IK ([`crate::reference`]); after a fault, from the protective stop's deceleration
//! ([`crate::safety::stop`]); at the end of the session or of a stop it holds still, with the
//! same feedforward (gravity compensation) and feedback.
//!
//! The heel force is estimated from the measured spring torques through the device model
//! alone, F̂ = J⁻ᵀ (τ̂_s − τ_device(q̂, q̂̇, q̈_d)), which is the `heel` closure's constraint
//! force when the model holds; its difference from the force the reference motion should
//! produce is the load that triggers reverse-on-load.
//!
//! A drive that cannot be read or commanded leaves nothing to hold the leg with: the loop then
//! asks every drive for its own quick stop and commands nothing more.
//!
//! Cost per cycle: the law needs the reference at two instants, t (feedback, inner loops, the
//! feedforward's rate and the heel force expected now) and t + t_lead (the feedforward). At each,
//! the model's state at the configuration ([`crate::model::Mechanism::kinematics`]: every sine and
//! cosine) is computed once, right after the IK, and J, J̇ q̇_a, τ, λ and M_r read it (the fused
//! `*_at` calls); the estimator's state serves the estimate's velocities and, cut to the device's
//! coordinates, the heel-force estimate. Filter factors are computed once per session. A cycle
//! allocates nothing.

// Joint-indexed arrays are walked in parallel (both actuators, or x and y): an index reads
// more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod estimator;
pub mod feedforward;
pub mod io;

use serde::Serialize;

use crate::drivers::hal::{Actuator, LinkAngleSensor};
use crate::knee_joint::KneeBehaviour;
use crate::model::linalg::solve2_transposed;
use crate::model::{Configuration, DeviceModel, LegModel, ModelError, NA};
use crate::reference::{device_reference, device_reference_at};
use crate::routine::{Phase, Trajectory};
use crate::safety::events::{EventKind, EventLog};
use crate::safety::hold::HoldWatch;
use crate::safety::stop::{JointState, StopProfile};
use crate::safety::{SafetyLimits, Supervisor, SupervisorInputs, Violation, Watchdog};
use crate::sea::{
    DeflectionController, DeflectionDemand, DeflectionLoopDesign, SeaError, SeaParameters,
    SeaSensors, TorqueController, TorqueDemand, TorqueLoopDesign,
};
use estimator::{Estimate, Estimator, EstimatorConfig, Readings};
use feedforward::{Feedforward, feedforward, feedforward_at};
use io::DeviceIo;

/// How long the reference takes to blend from where the device starts into the routine, s.
pub const START_BLEND_S: f64 = 1.0;

/// The two instants the loop samples its reference at: now, and the feedforward's look-ahead.
const NOW: usize = 0;
const LEAD: usize = 1;

/// The sources of the sensor violations, per joint (see [`Violation::source`]).
const MOTOR_ENCODERS: [&str; NA] = ["motor encoder Q1", "motor encoder Q2"];
const DEFLECTION_ENCODERS: [&str; NA] = ["deflection encoder Q1", "deflection encoder Q2"];

/// The SEA inner loop that turns a link torque demand into a motor torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "loop")]
pub enum InnerLoop {
    /// Deflection-referenced (motor position) loop: keeps the spring's stiffness on the link
    /// (`sea::deflection`); the default, as the device + leg is gravitationally unstable faster
    /// than a torque-source loop can act.
    Deflection(DeflectionLoopDesign),
    /// Spring-torque feedback loop (`sea::controller`), ω ≤ √(k/B).
    TorqueFeedback(TorqueLoopDesign),
}

/// Gains and filters of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControllerConfig {
    /// Control period, s.
    pub period_s: f64,
    /// Outer position loop: τ_fb = M̃ (ω² e + 2ζω ė), with M̃ the reduced mass matrix at the
    /// reference, its eigenvalues clamped to `mass_bounds` (kg·m²).
    pub outer_bandwidth: f64,
    pub outer_damping: f64,
    pub mass_bounds: [f64; 2],
    /// Damping ratio given to each link–spring resonance, 2 ζ_s √(k m) (see `modal_gains`).
    pub spring_mode_damping: f64,
    /// Take the gravity part of the feedforward at the estimated state rather than at the
    /// reference. Off by default: the spring and the position gain already exceed the leg's
    /// negative gravity stiffness, and a compensation delayed by the loop acts as negative
    /// damping on the fast, light link–spring mode near a chain's serial singularity.
    pub gravity_at_estimate: bool,
    pub inner: InnerLoop,
    /// How far ahead on the reference the feedforward is taken (the inner loop's delay), s.
    pub feedforward_lead_s: f64,
    pub estimator: EstimatorConfig,
    /// Low-pass of the heel force estimate, s.
    pub heel_force_filter_s: f64,
    /// How long the load must exceed the threshold before reversing, s.
    pub reverse_on_load_persistence_s: f64,
    /// First-order low-pass on the outer feedback torque, s (0: none): keeps encoder
    /// quantisation out of the stiff motor position loop.
    pub feedback_filter_s: f64,
    /// The same for the link–spring resonance damping (short: it acts at ≈ 100 rad/s).
    pub resonance_filter_s: f64,
}

impl ControllerConfig {
    /// The defaults: the deflection loop at 150 rad/s (ζ = 1), the outer loop at 10 rad/s
    /// (ζ = 1.2) on the reduced inertia clamped to 0.05–10 kg·m² (near a chain's serial
    /// singularity one direction weighs ≈ 0.1 kg·m² and its link–spring mode runs at ≈ 85 rad/s,
    /// too close to the motor loop to be damped through it: it is left to the spring), the
    /// feedforward taken 2ζ/ω ahead.
    pub fn for_actuator(_sea: &SeaParameters, period_s: f64) -> Self {
        let inner = DeflectionLoopDesign::default();
        Self {
            period_s,
            outer_bandwidth: 10.0,
            outer_damping: 1.2,
            mass_bounds: [0.05, 10.0],
            spring_mode_damping: 0.4,
            gravity_at_estimate: false,
            inner: InnerLoop::Deflection(inner),
            feedforward_lead_s: 2.0 * inner.damping_ratio / inner.bandwidth,
            estimator: EstimatorConfig::default(),
            heel_force_filter_s: 0.02,
            reverse_on_load_persistence_s: 0.05,
            feedback_filter_s: 0.020,
            resonance_filter_s: 0.002,
        }
    }

    /// The same with the spring-torque feedback loop at ω = √(k/B), ζ = 1.
    pub fn with_torque_feedback(mut self, sea: &SeaParameters) -> Self {
        let design = TorqueLoopDesign::critically_damped_at_natural_frequency(sea);
        self.inner = InnerLoop::TorqueFeedback(design);
        self.feedforward_lead_s = 2.0 * design.damping_ratio / design.natural_frequency;
        self
    }
}

/// Feedback gains from the reduced inertia, mode by mode (eigenvalues m of M_r clamped to
/// `bounds`): the outer loop's stiffness ω² m and damping 2ζω m, and the extra damping a mode's
/// link–spring resonance needs beyond that, max(0, 2 ζ_s √(k m) − 2ζω m). The outer part acts
/// on slow motion and is filtered more (its noise would otherwise reach the motor amplified by
/// B ω_m² / k); the extra damping matters only in a light direction (near a chain's serial
/// singularity M_r has an eigenvalue ≈ 0.1 kg·m², its resonance ≈ 75–100 rad/s) and is filtered
/// lightly.
struct ModalGains {
    stiffness: [[f64; 2]; 2],
    damping: [[f64; 2]; 2],
    resonance_damping: [[f64; 2]; 2],
}

fn modal_gains(
    m: &[[f64; 2]; 2],
    [lo, hi]: [f64; 2],
    (w, z): (f64, f64),
    (spring, z_spring): (f64, f64),
) -> ModalGains {
    let (a, b, c) = (m[0][0], 0.5 * (m[0][1] + m[1][0]), m[1][1]);
    let mean = 0.5 * (a + c);
    let radius = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (mean + radius, mean - radius);
    let (vx, vy) = if !(l1.is_finite() && l2.is_finite()) {
        (1.0, 0.0)
    } else if radius > 1e-12 * mean.abs().max(1.0) {
        let (x, y) = if (a - l2).abs() >= (c - l2).abs() {
            (a - l2, b)
        } else {
            (b, c - l2)
        };
        let n = x.hypot(y);
        (x / n, y / n)
    } else {
        (1.0, 0.0)
    };
    let clamp = |l: f64| if l.is_finite() { l.clamp(lo, hi) } else { lo };
    let (m1, m2) = (clamp(l1), clamp(l2));
    let outer = |m: f64| 2.0 * z * w * m;
    let extra = |m: f64| (2.0 * z_spring * (spring * m).sqrt() - outer(m)).max(0.0);
    let rebuild = |g1: f64, g2: f64| {
        [
            [g1 * vx * vx + g2 * vy * vy, (g1 - g2) * vx * vy],
            [(g1 - g2) * vx * vy, g1 * vy * vy + g2 * vx * vx],
        ]
    };
    ModalGains {
        stiffness: rebuild(w * w * m1, w * w * m2),
        damping: rebuild(outer(m1), outer(m2)),
        resonance_damping: rebuild(extra(m1), extra(m2)),
    }
}

/// The inner loops of both actuators.
#[derive(Clone)]
enum Inner {
    Deflection([DeflectionController; NA]),
    TorqueFeedback([TorqueController; NA]),
}

/// Where the loop is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Drives not enabled yet.
    Idle,
    /// Following the session's trajectory.
    Running,
    /// The trajectory is over: holding at its end.
    Finished,
    /// Protective stop: decelerating to rest.
    Stopping,
    /// Protective stop: at rest, holding the leg (latched).
    Stopped,
    /// A drive failed: every drive was told to quick-stop (latched).
    DriveStopped,
}

impl Mode {
    /// A latched stop: nothing moves until a new session is started by the operator.
    pub fn latched(self) -> bool {
        matches!(self, Mode::Stopping | Mode::Stopped | Mode::DriveStopped)
    }
}

/// What one cycle did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleReport {
    pub t: f64,
    pub mode: Mode,
    /// The reference of the actuated joints this cycle.
    pub reference: JointState,
    /// The reference's hip and knee flexion (rad), when it came from the routine.
    pub reference_patient: Option<[f64; 2]>,
    pub estimate: Estimate,
    pub feedforward: Feedforward,
    /// Link torque demanded (before the torque loop), N·m.
    pub tau_demand: [f64; NA],
    /// Motor torque commanded (gearbox output), N·m; None when nothing was commanded.
    pub motor_torque: Option<[f64; NA]>,
    /// Filtered heel force estimated from the spring torques, N.
    pub heel_force: [f64; 2],
    /// |estimated − expected| heel force, N.
    pub load: f64,
    pub phase: Option<Phase>,
}

/// Why the controller could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    #[error("torque loop: {0}")]
    Sea(#[from] SeaError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("control period {0} s must be positive and at most 10 ms")]
    Period(f64),
}

#[derive(Clone)]
struct Watchdogs {
    actuators: [Watchdog; NA],
    deflection: [Watchdog; NA],
    imus: [Watchdog; NA],
}

/// The reference of one instant with its full coordinates.
#[derive(Debug, Clone, Copy)]
struct Target {
    joints: JointState,
    q: [f64; 6],
    patient: Option<[f64; 2]>,
    phase: Option<Phase>,
}

/// What the loop computes once per session from its configuration: the filter factors of one
/// period and the softest spring.
#[derive(Debug, Clone, Copy)]
struct Factors {
    /// Heel force low-pass.
    heel_force: f64,
    /// Outer feedback and resonance damping low-passes.
    feedback: f64,
    resonance: f64,
    /// min(k₁, k₂), N·m/rad.
    softest_spring: f64,
}

impl Factors {
    fn new(config: &ControllerConfig, stiffness: &[f64; NA]) -> Self {
        let period = config.period_s;
        let smoothing = |tau: f64| {
            if tau > 0.0 {
                period / (tau + period)
            } else {
                1.0
            }
        };
        Self {
            heel_force: period / (config.heel_force_filter_s + period),
            feedback: smoothing(config.feedback_filter_s),
            resonance: smoothing(config.resonance_filter_s),
            softest_spring: stiffness[0].min(stiffness[1]),
        }
    }
}

/// The device's controller for one session (`Clone`: a snapshot of its whole state).
#[derive(Clone)]
pub struct Controller<M: LegModel, D: DeviceModel> {
    model: M,
    device: D,
    config: ControllerConfig,
    factors: Factors,
    inner: Inner,
    estimator: Estimator,
    supervisor: Supervisor,
    watchdogs: Watchdogs,
    trajectory: Trajectory,
    /// Where in the trajectory the reference and its look-ahead were sampled last.
    sample_hints: [usize; 2],
    knee: KneeBehaviour,
    mode: Mode,
    stop: Option<StopProfile>,
    last_target: Option<Target>,
    last_feedforward: Feedforward,
    last_motor_torque: [f64; NA],
    last_deflection: [f64; NA],
    last_imu_counter: [Option<u64>; NA],
    /// The last plausible motor encoder reading (position, velocity) and how many readings
    /// in a row have been rejected since.
    last_theta: [Option<(f64, f64)>; NA],
    rejected_theta: [u32; NA],
    stiffness: [f64; NA],
    heel_force_started: bool,
    feedback: [f64; NA],
    resonance_feedback: [f64; NA],
    start_offset: Option<([f64; NA], f64)>,
    last_step_t: Option<f64>,
    heel_force: [f64; 2],
    load_time: f64,
    events: EventLog,
    /// When the latched stop began, s.
    latched_at: Option<f64>,
    /// The rest pose of a latched stop, watched every cycle.
    hold: Option<HoldWatch>,
    /// This cycle's violations (kept to reuse its storage: a cycle allocates nothing).
    violations: Vec<Violation>,
    reversed: bool,
}

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// A controller for `trajectory` on the leg `model` (the device model `device` for the
    /// heel-force estimate), starting in [`Mode::Idle`].
    pub fn new(
        model: M,
        device: D,
        sea: [SeaParameters; NA],
        config: ControllerConfig,
        limits: SafetyLimits,
        trajectory: Trajectory,
        knee: KneeBehaviour,
    ) -> Result<Self, ControllerError> {
        if !(config.period_s.is_finite() && config.period_s > 0.0 && config.period_s <= 0.01) {
            return Err(ControllerError::Period(config.period_s));
        }
        let inner = match config.inner {
            InnerLoop::Deflection(d) => Inner::Deflection([
                DeflectionController::new(&sea[0], d)?,
                DeflectionController::new(&sea[1], d)?,
            ]),
            InnerLoop::TorqueFeedback(d) => Inner::TorqueFeedback([
                TorqueController::new(&sea[0], d)?,
                TorqueController::new(&sea[1], d)?,
            ]),
        };
        let start = trajectory
            .sample(trajectory.start_time())
            .map_err(|e| ControllerError::Model(ModelError::Backend(format!("trajectory: {e}"))))?;
        let reference = device_reference(&model, &start)?;
        let estimator = Estimator::new(
            config.estimator,
            config.period_s,
            [sea[0].stiffness, sea[1].stiffness],
            reference.q,
        );
        let watchdogs = Watchdogs {
            actuators: [
                Watchdog::new("motor encoder Q1", limits.encoder_timeout_s, 0.0),
                Watchdog::new("motor encoder Q2", limits.encoder_timeout_s, 0.0),
            ],
            deflection: [
                Watchdog::new("deflection encoder Q1", limits.encoder_timeout_s, 0.0),
                Watchdog::new("deflection encoder Q2", limits.encoder_timeout_s, 0.0),
            ],
            imus: [
                Watchdog::new("IMU L3", limits.imu_timeout_s, 0.0),
                Watchdog::new("IMU L4", limits.imu_timeout_s, 0.0),
            ],
        };
        let stiffness = [sea[0].stiffness, sea[1].stiffness];
        Ok(Self {
            model,
            device,
            config,
            factors: Factors::new(&config, &stiffness),
            inner,
            estimator,
            supervisor: Supervisor::new(limits),
            watchdogs,
            trajectory,
            sample_hints: [0; 2],
            knee,
            mode: Mode::Idle,
            stop: None,
            last_target: None,
            last_feedforward: Feedforward::default(),
            last_motor_torque: [0.0; NA],
            last_deflection: [0.0; NA],
            last_imu_counter: [None; NA],
            last_theta: [None; NA],
            rejected_theta: [0; NA],
            stiffness,
            heel_force_started: false,
            feedback: [0.0; NA],
            resonance_feedback: [0.0; NA],
            start_offset: None,
            last_step_t: None,
            heel_force: [0.0; 2],
            load_time: 0.0,
            events: EventLog::default(),
            latched_at: None,
            hold: None,
            violations: Vec::with_capacity(16),
            reversed: false,
        })
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn events(&self) -> &EventLog {
        &self.events
    }

    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    pub fn model(&self) -> &M {
        &self.model
    }

    pub fn limits(&self) -> &SafetyLimits {
        self.supervisor.limits()
    }

    /// The rest pose of the latched stop and the leg's drift from it (None before the leg
    /// came to rest in a stop).
    pub fn hold(&self) -> Option<&HoldWatch> {
        self.hold.as_ref()
    }

    /// When the latched stop began, s.
    pub fn latched_at(&self) -> Option<f64> {
        self.latched_at
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Enables the drives and starts the session at `t`; refused while a stop is latched.
    pub fn start<A, S, I>(&mut self, io: &mut DeviceIo<A, S, I>, t: f64) -> Result<(), Violation>
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        if self.mode.latched() {
            let cause =
                "a protective stop is latched: no restart without a new session".to_string();
            self.events
                .record(t, EventKind::RestartRefused, cause.clone());
            return Err(Violation::new(EventKind::RestartRefused, "start", cause));
        }
        // A bumpless start: each torque loop starts in equilibrium with the load its spring
        // already carries.
        for (i, d) in io.deflection.iter_mut().enumerate() {
            if let Ok(s) = d.read_angle() {
                self.last_deflection[i] = s.angle;
                if let Inner::TorqueFeedback(loops) = &mut self.inner {
                    loops[i].preset_for_hold(self.stiffness[i] * s.angle);
                }
            }
        }
        self.heel_force_started = false;
        for (i, a) in io.actuators.iter_mut().enumerate() {
            if let Err(e) = a.enable() {
                let cause = format!("drive Q{}: enable failed: {e}", i + 1);
                self.drive_stop(io, t, cause.clone());
                return Err(Violation::new(EventKind::DriveQuickStop, "enable", cause));
            }
        }
        for w in self
            .watchdogs
            .actuators
            .iter_mut()
            .chain(&mut self.watchdogs.deflection)
            .chain(&mut self.watchdogs.imus)
        {
            w.reset(t);
        }
        self.mode = Mode::Running;
        self.last_step_t = None;
        self.start_offset = None;
        self.events.record(
            t,
            EventKind::SessionStart,
            format!(
                "{:?}, {:.1} s planned",
                self.trajectory.path().exercise(),
                self.trajectory.duration()
            ),
        );
        Ok(())
    }

    /// Records `v` unless it repeats a violation under way ([`EventLog::starts_episode`]);
    /// while a stop is latched the cause says so, since a limit crossed then follows from the
    /// stop's cause and must not read as a fault of its own.
    fn record_violation(&mut self, t: f64, v: &Violation) {
        if !self.events.starts_episode(t, v.kind, v.source) {
            return;
        }
        let cause = match self.latched_at {
            // The hold's own event is about the stop: nothing to add.
            Some(t0) if self.mode.latched() && v.kind != EventKind::LegNotHeld => {
                format!("{} [during the stop latched at {t0:.3} s]", v.cause)
            }
            _ => v.cause.clone(),
        };
        self.events.record(t, v.kind, cause);
    }

    /// Latches a protective stop at `t` for `violation`; every violation is recorded, also
    /// while a stop is latched (identical repeats of one under way collapsed).
    pub fn protective_stop(&mut self, t: f64, violation: Violation, estimate: Option<&Estimate>) {
        self.record_violation(t, &violation);
        if self.mode.latched() {
            return;
        }
        let from = match (self.last_target, estimate) {
            (Some(target), _) => target.joints,
            (None, Some(e)) => JointState {
                q: [e.q[0], e.q[1]],
                qd: e.qd_a,
                qdd: [0.0; NA],
            },
            (None, None) => JointState::default(),
        };
        let stop = StopProfile::new(t, from, self.supervisor.limits().stop_deceleration);
        self.events.record(
            t,
            EventKind::ProtectiveStop,
            format!(
                "{} — decelerating to rest over {:.2} s and holding the leg",
                violation.cause,
                stop.end_time() - t
            ),
        );
        self.stop = Some(stop);
        self.mode = Mode::Stopping;
        self.latched_at = Some(t);
    }

    fn drive_stop<A, S, I>(&mut self, io: &mut DeviceIo<A, S, I>, t: f64, cause: String)
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        if self.mode == Mode::DriveStopped {
            return;
        }
        let mut failures = Vec::new();
        for (i, a) in io.actuators.iter_mut().enumerate() {
            if let Err(e) = a.quick_stop() {
                failures.push(format!("Q{}: {e}", i + 1));
            }
        }
        let detail = if failures.is_empty() {
            String::new()
        } else {
            format!("; quick stop failed on {}", failures.join(", "))
        };
        self.events.record(
            t,
            EventKind::DriveQuickStop,
            format!("{cause}: drive-side quick stop on both drives{detail}"),
        );
        // The same latched stop, the drives doing the stopping.
        if !self.mode.latched() {
            self.events.record(
                t,
                EventKind::ProtectiveStop,
                format!("{cause} — drive-side quick stop (motor brakes hold the leg)"),
            );
            self.latched_at = Some(t);
        }
        self.mode = Mode::DriveStopped;
    }

    /// The reference at `t` for the current mode, with the model's state at its configuration;
    /// a routine reference that cannot be computed latches a stop and returns the stop's
    /// reference instead.
    #[inline]
    fn target(
        &mut self,
        t: f64,
        guess: &[f64; 6],
        estimate: Option<&Estimate>,
    ) -> Option<(Target, M::Kinematics)> {
        if matches!(self.mode, Mode::Running | Mode::Finished | Mode::Idle) {
            match self.routine_target(t, NOW) {
                Ok(target) => return Some(target),
                Err(e) => self.protective_stop(
                    t,
                    Violation::new(
                        EventKind::ModelError,
                        "reference",
                        format!("reference at t = {t:.3} s: {e}"),
                    ),
                    estimate,
                ),
            }
        }
        self.stop_target(t, guess)
    }

    /// The reference at `t` without side effects (for the feedforward's look-ahead).
    #[inline]
    fn target_quiet(&mut self, t: f64, guess: &[f64; 6]) -> Option<(Target, M::Kinematics)> {
        if matches!(self.mode, Mode::Running | Mode::Finished) {
            return self.routine_target(t, LEAD).ok();
        }
        self.stop_target(t, guess)
    }

    /// The routine's reference at `t` (`which`: [`NOW`] or [`LEAD`], whose sampling hint to use).
    #[inline]
    fn routine_target(
        &mut self,
        t: f64,
        which: usize,
    ) -> Result<(Target, M::Kinematics), ModelError> {
        let s = self
            .trajectory
            .sample_with_hint(t, &mut self.sample_hints[which])
            .map_err(|e| ModelError::Backend(e.to_string()))?;
        let (r, kin) = device_reference_at(&self.model, &s)?;
        let target = Target {
            joints: JointState {
                q: [r.q[0], r.q[1]],
                qd: r.qd_a,
                qdd: r.qdd_a,
            },
            q: r.q,
            patient: Some(r.patient),
            phase: Some(s.phase),
        };
        Ok((target, kin))
    }

    /// The protective stop's reference at `t`, if one is under way.
    fn stop_target(&self, t: f64, guess: &[f64; 6]) -> Option<(Target, M::Kinematics)> {
        let stop = self.stop.as_ref()?;
        let joints = stop.at(t);
        let q = self.model.passive_coordinates(&joints.q, guess).ok()?;
        let kin = self.model.kinematics(&q).ok()?;
        let target = Target {
            joints,
            q,
            patient: None,
            phase: None,
        };
        Some((target, kin))
    }

    /// One control cycle at time `t` (s, on the loop's clock).
    pub fn step<A, S, I>(&mut self, io: &mut DeviceIo<A, S, I>, t: f64) -> CycleReport
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        let period = self.config.period_s;
        let mut violations: Vec<Violation> = Vec::new();
        if let Some(last) = self.last_step_t {
            let gap = t - last;
            if gap > self.supervisor.limits().deadline_s {
                violations.push(Violation::new(
                    EventKind::Deadline,
                    "deadline",
                    format!(
                        "control cycle late: {:.1} ms since the last (limit {:.1} ms)",
                        gap * 1e3,
                        self.supervisor.limits().deadline_s * 1e3
                    ),
                ));
            }
        }
        self.last_step_t = Some(t);

        // Sensors.
        let mut readings = Readings::default();
        let mut theta_dot = [0.0; NA];
        for i in 0..NA {
            match io.actuators[i].read() {
                Ok(s) => {
                    // A motor encoder cannot move farther in one cycle than the drive can
                    // turn: a larger jump is a glitch, rejected (the last plausible reading
                    // stands in) and a protective stop; rejected for longer than the encoder
                    // timeout, the encoder is lost and the drives quick-stop.
                    let step = self.supervisor.limits().max_encoder_step_rad;
                    let (position, velocity) = match self.last_theta[i] {
                        Some((last, v))
                            if !s.position.is_finite() || (s.position - last).abs() > step =>
                        {
                            self.rejected_theta[i] += 1;
                            violations.push(Violation::new(
                                EventKind::Plausibility,
                                MOTOR_ENCODERS[i],
                                format!(
                                    "motor encoder Q{}: jumped {:.2}° in one cycle (at most \
                                     {:.2}° plausible); reading rejected",
                                    i + 1,
                                    (s.position - last).to_degrees(),
                                    step.to_degrees()
                                ),
                            ));
                            (last, v)
                        }
                        last => {
                            self.rejected_theta[i] = 0;
                            let v = match last {
                                Some((_, v))
                                    if !s.velocity.is_finite()
                                        || s.velocity.abs() > step / period =>
                                {
                                    v
                                }
                                _ => s.velocity,
                            };
                            self.last_theta[i] = Some((s.position, v));
                            (s.position, v)
                        }
                    };
                    readings.theta[i] = position;
                    theta_dot[i] = velocity;
                    let lost = f64::from(self.rejected_theta[i]) * period
                        > self.supervisor.limits().encoder_timeout_s;
                    if lost {
                        self.drive_stop(
                            io,
                            t,
                            format!("motor encoder Q{}: implausible for too long", i + 1),
                        );
                    }
                    if let Some(v) = self.watchdogs.actuators[i].observe(s.stamp.counter, t) {
                        // Without the motor angle neither the link angle nor the motor loop
                        // can be trusted: the drives hold on their own (quick stop).
                        self.record_violation(t, &v);
                        self.drive_stop(io, t, v.cause);
                    }
                }
                Err(e) => {
                    // An unreadable drive is quick-stopped, its motor on the holding brake:
                    // the last angle read is where the brake holds it, so the link angle
                    // stays observable through the spring (θ − δ) and the hold can be
                    // watched; a zero here would read as a leap of the whole device.
                    if let Some((last, _)) = self.last_theta[i] {
                        readings.theta[i] = last;
                    }
                    let cause = format!("drive Q{} unreadable: {e}", i + 1);
                    self.drive_stop(io, t, cause);
                }
            }
            match io.deflection[i].read_angle() {
                Ok(s) => {
                    readings.deflection[i] = s.angle;
                    self.last_deflection[i] = s.angle;
                    if let Some(v) = self.watchdogs.deflection[i].observe(s.stamp.counter, t) {
                        violations.push(v);
                    }
                }
                Err(e) => {
                    // Hold the last deflection: q̂ then errs by at most the torque change / k.
                    readings.deflection[i] = self.last_deflection[i];
                    violations.push(Violation::new(
                        EventKind::SensorFault,
                        DEFLECTION_ENCODERS[i],
                        format!("deflection encoder Q{}: {e}", i + 1),
                    ));
                }
            }
            match io.imus[i].read_angle() {
                Ok(s) => {
                    if self.last_imu_counter[i] != Some(s.stamp.counter) {
                        self.last_imu_counter[i] = Some(s.stamp.counter);
                        readings.imu[i] = Some(s.angle);
                    }
                    if let Some(v) = self.watchdogs.imus[i].observe(s.stamp.counter, t) {
                        violations.push(v);
                    }
                }
                Err(e) => {
                    if let Some(mut v) = self.watchdogs.imus[i].stale(t) {
                        v.cause = format!("{} ({e})", v.cause);
                        violations.push(v);
                    }
                }
            }
        }

        // Estimate.
        let (estimate, model_error, estimate_kin) =
            self.estimator.update_at(&self.model, &readings, theta_dot);
        if let Some(e) = model_error {
            violations.push(Violation::new(
                EventKind::ModelError,
                "state estimate",
                format!("state estimate: {e}"),
            ));
        }
        for v in violations.drain(..) {
            self.protective_stop(t, v, Some(&estimate));
        }

        // Reference and feedforward.
        let guess = *self.estimator.coordinates();
        let mut target = self.target(t, &guess, Some(&estimate));
        // Bumpless start: the plant rests a little off the routine's first pose (a held knee
        // bends under the leg's weight), so the reference starts where the device is and blends
        // into the routine's over `START_BLEND_S`.
        if let Some((tg, _)) = target.as_mut() {
            if self.start_offset.is_none() && self.mode == Mode::Running {
                self.start_offset = Some((
                    [
                        estimate.q[0] - tg.joints.q[0],
                        estimate.q[1] - tg.joints.q[1],
                    ],
                    t,
                ));
            }
            if let (Some((offset, t0)), true) = (self.start_offset, tg.patient.is_some()) {
                let u = ((t - t0) / START_BLEND_S).clamp(0.0, 1.0);
                let s = 1.0 - u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
                let ds = -30.0 * u * u * (1.0 - u) * (1.0 - u) / START_BLEND_S;
                for i in 0..NA {
                    tg.joints.q[i] += offset[i] * s;
                    tg.joints.qd[i] += offset[i] * ds;
                }
            }
        }
        let lead_target = match target {
            Some(_) => self.target_quiet(t + self.config.feedforward_lead_s, &guess),
            None => None,
        };
        // Each instant's model calls read the state its reference came with.
        let ff_now = target.as_ref().and_then(|(tg, kin)| {
            feedforward_at(&self.model, self.knee, kin, &tg.joints.qd, &tg.joints.qdd).ok()
        });
        let ff_lead = lead_target.as_ref().and_then(|(tg, kin)| {
            feedforward_at(&self.model, self.knee, kin, &tg.joints.qd, &tg.joints.qdd).ok()
        });
        // The reference's own torque rate, for the inner loop's setpoint rate.
        let lead = self.config.feedforward_lead_s;
        let feed_rate: [f64; NA] = match (ff_lead, ff_now, lead > 0.0) {
            (Some(ahead), Some(now), true) => {
                std::array::from_fn(|i| (ahead.tau[i] - now.tau[i]) / lead)
            }
            _ => [0.0; NA],
        };
        let ff = ff_lead.or(ff_now);
        // Gravity (and the knee's static share) at the estimated state instead of the
        // reference's: the leg near extension has a negative gravity stiffness along its axis
        // (the arch thrust grows as the knee straightens), which position feedback alone would
        // have to overcome; compensating it where the leg is removes it.
        let ff = ff.map(|mut f| {
            let zero = [0.0; NA];
            let reference = lead_target.as_ref().or(target.as_ref()).map(|(_, kin)| kin);
            if let (true, true, Some(kin_ref)) =
                (self.config.gravity_at_estimate, estimate.closed, reference)
            {
                let here = match &estimate_kin {
                    Some(kin) => feedforward_at(&self.model, self.knee, kin, &zero, &zero),
                    None => feedforward(&self.model, self.knee, &estimate.q, &zero, &zero),
                };
                let there = feedforward_at(&self.model, self.knee, kin_ref, &zero, &zero);
                if let (Ok(here), Ok(there)) = (here, there) {
                    for i in 0..NA {
                        f.tau[i] += here.tau[i] - there.tau[i];
                    }
                }
            }
            f
        });
        let feed = match ff {
            Some(f) => {
                self.last_feedforward = f;
                f
            }
            None => self.last_feedforward,
        };
        // This cycle's model state at the reference (none for a held last reference).
        let kin = target.as_ref().map(|(_, kin)| kin);
        let target = target.as_ref().map(|(tg, _)| *tg).or(self.last_target);
        let joints = target.map(|tg| tg.joints).unwrap_or(JointState {
            q: [estimate.q[0], estimate.q[1]],
            qd: [0.0; NA],
            qdd: [0.0; NA],
        });
        if let Some(tg) = target {
            self.last_target = Some(tg);
        }

        // Heel force from the measured spring torques through the device model.
        let alpha = self.factors.heel_force;
        let qdev = [estimate.q[0], estimate.q[1], estimate.q[2], estimate.q[3]];
        // The device's coordinates are the first four of the estimate's: their sines and
        // cosines are already known.
        let device_kin = match estimate_kin.as_ref().and_then(|k| k.sin_cos()) {
            Some((sin, cos)) => self.device.kinematics_from(
                &qdev,
                &[sin[0], sin[1], sin[2], sin[3]],
                &[cos[0], cos[1], cos[2], cos[3]],
            ),
            None => self.device.kinematics(&qdev),
        };
        if let Ok(f) = device_kin.and_then(|kin| {
            let tau_dev = self
                .device
                .inverse_dynamics_at(&kin, &estimate.qd_a, &joints.qdd)?;
            let j = self.device.foot_jacobian_at(&kin)?;
            let diff = [
                estimate.spring_torque[0] - tau_dev[0],
                estimate.spring_torque[1] - tau_dev[1],
            ];
            solve2_transposed(&j, &diff)
        }) {
            if self.heel_force_started {
                for k in 0..2 {
                    self.heel_force[k] += alpha * (f[k] - self.heel_force[k]);
                }
            } else {
                self.heel_force = f;
                self.heel_force_started = true;
            }
        }
        let expected = ff_now.map(|f| f.heel_force).unwrap_or(self.heel_force);
        let load = (self.heel_force[0] - expected[0]).hypot(self.heel_force[1] - expected[1]);

        // Feedback: PD on the actuated joints, scaled by the (clamped) reduced inertia.
        let lightest = [
            [self.config.mass_bounds[0], 0.0],
            [0.0, self.config.mass_bounds[0]],
        ];
        let mass = target
            .and_then(|tg| match kin {
                Some(kin) => self.model.reduced_dynamics_at(kin, &tg.joints.qd).ok(),
                None => self.model.reduced_dynamics(&tg.q, &tg.joints.qd).ok(),
            })
            .map(|r| r.mass)
            .unwrap_or(lightest);
        let gains = modal_gains(
            &mass,
            self.config.mass_bounds,
            (self.config.outer_bandwidth, self.config.outer_damping),
            (self.factors.softest_spring, self.config.spring_mode_damping),
        );
        let e = [joints.q[0] - estimate.q[0], joints.q[1] - estimate.q[1]];
        let ed = [
            joints.qd[0] - estimate.qd_a[0],
            joints.qd[1] - estimate.qd_a[1],
        ];
        let (slow, fast) = (self.factors.feedback, self.factors.resonance);
        for i in 0..NA {
            let (k, d, r) = (
                gains.stiffness[i],
                gains.damping[i],
                gains.resonance_damping[i],
            );
            let outer = k[0] * e[0] + k[1] * e[1] + d[0] * ed[0] + d[1] * ed[1];
            let resonance = r[0] * ed[0] + r[1] * ed[1];
            if outer.is_finite() && resonance.is_finite() {
                self.feedback[i] += slow * (outer - self.feedback[i]);
                self.resonance_feedback[i] += fast * (resonance - self.resonance_feedback[i]);
            }
        }
        let tau_demand: [f64; NA] =
            std::array::from_fn(|i| feed.tau[i] + self.feedback[i] + self.resonance_feedback[i]);
        // Supervisor.
        if self.mode != Mode::Idle {
            let inputs = SupervisorInputs {
                q: estimate.q,
                qd_a: estimate.qd_a,
                patient_rate: estimate.patient_rate,
                serial: estimate.serial,
                parallel: estimate.parallel,
                tau_demand,
                spring_torque: estimate.spring_torque,
                heel_force: self.heel_force,
                imu_residual: estimate.imu_residual,
            };
            let mut found = std::mem::take(&mut self.violations);
            self.supervisor.check(&inputs, &mut found);
            for v in found.drain(..) {
                self.protective_stop(t, v, Some(&estimate));
            }
            // Once the leg is at rest in a latched stop, watch that it stays there.
            if matches!(self.mode, Mode::Stopped | Mode::DriveStopped) && estimate.closed {
                let leg = estimate.patient();
                // The pose the device holds: the stop profile's end (the last reference), or
                // where the leg was when the drives quick-stopped onto their brakes.
                let held = match (self.mode, self.last_target) {
                    (Mode::Stopped, Some(tg)) => [std::f64::consts::PI - tg.q[4], tg.q[5]],
                    _ => leg,
                };
                let hold = self
                    .hold
                    .get_or_insert_with(|| HoldWatch::new(t, held, leg));
                if let Some(v) = hold.observe(estimate.patient()) {
                    found.push(v);
                }
            }
            for v in found.drain(..) {
                self.record_violation(t, &v);
            }
            self.violations = found;
        }

        // Reverse on load.
        if self.mode == Mode::Running {
            let threshold = self.trajectory.reverse_on_load_threshold_n();
            if load > threshold {
                self.load_time += period;
            } else {
                self.load_time = 0.0;
            }
            if self.load_time >= self.config.reverse_on_load_persistence_s {
                self.load_time = 0.0;
                if self.reversed {
                    if load > 1.5 * threshold {
                        self.protective_stop(
                            t,
                            Violation::new(
                                EventKind::FootForceLimit,
                                "reverse on load",
                                format!(
                                    "load {load:.0} N persists during the reversal (threshold \
                                     {threshold:.0} N)"
                                ),
                            ),
                            Some(&estimate),
                        );
                    }
                } else {
                    match self.trajectory.reverse_on_load(t) {
                        Ok(reversal) => {
                            self.events.record(
                                t,
                                EventKind::ReverseOnLoad,
                                format!(
                                    "load {load:.0} N above {threshold:.0} N: returning to the \
                                     extension end"
                                ),
                            );
                            self.trajectory = reversal;
                            self.reversed = true;
                        }
                        Err(e) => self.protective_stop(
                            t,
                            Violation::new(
                                EventKind::ModelError,
                                "reversal plan",
                                format!("reversal could not be planned: {e}"),
                            ),
                            Some(&estimate),
                        ),
                    }
                }
            }
            if self.mode == Mode::Running && t >= self.trajectory.end_time() {
                self.mode = Mode::Finished;
                self.events.record(
                    t,
                    EventKind::SessionEnd,
                    "trajectory complete: holding at the extension end",
                );
            }
        }
        if self.mode == Mode::Stopping
            && let Some(stop) = &self.stop
            && t >= stop.end_time()
        {
            self.mode = Mode::Stopped;
            self.events.record(
                t,
                EventKind::AtRest,
                "protective stop complete: at rest, holding the leg (latched)",
            );
        }

        // Torque loops and commands.
        let mut motor_torque = None;
        if matches!(
            self.mode,
            Mode::Running | Mode::Finished | Mode::Stopping | Mode::Stopped
        ) {
            let limit = self.supervisor.limits().max_link_torque;
            let mut command = [0.0; NA];
            let mut ok = true;
            for i in 0..NA {
                let link_torque = tau_demand[i].clamp(-limit, limit);
                let sensors = SeaSensors {
                    motor_angle: estimate.theta[i],
                    motor_velocity: estimate.theta_dot[i],
                    link_angle: estimate.q[i],
                    link_velocity: estimate.qd_a[i],
                };
                let result = match &mut self.inner {
                    Inner::Deflection(loops) => loops[i].step(
                        DeflectionDemand {
                            link_torque,
                            link_torque_rate: feed_rate[i],
                            link_reference: joints.q[i],
                            link_reference_rate: joints.qd[i],
                            link_reference_acceleration: joints.qdd[i],
                        },
                        &sensors,
                        period,
                    ),
                    Inner::TorqueFeedback(loops) => loops[i].step(
                        TorqueDemand {
                            link_torque,
                            link_acceleration: joints.qdd[i],
                        },
                        &sensors,
                        period,
                    ),
                };
                match result {
                    Ok(c) if c.motor_torque.is_finite() => command[i] = c.motor_torque,
                    Ok(_) | Err(_) => {
                        // Never a non-finite torque to a motor: keep the last command.
                        command[i] = self.last_motor_torque[i];
                        ok = false;
                    }
                }
            }
            if !ok {
                self.protective_stop(
                    t,
                    Violation::new(
                        EventKind::ModelError,
                        "torque loop",
                        "torque loop produced no finite command (held the last)",
                    ),
                    Some(&estimate),
                );
            }
            let mut failed = None;
            for (i, a) in io.actuators.iter_mut().enumerate() {
                if let Err(e) = a.command_torque(command[i]) {
                    failed = Some(format!("drive Q{} refused a torque command: {e}", i + 1));
                }
            }
            match failed {
                Some(cause) => self.drive_stop(io, t, cause),
                None => {
                    self.last_motor_torque = command;
                    motor_torque = Some(command);
                }
            }
        }

        CycleReport {
            t,
            mode: self.mode,
            reference: joints,
            reference_patient: target.and_then(|tg| tg.patient),
            estimate,
            feedforward: feed,
            tau_demand,
            motor_torque,
            heel_force: self.heel_force,
            load,
            phase: target.and_then(|tg| tg.phase),
        }
    }
}

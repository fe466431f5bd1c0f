//! The control loop: one call of [`Controller::step`] per period reads every sensor through the
//! driver traits, estimates the state, asks the supervisor, and commands both drives. The cycle's
//! phases (sense, reference, feed-forward, heel force, feedback, supervise, command) each live
//! in their own file under `cycle/`; `step` is their sequence.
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

mod cycle;
pub mod estimator;
pub mod feedforward;
pub mod io;

use serde::Serialize;

use crate::drivers::hal::{Actuator, LinkAngleSensor};
use crate::knee_joint::KneeBehaviour;
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::reference::device_reference;
use crate::routine::{Phase, Trajectory};
use crate::safety::cross_check::{ImuCrossCheck, TorqueBalance};
use crate::safety::events::{EventKind, EventLog};
use crate::safety::hold::HoldWatch;
use crate::safety::stop::{JointState, StopProfile};
use crate::safety::{SafetyLimits, Supervisor, Violation, Watchdog};
use crate::sea::{
    DeflectionController, DeflectionLoopDesign, SeaError, SeaParameters, TorqueController,
    TorqueLoopDesign,
};
use estimator::{Estimate, Estimator, EstimatorConfig};
use feedforward::Feedforward;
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

    /// The device alone (no patient at the heel): the motor position controlled at 50 rad/s
    /// (ζ = 1) to θ_d = q_d + τ_ff/k, the spring a filter between motor and link, and no outer
    /// feedback on the link angle. Why: the unloaded links weigh ≈ 0.01–0.04 kg·m² reduced, so
    /// their spring mode runs at √(k/m) ≈ 140–280 rad/s with nothing but the motor to damp it;
    /// the device alone has no gravitational instability to fight (its gravity stiffness is
    /// ≈ 0.5 N·m/rad against the spring's 800), and link-referenced feedback reaching the motor
    /// through its position loop is non-collocated, lagged at that mode and destabilises it
    /// (measured: the defaults trip the 1 rad/s speed limit within 0.3 s, outer loops of 2–10
    /// rad/s within 25–190 s; without it the heel slide's path completes with the motor loop
    /// anywhere in 30–250 rad/s). The motor loop sits below the lightest mode so the motor is
    /// mass-like there. The link then follows the reference to (τ − τ_ff)/k: the feed-forward's
    /// error over the spring.
    pub fn for_device_alone(sea: &SeaParameters, period_s: f64) -> Self {
        let inner = DeflectionLoopDesign {
            bandwidth: 50.0,
            damping_ratio: 1.0,
        };
        Self {
            outer_bandwidth: 0.0,
            spring_mode_damping: 0.0,
            inner: InnerLoop::Deflection(inner),
            feedforward_lead_s: 2.0 * inner.damping_ratio / inner.bandwidth,
            ..Self::for_actuator(sea, period_s)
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
    /// Cross-checks for sensors stuck at a plausible value.
    torque_balance: TorqueBalance,
    imu_check: ImuCrossCheck,
    /// Why the supervise phase wants the drives on their brakes (the command phase acts).
    brake_request: Option<String>,
    /// Cycles each motor encoder and spring encoder reading has not changed.
    unchanged_theta: [u32; NA],
    unchanged_deflection: [u32; NA],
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
            torque_balance: TorqueBalance::new(
                config.period_s,
                [sea[0].reflected_inertia(), sea[1].reflected_inertia()],
                [sea[0].damping, sea[1].damping],
                stiffness,
            ),
            imu_check: ImuCrossCheck::default(),
            brake_request: None,
            unchanged_theta: [0; NA],
            unchanged_deflection: [0; NA],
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

    /// The largest motor–spring torque-balance residual of each actuator so far, N·m.
    pub fn torque_balance_peak(&self) -> [f64; NA] {
        self.torque_balance.peak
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
        // The same latched stop, the drives doing the stopping. The event says what was done
        // (the brakes engaged), not that the leg is held: the hold watch reports that.
        if !self.mode.latched() {
            self.events.record(
                t,
                EventKind::ProtectiveStop,
                format!("{cause} — drive-side quick stop, brakes engaged"),
            );
            self.latched_at = Some(t);
        }
        self.mode = Mode::DriveStopped;
    }

    /// One control cycle at time `t` (s, on the loop's clock).
    pub fn step<A, S, I>(&mut self, io: &mut DeviceIo<A, S, I>, t: f64) -> CycleReport
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        // Sense (the estimate made here, in this frame, between the reads and its checks).
        let sensed = self.read_sensors(io, t);
        let (estimate, model_error, estimate_kin) =
            self.estimator
                .update_at(&self.model, &sensed.readings, sensed.theta_dot);
        self.check_estimate(io, t, &sensed, &estimate, model_error);
        // Reference, now and ahead.
        let guess = *self.estimator.coordinates();
        let mut now = self.target(t, &guess, Some(&estimate));
        self.bumpless_start(t, &estimate, &mut now);
        let lead = self.lead_target(t, &guess, now.is_some());
        let ff = self.feed_forward(
            now.as_ref(),
            lead.as_ref(),
            &estimate,
            estimate_kin.as_ref(),
        );
        // This cycle's model state at the reference (none for a held last reference).
        let kin = now.as_ref().map(|(_, kin)| kin);
        let (target, joints) = self.held_reference(now.as_ref().map(|(tg, _)| tg), &estimate);
        let load =
            self.estimate_heel_force(&estimate, estimate_kin.as_ref(), &joints, ff.now.as_ref());
        let tau_demand = self.feedback_demand(target, kin, &joints, &estimate, &ff.feed);
        self.supervise(t, &estimate, tau_demand, load);
        let motor_torque = self.command(io, t, &estimate, &joints, tau_demand, ff.rate);

        CycleReport {
            t,
            mode: self.mode,
            reference: joints,
            reference_patient: target.and_then(|tg| tg.patient),
            estimate,
            feedforward: ff.feed,
            tau_demand,
            motor_torque,
            heel_force: self.heel_force,
            load,
            phase: target.and_then(|tg| tg.phase),
        }
    }
}

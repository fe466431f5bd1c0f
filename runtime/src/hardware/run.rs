//! The entry points of `knee-rehab run --can IFACE --imu I2C_DEV [--dry-run]`: the session of
//! `simulate`, on the hardware ([`super::backend`]) in real time.
//!
//! [`run`] is all the CLI calls. Without the `linux-can` feature it returns
//! [`RunError::NotCompiledIn`], whose message says so and how to rebuild. With it, it opens
//! the SocketCAN interface (one socket per participant) and the Linux I²C device, then either
//! checks the bus and the devices ([`super::dry_run`]) and returns, or brings the hardware up,
//! refuses to start unless the device rests within [`START_POSE_TOLERANCE_DEG`] of the
//! routine's first pose, zero-calibrates the IMUs there and runs the control loop at the
//! session's period on the monotonic clock until the routine ends or a stop has held the leg.

use super::backend::{HardwareBackend, HardwareError, QuickStopRecord};
use super::dry_run::DryRunReport;
use crate::control::{ControllerError, Mode};
use crate::drivers::can::{BusError, CanBus};
use crate::drivers::clock::Clock;
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::plan::{PlanError, StopRule};
use crate::routine::RoutineError;
use crate::safety::events::Event;
use crate::session::{SessionObserver, SessionSpec};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use std::time::Duration;

/// How far (each of Q1, Q2) the resting device may be from the routine's first pose, °.
pub const START_POSE_TOLERANCE_DEG: f64 = 2.0;

/// What `knee-rehab run` was asked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunArgs {
    /// SocketCAN interface, e.g. `can0`.
    pub can: String,
    /// Linux I²C device of the IMUs, e.g. `/dev/i2c-1`.
    pub imu: String,
    /// Check the bus and the devices, then exit.
    pub dry_run: bool,
}

/// Why `run` failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(
        "hardware support is not compiled in: this knee-rehab was built without the `linux-can` \
         feature (rebuild with `cargo build -p runtime --features linux-can`); `knee-rehab \
         simulate` runs the same session on the simulator"
    )]
    NotCompiledIn,
    #[error("CAN interface {iface}: {source}")]
    Can {
        iface: String,
        #[source]
        source: BusError,
    },
    #[error("I²C device {path}: {source}")]
    I2c {
        path: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("dry run failed:\n{0}")]
    DryRunFailed(DryRunReport),
    #[error("hardware: {0}")]
    Hardware(#[from] HardwareError),
    #[error(
        "the device rests at Q1 {:.1}°, Q2 {:.1}°, but the routine starts at Q1 {:.1}°, Q2 {:.1}° \
         (tolerance {START_POSE_TOLERANCE_DEG}°): move it to the start pose first",
        .measured[0].to_degrees(), .measured[1].to_degrees(),
        .start[0].to_degrees(), .start[1].to_degrees()
    )]
    NotAtStartPose {
        measured: [f64; NA],
        start: [f64; NA],
    },
    #[error("routine: {0}")]
    Routine(#[from] RoutineError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("{0}")]
    Options(String),
}

pub use crate::plan::SessionPlan;

/// Plans the routine of `spec` for the patient in `model` and builds its controller: the
/// simulator's plan ([`crate::plan::plan_session`]).
pub fn plan_session<M: LegModel + Clone, D: DeviceModel>(
    model: M,
    device: D,
    spec: &SessionSpec,
) -> Result<SessionPlan<M, D>, RunError> {
    crate::plan::plan_session(model, device, spec).map_err(|e| match e {
        PlanError::Routine(e) => RunError::Routine(e),
        PlanError::Model(e) => RunError::Model(e),
        PlanError::Controller(e) => RunError::Controller(e),
        PlanError::Options(e) => RunError::Options(e),
    })
}

/// What a hardware session did.
#[derive(Debug, Clone)]
pub struct HardwareRun {
    pub events: Vec<Event>,
    pub final_mode: Mode,
    pub control_cycles: usize,
    /// Cycles that started later than one period after the previous one.
    pub late_cycles: usize,
    pub longest_cycle_gap_s: f64,
    pub quick_stop: Option<QuickStopRecord>,
    pub duration_s: f64,
}

/// Observes nothing.
struct Unobserved;

impl SessionObserver for Unobserved {}

/// Brings `backend` to the start of the session: checks the start pose, calibrates the IMUs,
/// enables the drives (the controller's start). Then runs the loop in real time on `clock`.
pub fn run_session_on<B, I, Dl, C, M, D>(
    backend: &mut HardwareBackend<B, I, Dl, C>,
    model: &M,
    plan: SessionPlan<M, D>,
    spec: &SessionSpec,
    clock: &C,
) -> Result<HardwareRun, RunError>
where
    B: CanBus,
    I: I2c,
    Dl: DelayNs,
    C: Clock + Clone,
    M: LegModel + Clone,
    D: DeviceModel,
{
    run_session_on_observed(backend, model, plan, spec, clock, &mut Unobserved)
}

/// [`run_session_on`], telling `observer` each event as it is logged and the session's time
/// now and then (the session store records a hardware session as it happens too; the observer
/// must not block the real-time loop).
pub fn run_session_on_observed<B, I, Dl, C, M, D>(
    backend: &mut HardwareBackend<B, I, Dl, C>,
    model: &M,
    plan: SessionPlan<M, D>,
    spec: &SessionSpec,
    clock: &C,
    observer: &mut dyn SessionObserver,
) -> Result<HardwareRun, RunError>
where
    B: CanBus,
    I: I2c,
    Dl: DelayNs,
    C: Clock + Clone,
    M: LegModel + Clone,
    D: DeviceModel,
{
    let SessionPlan {
        mut controller,
        start,
        end_planned,
        ..
    } = plan;
    let guess = start.q;
    let (qa, _) = backend.calibrate_imus(|qa| {
        model
            .passive_coordinates(&qa, &guess)
            .map(|q| [q[2], q[3]])
            .map_err(|e| e.to_string())
    })?;
    let tol = START_POSE_TOLERANCE_DEG.to_radians();
    if (0..NA).any(|i| (qa[i] - start.q[i]).abs() > tol) {
        return Err(RunError::NotAtStartPose {
            measured: qa,
            start: [start.q[0], start.q[1]],
        });
    }
    let period = Duration::from_secs_f64(spec.sim.control_period_s);
    let t0 = clock.now();
    let now = || (clock.now() - t0).as_secs_f64();
    let _ = controller.start(&mut backend.io, now());
    let mut cycles = 0;
    let mut late = 0;
    let mut longest = 0.0f64;
    let mut last: Option<f64> = None;
    let mut stop_rule = StopRule::new(spec, end_planned);
    let mut next = clock.now();
    let (mut events_told, mut last_progress) = (0, 0.0);
    loop {
        let t = now();
        if let Some(l) = last {
            longest = longest.max(t - l);
            if t - l > 1.5 * spec.sim.control_period_s {
                late += 1;
            }
        }
        last = Some(t);
        let report = backend.cycle(&mut controller, t);
        cycles += 1;
        let logged = controller.events().events();
        if logged.len() > events_told {
            observer.events(&logged[events_told..]);
            events_told = logged.len();
        }
        if t - last_progress >= 0.5 {
            last_progress = t;
            observer.progress(t, end_planned);
        }
        // The hardware knows the device's speed from its estimate.
        let at_rest = crate::plan::at_rest(&report.estimate.qd);
        if stop_rule.over(t, controller.mode(), at_rest).is_some() {
            break;
        }
        next += period;
        let wait = next.saturating_sub(clock.now());
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
    }
    // The session is over: power off (a latched stop stays quick-stopped until the operator
    // acts; a finished session holds nothing more).
    if !controller.mode().latched() {
        for a in backend.io.actuators.iter_mut() {
            let _ = crate::drivers::hal::Actuator::disable(a);
        }
    }
    Ok(HardwareRun {
        events: controller.events().events().to_vec(),
        final_mode: controller.mode(),
        control_cycles: cycles,
        late_cycles: late,
        longest_cycle_gap_s: longest,
        quick_stop: backend.quick_stop().cloned(),
        duration_s: now(),
    })
}

/// What `run` did.
#[derive(Debug, Clone)]
pub enum RunOutcome {
    DryRun(DryRunReport),
    Session(HardwareRun),
}

/// `knee-rehab run`: the session `spec` for the patient in `model` on the hardware at
/// `args.can` / `args.imu`, or only the dry run.
pub fn run<M: LegModel + Clone, D: DeviceModel>(
    args: &RunArgs,
    model: M,
    device: D,
    spec: &SessionSpec,
) -> Result<RunOutcome, RunError> {
    run_observed(args, model, device, spec, &mut Unobserved)
}

/// [`run`], telling `observer` what the session does (see [`run_session_on_observed`]).
#[cfg(not(feature = "linux-can"))]
pub fn run_observed<M: LegModel + Clone, D: DeviceModel>(
    _args: &RunArgs,
    _model: M,
    _device: D,
    _spec: &SessionSpec,
    _observer: &mut dyn SessionObserver,
) -> Result<RunOutcome, RunError> {
    Err(RunError::NotCompiledIn)
}

/// [`run`], telling `observer` what the session does (see [`run_session_on_observed`]).
#[cfg(feature = "linux-can")]
pub fn run_observed<M: LegModel + Clone, D: DeviceModel>(
    args: &RunArgs,
    model: M,
    device: D,
    spec: &SessionSpec,
    observer: &mut dyn SessionObserver,
) -> Result<RunOutcome, RunError> {
    use super::backend::HardwareConfig;
    use super::dry_run::{DryRunTargets, dry_run};
    use super::links::share_i2c;
    use crate::drivers::clock::MonotonicClock;
    use crate::drivers::linux::{I2cdev, SocketCanBus};

    let open_can = || {
        SocketCanBus::open(&args.can).map_err(|source| RunError::Can {
            iface: args.can.clone(),
            source,
        })
    };
    let open_i2c = || {
        I2cdev::new(&args.imu).map_err(|source| RunError::I2c {
            path: args.imu.clone(),
            source: Box::new(source),
        })
    };
    let mut bus = open_can()?;
    let mut i2c = open_i2c()?;
    let report =
        dry_run(&mut bus, &mut i2c, &DryRunTargets::device()).map_err(|source| RunError::Can {
            iface: args.can.clone(),
            source,
        })?;
    if !report.passed() {
        return Err(RunError::DryRunFailed(report));
    }
    if args.dry_run {
        return Ok(RunOutcome::DryRun(report));
    }
    drop(bus);
    let plan = plan_session(model.clone(), device, spec)?;
    let config = HardwareConfig::for_session(
        &plan.limits,
        &[spec.sea; NA],
        Duration::from_secs_f64(spec.sim.control_period_s),
    )?;
    let clock = MonotonicClock::new();
    let mut backend = HardwareBackend::connect(
        config,
        || SocketCanBus::open(&args.can),
        share_i2c(i2c),
        [LinuxDelay; NA],
        clock,
    )?;
    let run = run_session_on_observed(&mut backend, &model, plan, spec, &clock, observer)?;
    Ok(RunOutcome::Session(run))
}

/// `embedded-hal` delay by sleeping the thread (the BNO055's reset wait).
#[cfg(feature = "linux-can")]
#[derive(Debug, Clone, Copy, Default)]
pub struct LinuxDelay;

#[cfg(feature = "linux-can")]
impl DelayNs for LinuxDelay {
    fn delay_ns(&mut self, ns: u32) {
        std::thread::sleep(Duration::from_nanos(ns.into()));
    }
}

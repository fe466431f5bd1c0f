//! Nanoseconds per call of the generated functions the controller relies on, and of the
//! independent numeric Lagrangian (`crosscheck`, behind the `baseline` feature) doing the same
//! job, measured in the same run at the same state: the default patient placed by the set-up,
//! in a heel-slide pose (knee 60°), moving with q̇_a = (0.1, −0.2) rad/s, q̈_a = (0.3, 0.4) rad/s².
//!
//! The numeric reference has no closed-form IK or loop solution; its baseline for those is what
//! one would do with it: damped Newton on the closure (passive coordinates) and Newton on the
//! foot position over the actuated coordinates, with the loop re-solved at every step (IK),
//! both from a start 0.02 rad away.
//!
//! `controller/step` is one whole control cycle ([`Controller::step`]: sensors, estimate,
//! reference, feedforward, heel force, feedback, supervisor, torque loops, commands) of the
//! default heel slide, set up as `knee-rehab simulate --routine knee-flexion` sets it up (default
//! patient and settings, [`StepSession`]): the session is simulated to the middle of the first
//! repetition's flexion, the sensor readings of the next [`STEP_CYCLES`] cycles are recorded, and
//! the controller, restored to its state at the start of the window before every round, is
//! timed over them read back from memory (no simulator, no allocation in the timed loop). The
//! figure is the median over rounds of the mean ns per cycle.

use std::hint::black_box;
use std::time::{Duration, Instant};

use model_kernel::ModelError as KernelError;
use serde::Serialize;

use crate::control::io::DeviceIo;
use crate::control::{Controller, CycleReport, Mode};
use crate::drivers::hal::{Actuator, ActuatorState, LinkAngleSample, LinkAngleSensor};
use crate::model::generated::{GeneratedDevice, GeneratedLeg};
use crate::model::linalg::solve2;
use crate::model::{LegModel, Mechanism, ModelError, NA};
use crate::patient::{Patient, PatientSpec};
use crate::reference::heel_motion;
use crate::routine::settings::DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG;
use crate::routine::{Motion, Phase, TherapySettings, heel_slide_hip_flexion};
use crate::session::{Rig, SessionSpec};
use crate::setup::{SetupTargets, place_patient};

/// One measured function.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// `model/function`, e.g. `knee_5bar/inverse_dynamics`.
    pub name: String,
    pub generated_ns: f64,
    /// The numeric Lagrangian doing the same (None without the `baseline` feature).
    pub baseline_ns: Option<f64>,
}

impl Measurement {
    /// baseline / generated.
    pub fn speedup(&self) -> Option<f64> {
        self.baseline_ns.map(|b| b / self.generated_ns)
    }
}

/// ns per call of `f`, run for about `budget`.
fn time<T>(budget: Duration, mut f: impl FnMut() -> T) -> f64 {
    // Warm up and size a batch of about a millisecond.
    let mut batch = 1u64;
    loop {
        let start = Instant::now();
        for _ in 0..batch {
            black_box(f());
        }
        if start.elapsed() >= Duration::from_millis(1) || batch >= 1 << 30 {
            break;
        }
        batch *= 2;
    }
    let start = Instant::now();
    let mut calls = 0u64;
    while start.elapsed() < budget {
        for _ in 0..batch {
            black_box(f());
        }
        calls += batch;
    }
    start.elapsed().as_nanos() as f64 / calls.max(1) as f64
}

/// Newton on the foot position over the actuated coordinates, the loops re-solved each step.
pub fn newton_ik<const N: usize, const NC: usize, const K: usize, const NL: usize>(
    model: &impl Mechanism<N, NC, K, NL>,
    target: &[f64; 2],
    guess: &[f64; N],
) -> Result<[f64; N], ModelError> {
    let mut q = *guess;
    for _ in 0..30 {
        q = model.passive_coordinates(&[q[0], q[1]], &q)?;
        let foot = model.foot_position(&q);
        let r = [target[0] - foot[0], target[1] - foot[1]];
        if r[0].hypot(r[1]) < 1e-12 {
            return Ok(q);
        }
        let step = solve2(&model.foot_jacobian(&q)?, &r)?;
        q[0] += step[0];
        q[1] += step[1];
    }
    Err(KernelError::NotConverged { residual: f64::NAN }.into())
}

/// The benchmark state: the default patient's leg model and a heel-slide pose.
fn state() -> Result<(GeneratedLeg, [f64; 2], [f64; 6]), ModelError> {
    let patient = PatientSpec::new(1.70, 65.0)
        .build()
        .map_err(|e| ModelError::Backend(e.to_string()))?;
    let (_, leg) = place_patient(&patient, &SetupTargets::default())
        .map_err(|e| ModelError::Backend(e.to_string()))?;
    let model = GeneratedLeg::new(leg)?;
    let geometry = crate::patient::LegGeometry {
        thigh: leg.thigh_length,
        shank: leg.shank_length,
    };
    let knee = 60f64.to_radians();
    let hip = heel_slide_hip_flexion(&geometry, knee);
    let (heel, _, _) = heel_motion(
        model.hip(),
        leg.thigh_length,
        leg.shank_length,
        [std::f64::consts::PI - hip, knee],
        [0.0; 2],
        [0.0; 2],
    );
    let q = model.foot_inverse_kinematics(&heel, &model.working_modes())?;
    Ok((model, heel, q))
}

/// Runs every measurement, `budget` per function and implementation, `controller/step` on the
/// default heel slide ([`StepSession::default_heel_slide`]).
pub fn run(budget: Duration) -> Result<Vec<Measurement>, ModelError> {
    run_with(budget, &StepSession::default_heel_slide()?)
}

/// [`run`] with `controller/step` on `session`.
pub fn run_with(budget: Duration, session: &StepSession) -> Result<Vec<Measurement>, ModelError> {
    let mut all = functions(budget)?;
    all.push(Measurement {
        name: "controller/step".to_string(),
        generated_ns: controller_step(budget, session)?,
        baseline_ns: None,
    });
    Ok(all)
}

/// The session `controller/step` runs: what `knee-rehab simulate` is given.
#[derive(Debug, Clone, PartialEq)]
pub struct StepSession {
    pub patient: Patient,
    pub settings: TherapySettings,
    pub targets: SetupTargets,
}

impl StepSession {
    /// `knee-rehab simulate --routine knee-flexion` with every other option at its default: the
    /// default patient (1.70 m, 65 kg), knee 20°–120° at 120°/min, one warm-up cycle, two
    /// repetitions, 1 s pauses, reverse on load at 150 N (the binary checks that its defaults
    /// still say so).
    pub fn default_heel_slide() -> Result<Self, ModelError> {
        let patient = PatientSpec::new(1.70, 65.0)
            .build()
            .map_err(|e| ModelError::Backend(e.to_string()))?;
        let (knee_min, knee_max) = (DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG, 120.0);
        let settings = TherapySettings {
            speed_deg_per_min: 120.0,
            warm_up_cycles: 1,
            repetitions: 2,
            pause_at_extension_s: 1.0,
            pause_at_flexion_s: 1.0,
            reverse_on_load_n: 150.0,
            knee_rom_deg: [knee_min, knee_max],
            ..TherapySettings::heel_slide(knee_max)
        };
        let targets = SetupTargets {
            heel_slide_knee_deg: [knee_min, knee_max],
            ..SetupTargets::default()
        };
        Ok(Self {
            patient,
            settings,
            targets,
        })
    }
}

/// Control cycles recorded and replayed per round of `controller/step`.
pub const STEP_CYCLES: usize = 1000;

/// Never fails: a recorded reading played back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("no recorded reading")]
struct ReplayError;

/// An actuator playing back recorded readings, one per `read`; commands are kept, not applied.
#[derive(Debug, Clone)]
struct ReplayActuator {
    readings: Vec<ActuatorState>,
    next: usize,
    command: f64,
}

impl Actuator for ReplayActuator {
    type Error = ReplayError;

    fn read(&mut self) -> Result<ActuatorState, ReplayError> {
        let r = self.readings.get(self.next).copied().ok_or(ReplayError)?;
        self.next += 1;
        Ok(r)
    }

    fn command_torque(&mut self, torque: f64) -> Result<(), ReplayError> {
        self.command = torque;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), ReplayError> {
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), ReplayError> {
        Ok(())
    }

    fn disable(&mut self) -> Result<(), ReplayError> {
        Ok(())
    }
}

/// A link-angle sensor playing back recorded readings (a failed read recorded as `None`).
#[derive(Debug, Clone)]
struct ReplaySensor {
    readings: Vec<Option<LinkAngleSample>>,
    next: usize,
}

impl LinkAngleSensor for ReplaySensor {
    type Error = ReplayError;

    fn read_angle(&mut self) -> Result<LinkAngleSample, ReplayError> {
        let r = self.readings.get(self.next).copied().ok_or(ReplayError)?;
        self.next += 1;
        r.ok_or(ReplayError)
    }
}

type ReplayIo = DeviceIo<ReplayActuator, ReplaySensor, ReplaySensor>;

fn rewind(io: &mut ReplayIo) {
    for a in &mut io.actuators {
        a.next = 0;
    }
    for s in io.deflection.iter_mut().chain(&mut io.imus) {
        s.next = 0;
    }
}

/// The median ns of one `Controller::step` of `session` (see the module notes).
pub fn controller_step(budget: Duration, session: &StepSession) -> Result<f64, ModelError> {
    let rounds = controller_step_rounds(budget, session)?;
    Ok(rounds[rounds.len() / 2])
}

/// The mean ns per cycle of every timed round of [`controller_step`] (at least 11, for about
/// `budget`), sorted.
pub fn controller_step_rounds(
    budget: Duration,
    session: &StepSession,
) -> Result<Vec<f64>, ModelError> {
    let backend = |e: &dyn std::fmt::Display| ModelError::Backend(format!("controller/step: {e}"));
    let (_, leg) = place_patient(&session.patient, &session.targets).map_err(|e| backend(&e))?;
    let spec = SessionSpec::new(session.settings.clone());
    let mut rig = Rig::new(GeneratedLeg::new(leg)?, GeneratedDevice::new(), &spec)
        .map_err(|e| backend(&e))?;
    let flexing = rig
        .controller
        .trajectory()
        .phases()
        .into_iter()
        .find(|p| {
            matches!(
                p.phase,
                Phase::Repetition {
                    repetition: 1,
                    motion: Motion::Flexing
                }
            )
        })
        .ok_or_else(|| backend(&"no first repetition in the routine"))?;
    let start = 0.5 * (flexing.start_s + flexing.end_s);
    while rig.world.time() < start {
        rig.step().map_err(|e| backend(&e))?;
    }
    // The window: the controller's state at its start, then each cycle's readings and time.
    let snapshot = rig.controller.clone();
    let mut io: ReplayIo = DeviceIo {
        actuators: std::array::from_fn(|_| ReplayActuator {
            readings: Vec::with_capacity(STEP_CYCLES),
            next: 0,
            command: 0.0,
        }),
        deflection: std::array::from_fn(|_| ReplaySensor {
            readings: Vec::with_capacity(STEP_CYCLES),
            next: 0,
        }),
        imus: std::array::from_fn(|_| ReplaySensor {
            readings: Vec::with_capacity(STEP_CYCLES),
            next: 0,
        }),
    };
    let mut times = Vec::with_capacity(STEP_CYCLES);
    let mut recorded: Vec<CycleReport> = Vec::with_capacity(STEP_CYCLES);
    for _ in 0..STEP_CYCLES {
        rig.world.advance().map_err(|e| backend(&e))?;
        times.push(rig.world.time());
        for i in 0..NA {
            // The simulated devices' reads have no side effect: the controller reads the same.
            let a = rig.io.actuators[i].read().map_err(|e| backend(&e))?;
            io.actuators[i].readings.push(a);
            let d = rig.io.deflection[i].read_angle().ok();
            io.deflection[i].readings.push(d);
            let m = rig.io.imus[i].read_angle().ok();
            io.imus[i].readings.push(m);
        }
        let t = rig.world.time();
        recorded.push(rig.controller.step(&mut rig.io, t));
    }
    if recorded.iter().any(|r| r.mode != Mode::Running)
        || rig.controller.events().events().len() != snapshot.events().events().len()
    {
        return Err(backend(
            &"the recorded window left the routine (an event or a stop)",
        ));
    }
    // The replay must reproduce the recorded cycles exactly.
    let mut controller = snapshot.clone();
    for (k, &t) in times.iter().enumerate() {
        let report = controller.step(&mut io, t);
        if report != recorded[k] {
            return Err(backend(&format!(
                "replayed cycle {k} differs from the recorded one"
            )));
        }
    }
    let mut round = |controller: &mut Controller<GeneratedLeg, GeneratedDevice>| {
        controller.clone_from(&snapshot);
        rewind(&mut io);
        let start = Instant::now();
        for &t in &times {
            black_box(controller.step(&mut io, black_box(t)));
        }
        start.elapsed().as_nanos() as f64 / STEP_CYCLES as f64
    };
    for _ in 0..3 {
        round(&mut controller);
    }
    let mut rounds = Vec::new();
    let started = Instant::now();
    while rounds.len() < 11 || (started.elapsed() < budget && rounds.len() < 10_000) {
        rounds.push(round(&mut controller));
    }
    rounds.sort_by(f64::total_cmp);
    Ok(rounds)
}

/// The per-function measurements.
fn functions(budget: Duration) -> Result<Vec<Measurement>, ModelError> {
    let (leg, heel, q) = state()?;
    let device = GeneratedDevice::new();
    let q4 = [q[0], q[1], q[2], q[3]];
    let qd: [f64; NA] = [0.1, -0.2];
    let qdd: [f64; NA] = [0.3, 0.4];
    let tau = leg.inverse_dynamics(&q, &qd, &qdd)?;
    let tau4 = device.inverse_dynamics(&q4, &qd, &qdd)?;
    let near4 = [q4[0] + 0.02, q4[1] - 0.02, q4[2], q4[3]];
    let near = [q[0] + 0.02, q[1] - 0.02, q[2], q[3], q[4], q[5]];
    let p = *leg.params();
    let dp = generated::knee_5bar::Params::default();
    use generated::{knee_5bar as d, knee_5bar_leg as l};
    let (dmodes, lmodes) = (d::FOOT_DEFAULT_WORKING_MODES, l::FOOT_DEFAULT_WORKING_MODES);
    let qa = [q[0], q[1]];

    let generated: Vec<(&str, f64)> = vec![
        (
            "knee_5bar/inverse_dynamics",
            time(budget, || {
                d::inverse_dynamics(&dp, black_box(&q4), black_box(&qd), black_box(&qdd))
            }),
        ),
        (
            "knee_5bar/forward_dynamics",
            time(budget, || {
                d::forward_dynamics(&dp, black_box(&q4), black_box(&qd), black_box(&tau4))
            }),
        ),
        (
            "knee_5bar/foot_inverse_kinematics",
            time(budget, || {
                d::foot_inverse_kinematics(&dp, black_box(&heel), &dmodes)
            }),
        ),
        (
            "knee_5bar/passive_coordinates",
            time(budget, || {
                d::passive_coordinates(&dp, black_box(&qa), black_box(&near4))
            }),
        ),
        (
            "knee_5bar_leg/inverse_dynamics",
            time(budget, || {
                l::inverse_dynamics(&p, black_box(&q), black_box(&qd), black_box(&qdd))
            }),
        ),
        (
            "knee_5bar_leg/forward_dynamics",
            time(budget, || {
                l::forward_dynamics(&p, black_box(&q), black_box(&qd), black_box(&tau))
            }),
        ),
        (
            "knee_5bar_leg/constraint_forces",
            time(budget, || {
                l::constraint_forces(&p, black_box(&q), black_box(&qd), black_box(&qdd))
            }),
        ),
        (
            "knee_5bar_leg/foot_inverse_kinematics",
            time(budget, || {
                l::foot_inverse_kinematics(&p, black_box(&heel), &lmodes)
            }),
        ),
        (
            "knee_5bar_leg/passive_coordinates",
            time(budget, || {
                l::passive_coordinates(&p, black_box(&qa), black_box(&near))
            }),
        ),
    ];
    let baseline = baseline(budget, &leg, &heel, &q, &qd, &qdd, &tau, &tau4)?;
    Ok(generated
        .into_iter()
        .map(|(name, ns)| Measurement {
            name: name.to_string(),
            generated_ns: ns,
            baseline_ns: baseline.iter().find(|(n, _)| *n == name).map(|(_, b)| *b),
        })
        .collect())
}

#[cfg(feature = "baseline")]
#[allow(clippy::too_many_arguments)]
fn baseline(
    budget: Duration,
    leg: &GeneratedLeg,
    heel: &[f64; 2],
    q: &[f64; 6],
    qd: &[f64; NA],
    qdd: &[f64; NA],
    tau: &[f64; NA],
    tau4: &[f64; NA],
) -> Result<Vec<(&'static str, f64)>, ModelError> {
    use crate::model::numeric::{NumericDevice, NumericLeg};
    let nd = NumericDevice::new()?;
    let nl = NumericLeg::new(*leg.leg_parameters())?;
    let q4 = [q[0], q[1], q[2], q[3]];
    let near4 = [q4[0] + 0.02, q4[1] - 0.02, q4[2], q4[3]];
    let near = [q[0] + 0.02, q[1] - 0.02, q[2], q[3], q[4], q[5]];
    let qa = [q[0], q[1]];
    // The Newton baselines must land where the closed forms do.
    let check = newton_ik(&nl, heel, &near)?;
    if (check[0] - q[0]).abs() > 1e-9 || (check[1] - q[1]).abs() > 1e-9 {
        return Err(ModelError::Backend(
            "baseline IK did not reproduce the pose".into(),
        ));
    }
    Ok(vec![
        (
            "knee_5bar/inverse_dynamics",
            time(budget, || nd.inverse_dynamics(black_box(&q4), qd, qdd)),
        ),
        (
            "knee_5bar/forward_dynamics",
            time(budget, || nd.forward_dynamics(black_box(&q4), qd, tau4)),
        ),
        (
            "knee_5bar/foot_inverse_kinematics",
            time(budget, || newton_ik(&nd, black_box(heel), &near4)),
        ),
        (
            "knee_5bar/passive_coordinates",
            time(budget, || nd.passive_coordinates(black_box(&qa), &near4)),
        ),
        (
            "knee_5bar_leg/inverse_dynamics",
            time(budget, || nl.inverse_dynamics(black_box(q), qd, qdd)),
        ),
        (
            "knee_5bar_leg/forward_dynamics",
            time(budget, || nl.forward_dynamics(black_box(q), qd, tau)),
        ),
        (
            "knee_5bar_leg/constraint_forces",
            time(budget, || nl.constraint_forces(black_box(q), qd, qdd)),
        ),
        (
            "knee_5bar_leg/foot_inverse_kinematics",
            time(budget, || newton_ik(&nl, black_box(heel), &near)),
        ),
        (
            "knee_5bar_leg/passive_coordinates",
            time(budget, || nl.passive_coordinates(black_box(&qa), &near)),
        ),
    ])
}

#[cfg(not(feature = "baseline"))]
#[allow(clippy::too_many_arguments)]
fn baseline(
    _budget: Duration,
    _leg: &GeneratedLeg,
    _heel: &[f64; 2],
    _q: &[f64; 6],
    _qd: &[f64; NA],
    _qdd: &[f64; NA],
    _tau: &[f64; NA],
    _tau4: &[f64; NA],
) -> Result<Vec<(&'static str, f64)>, ModelError> {
    Ok(Vec::new())
}

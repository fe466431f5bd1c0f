//! One simulated therapy session end to end: the patient's routine planned, the plant started at
//! rest in the routine's first pose (springs preloaded with the holding torques), the control
//! loop run against the simulated devices until the trajectory is over (or a protective stop
//! has held the leg for a while), and everything recorded: plant samples at a fixed rate, the
//! event log, and the figures a therapist and a test look at (tracking errors, peak torques and
//! heel forces, range of motion reached, limit crossings).

// Joint-indexed arrays are walked in parallel (both actuators, or x and y): an index reads
// more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use model_kernel::ModelError as KernelError;
use serde::Serialize;
use thiserror::Error;

use crate::control::feedforward::feedforward;
use crate::control::io::DeviceIo;
use crate::control::{Controller, ControllerConfig, ControllerError, CycleReport, Mode};
use crate::knee_joint::KneeJoint;
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::plan::{EndReason, PlanError, SessionPlan, StopRule, at_rest, plan_session};
use crate::routine::{Exercise, RoutineError, TherapySettings};
use crate::safety::events::{Event, EventKind};
use crate::safety::hold::{HOLD_TOLERANCE_DEG, describe_drift, pose_distance};
use crate::safety::{SafetyLimits, within};
use crate::sea::SeaParameters;
use crate::setup::device_within_limits;
use crate::sim::devices::{SimActuator, SimDeflectionSensor, SimImu};
use crate::sim::plant::{Plant, PlantError, PlantState};
use crate::sim::{ScheduledFault, SimConfig, World};

/// What to simulate and how.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionSpec {
    pub settings: TherapySettings,
    pub sea: SeaParameters,
    pub sim: SimConfig,
    pub faults: Vec<ScheduledFault>,
    /// Time simulated after the trajectory's end, s.
    pub settle_s: f64,
    /// Time simulated after a protective stop came to rest, s.
    pub hold_after_stop_s: f64,
    /// Period of the recorded samples, s.
    pub record_period_s: f64,
    /// Stop the simulation here whatever happens, s.
    pub max_duration_s: Option<f64>,
    /// The controller's gains and filters (default: [`ControllerConfig::for_actuator`]).
    pub controller: Option<ControllerConfig>,
    /// The simulated springs' stiffness (N·m/rad) per joint when not `sea`'s: the plant's
    /// SEAs apart from the ones the controller computes with (a spring to identify).
    pub plant_spring_stiffness: Option<[f64; NA]>,
    /// Whether a patient is strapped in (default). Without one the model's leg angles only
    /// chart the foot ([`crate::model::no_patient::NoPatient`]), the plant has no knee and the
    /// patient's safety checks do not apply.
    pub patient_attached: bool,
    /// The path's joint speed (rad/s) and acceleration (rad/s²) limits instead of the therapy's
    /// (only without a patient: [`crate::identify::excitation`]).
    pub unloaded_path_limits: Option<[f64; 2]>,
}

impl SessionSpec {
    /// The simulated SEAs: `sea`, with the springs of `plant_spring_stiffness` when given
    /// (each finite and positive, else refused).
    pub fn plant_sea(&self) -> Result<[SeaParameters; NA], SessionError> {
        let mut sea = [self.sea; NA];
        if let Some(k) = self.plant_spring_stiffness {
            for i in 0..NA {
                if !(k[i].is_finite() && k[i] > 0.0) {
                    return Err(SessionError::Options(format!(
                        "simulated spring {} stiffness {} N·m/rad: must be finite and above 0",
                        i + 1,
                        k[i]
                    )));
                }
                sea[i].stiffness = k[i];
            }
        }
        Ok(sea)
    }

    pub fn new(settings: TherapySettings) -> Self {
        Self {
            settings,
            sea: SeaParameters::maxon_ec90_flat_with_100_to_1_gear(),
            sim: SimConfig::default(),
            faults: Vec::new(),
            settle_s: 1.0,
            hold_after_stop_s: 2.0,
            record_period_s: 0.01,
            max_duration_s: None,
            controller: None,
            plant_spring_stiffness: None,
            patient_attached: true,
            unloaded_path_limits: None,
        }
    }
}

/// One recorded sample: the plant's truth and what the controller did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Record {
    pub t: f64,
    /// Q1 Q2 Q3 Q4 ρ1 ρ2 of the plant.
    pub q: [f64; 6],
    pub qd: [f64; 6],
    /// The plant's forward dynamics at this state under `tau_link` (and the knee torque).
    pub qdd_a: [f64; NA],
    /// Spring (link-side) torques applied, N·m.
    pub tau_link: [f64; NA],
    /// Motor torques applied (gearbox output), N·m.
    pub tau_motor: [f64; NA],
    pub tau_demand: [f64; NA],
    pub foot: [f64; 2],
    /// The heel closure's force in the plant (foot on heel), N.
    pub heel_force: [f64; 2],
    /// The controller's estimate of it, N.
    pub heel_force_estimate: [f64; 2],
    pub knee_torque: f64,
    /// |estimated − expected| heel force: what reverse-on-load watches, N.
    pub load: f64,
    pub hip_flexion_deg: f64,
    pub knee_flexion_deg: f64,
    pub reference_q: [f64; NA],
    pub reference_patient_deg: Option<[f64; 2]>,
    pub mode: Mode,
    pub energy: f64,
    /// The motor encoders' readings (gearbox output, quantised), rad.
    pub motor_angle: [f64; NA],
    /// The spring deflection encoders' readings (quantised), rad.
    pub deflection: [f64; NA],
}

/// Figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionStats {
    /// max |q_ref − q| of Q1, Q2 while running, rad.
    pub max_tracking_error_rad: [f64; NA],
    pub rms_tracking_error_rad: [f64; NA],
    /// max |reference − plant| of hip and knee flexion while running, °.
    pub max_patient_error_deg: [f64; 2],
    pub peak_link_torque_nm: [f64; NA],
    pub peak_motor_torque_nm: [f64; NA],
    pub peak_heel_force_n: f64,
    pub peak_heel_force_estimate_n: f64,
    /// Hip and knee flexion reached by the plant [min, max], °.
    pub hip_range_deg: [f64; 2],
    pub knee_range_deg: [f64; 2],
    /// Samples in which the plant was outside the joint limits or the session's ROM limits.
    pub limit_crossings: usize,
    /// Motor torque commands that were not finite (never expected).
    pub non_finite_commands: usize,
    pub control_cycles: usize,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
}

/// How the session went, as `summary.json` and the exit status report it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    /// The routine ran to its end.
    Completed,
    /// A protective stop latched and the leg was held at rest (what a stop is for).
    StoppedHeld,
    /// The maximum time cut the running session short.
    Interrupted,
    /// The leg was not held, the record does not end at rest, or the simulation failed.
    Failed,
}

/// The hold after a latched stop, from the plant's truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldFigures {
    /// When the controller saw the leg at rest in the stop, s.
    pub rest_t: f64,
    /// Hip and knee flexion then and at the end of the record, °.
    pub rest_deg: [f64; 2],
    pub final_deg: [f64; 2],
    /// The largest move of hip or knee away from the pose the device holds, beyond where the
    /// leg was when it came to rest in the stop, °.
    pub max_drift_deg: f64,
    /// The heel's largest distance from its rest position, mm.
    pub heel_moved_mm: f64,
}

/// The session's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub status: SessionStatus,
    /// Why the run ended (None when the plant failed).
    pub ended: Option<EndReason>,
    /// What makes the session failed, one sentence each (empty otherwise).
    pub reasons: Vec<String>,
    pub hold: Option<HoldFigures>,
    /// The largest joint speed over the record's last [`crate::plan::REST_WINDOW_S`], rad/s
    /// (one sample can be an oscillation's turning point).
    pub final_speed_rad_s: f64,
}

impl Outcome {
    pub fn failed(&self) -> bool {
        self.status == SessionStatus::Failed
    }
}

/// A finished run.
#[derive(Debug, Clone, Serialize)]
pub struct SessionRun {
    pub records: Vec<Record>,
    pub events: Vec<Event>,
    pub stats: SessionStats,
    pub limits: SafetyLimits,
    pub final_mode: Mode,
    pub knee: KneeJoint,
    pub controller: ControllerConfig,
    /// The SEA parameters the controller computed with.
    pub sea: SeaParameters,
    /// The simulated springs' stiffness (N·m/rad), when not `sea`'s.
    pub plant_spring_stiffness: Option<[f64; NA]>,
    /// Set when the plant itself could not be advanced (the run ends there).
    pub plant_failure: Option<String>,
    pub outcome: Outcome,
}

/// Why a session could not be run.
#[derive(Debug, Error)]
pub enum SessionError {
    #[error("routine: {0}")]
    Routine(#[from] RoutineError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("simulation: {0}")]
    Plant(#[from] PlantError),
    #[error("{0}")]
    Options(String),
}

impl From<PlanError> for SessionError {
    fn from(e: PlanError) -> Self {
        match e {
            PlanError::Routine(e) => Self::Routine(e),
            PlanError::Model(e) => Self::Model(e),
            PlanError::Controller(e) => Self::Controller(e),
            PlanError::Options(e) => Self::Options(e),
        }
    }
}

/// The knee the plant's patient has in this exercise.
pub fn patient_knee(settings: &TherapySettings) -> KneeJoint {
    match settings.exercise {
        Exercise::StraightLegRaise => KneeJoint::locked(settings.slr_knee_flexion_deg.to_radians()),
        Exercise::HeelSlide => KneeJoint::relaxed(),
    }
}

/// The plant's resting pose near the routine's first pose `q`, and the spring torques holding
/// it: with a held knee, the knee carries its share of the leg's weight by bending from its
/// reference (ρ2 = ρ_ref − τ_k/K), which moves the heel a little along the hip–heel line (the
/// least heel motion that bends the knee that much); a few fixed-point steps find that pose.
fn resting_start<M: LegModel>(
    model: &M,
    knee: &KneeJoint,
    q: &[f64; 6],
) -> Result<([f64; 6], [f64; NA]), ModelError> {
    let zero = [0.0; NA];
    let mut pose = *q;
    let mut ff = feedforward(model, knee.behaviour, &pose, &zero, &zero)?;
    if knee.stiffness > 0.0 {
        let p = model.leg_parameters();
        let (t, s) = (p.thigh_length, p.shank_length);
        let hip = model.hip();
        let heel = model.foot_position(q);
        let ray = [heel[0] - hip[0], heel[1] - hip[1]];
        let length = ray[0].hypot(ray[1]);
        if length.is_nan() || length <= 0.0 {
            return Err(KernelError::Singular { measure: 0.0 }.into());
        }
        for _ in 0..6 {
            let rho2 = knee.reference - ff.knee_torque / knee.stiffness;
            let d = (t * t + s * s + 2.0 * t * s * rho2.cos()).sqrt();
            let target = [hip[0] + ray[0] * d / length, hip[1] + ray[1] * d / length];
            pose = model.foot_inverse_kinematics(&target, &model.working_modes())?;
            ff = feedforward(model, knee.behaviour, &pose, &zero, &zero)?;
        }
    }
    Ok((pose, ff.tau))
}

fn update_range(range: &mut [f64; 2], value: f64) {
    range[0] = range[0].min(value);
    range[1] = range[1].max(value);
}

/// A session set up and started, ready to be stepped by hand (tests drive faults and timing
/// through it; [`run_session`] steps it to the end).
pub struct Rig<M: LegModel, D: DeviceModel> {
    pub world: World<M>,
    pub controller: Controller<M, D>,
    pub io: DeviceIo<SimActuator, SimDeflectionSensor, SimImu>,
    pub limits: SafetyLimits,
    pub config: ControllerConfig,
    pub knee: KneeJoint,
    /// The trajectory's end plus the settling time, s.
    pub end_planned: f64,
}

impl<M: LegModel + Clone, D: DeviceModel> Rig<M, D> {
    /// Plans the routine, starts the plant at rest in its first pose (the springs carrying the
    /// holding torques) and starts the controller.
    pub fn new(model: M, device: D, spec: &SessionSpec) -> Result<Self, SessionError> {
        Self::with_plant(model.clone(), model, device, spec)
    }

    /// [`Rig::new`] with the simulated patient (`plant`) apart from the model the controller
    /// plans and computes with (`model`): a patient away from the table the controller assumes.
    pub fn with_plant(
        model: M,
        plant_model: M,
        device: D,
        spec: &SessionSpec,
    ) -> Result<Self, SessionError> {
        let knee = if spec.patient_attached {
            patient_knee(&spec.settings)
        } else {
            KneeJoint::none()
        };
        let SessionPlan {
            mut controller,
            start,
            limits,
            config,
            end_planned,
        } = plan_session(model, device, spec)?;
        let (q0, hold) = resting_start(&plant_model, &knee, &start.q)?;
        let plant_sea = spec.plant_sea()?;
        let state = PlantState {
            qa: [q0[0], q0[1]],
            qd_a: [0.0; NA],
            theta: std::array::from_fn(|i| q0[i] + hold[i] / plant_sea[i].stiffness),
            theta_dot: [0.0; NA],
        };
        let mut plant = Plant::new(plant_model, plant_sea, knee, state, q0)?;
        if !spec.patient_attached {
            plant = plant.without_patient();
        }
        let world = World::new(plant, spec.sim, spec.faults.clone());
        let mut io = world.io();
        // A refused start is recorded in the controller's events; the loop then holds nothing.
        let _ = controller.start(&mut io, world.time());
        Ok(Self {
            world,
            controller,
            io,
            limits,
            config,
            knee,
            end_planned,
        })
    }

    /// One control period: the plant advanced, then one controller cycle.
    pub fn step(&mut self) -> Result<CycleReport, PlantError> {
        self.world.advance()?;
        let t = self.world.time();
        Ok(self.controller.step(&mut self.io, t))
    }
}

/// Told what a session does while it runs, so that a store can write it as it happens. Each
/// call is made from the control loop: an observer must not block (the session store hands
/// everything to its own writer thread).
pub trait SessionObserver {
    /// Now and then: (simulated time, planned end), s.
    fn progress(&mut self, _t: f64, _end_planned: f64) {}
    /// Each recorded sample, with the session's figures so far.
    fn sample(&mut self, _record: &Record, _stats: &SessionStats) {}
    /// Events as they are logged, each once, in the order logged. The final list (merged and
    /// in time order) is [`SessionRun::events`].
    fn events(&mut self, _new: &[Event]) {}
}

/// An observer that only forwards progress (what [`run_session`] takes).
pub struct ProgressOnly<'a>(pub &'a mut dyn FnMut(f64, f64));

impl SessionObserver for ProgressOnly<'_> {
    fn progress(&mut self, t: f64, end_planned: f64) {
        (self.0)(t, end_planned);
    }
}

/// Runs one session of `spec` on the patient placed in `model` (`device`: the device model for
/// the heel force estimate). `progress` is told (simulated time, planned end) now and then.
pub fn run_session<M, D>(
    model: M,
    device: D,
    spec: &SessionSpec,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<SessionRun, SessionError>
where
    M: LegModel + Clone,
    D: DeviceModel,
{
    run_session_observed(model, device, spec, &mut ProgressOnly(progress))
}

/// [`run_session`], telling `observer` every sample and event as it happens.
pub fn run_session_observed<M, D>(
    model: M,
    device: D,
    spec: &SessionSpec,
    observer: &mut dyn SessionObserver,
) -> Result<SessionRun, SessionError>
where
    M: LegModel + Clone,
    D: DeviceModel,
{
    run_session_with_plant(model.clone(), model, device, spec, observer)
}

/// [`run_session_observed`] with the simulated patient's leg (`plant_model`) apart from the
/// model the controller uses (`model`): see [`Rig::with_plant`].
pub fn run_session_with_plant<M, D>(
    model: M,
    plant_model: M,
    device: D,
    spec: &SessionSpec,
    observer: &mut dyn SessionObserver,
) -> Result<SessionRun, SessionError>
where
    M: LegModel + Clone,
    D: DeviceModel,
{
    let wall = Instant::now();
    let rig = Rig::with_plant(model, plant_model, device, spec)?;
    let Rig {
        mut world,
        mut controller,
        mut io,
        limits,
        config,
        knee,
        end_planned,
    } = rig;
    let mut records = Vec::new();
    let mut next_record = 0.0;
    let mut stats = SessionStats {
        max_tracking_error_rad: [0.0; NA],
        rms_tracking_error_rad: [0.0; NA],
        max_patient_error_deg: [0.0; 2],
        peak_link_torque_nm: [0.0; NA],
        peak_motor_torque_nm: [0.0; NA],
        peak_heel_force_n: 0.0,
        peak_heel_force_estimate_n: 0.0,
        hip_range_deg: [f64::INFINITY, f64::NEG_INFINITY],
        knee_range_deg: [f64::INFINITY, f64::NEG_INFINITY],
        limit_crossings: 0,
        non_finite_commands: 0,
        control_cycles: 0,
        simulated_s: 0.0,
        wall_s: 0.0,
    };
    let mut square_error = [0.0; NA];
    let mut running_cycles = 0usize;
    let mut stop_rule = StopRule::new(spec, end_planned);
    let mut ended = None;
    let mut last_progress = 0.0;
    let mut plant_failure = None;
    // The session's own events (the plant's truth), merged with the controller's at the end.
    let mut session_events: Vec<Event> = Vec::new();
    // The plant's truth about the hold: the rest pose and heel when the controller saw the
    // leg at rest in its stop, and the largest drift since.
    let mut hold_truth: Option<(f64, [f64; 2], [f64; 2])> = None;
    let mut max_drift = 0.0f64;
    let mut heel_moved = 0.0f64;
    let mut last_patient = [f64::NAN; 2];
    let mut last_speed = 0.0f64;
    // (t, largest joint speed) over the last REST_WINDOW_S: what "at rest at the end" reads.
    let mut end_window: std::collections::VecDeque<(f64, f64)> = Default::default();
    // How many of the controller's events the observer has been told.
    let mut events_told = 0;
    loop {
        if let Err(e) = world.advance() {
            let cause = format!("the plant could not be advanced: {e}");
            session_events.push(Event {
                t: world.time(),
                kind: EventKind::SimulationFailure,
                cause: cause.clone(),
            });
            observer.events(&session_events[session_events.len() - 1..]);
            plant_failure = Some(e.to_string());
            break;
        }
        let t = world.time();
        let report = controller.step(&mut io, t);
        stats.control_cycles += 1;
        let logged = controller.events().events();
        if logged.len() > events_told {
            observer.events(&logged[events_told..]);
            events_told = logged.len();
        }
        if let Some(m) = report.motor_torque {
            for i in 0..NA {
                if !m[i].is_finite() {
                    stats.non_finite_commands += 1;
                }
                stats.peak_motor_torque_nm[i] = stats.peak_motor_torque_nm[i].max(m[i].abs());
            }
        }
        let sample = match world.sample() {
            Ok(s) => s,
            Err(e) => {
                session_events.push(Event {
                    t,
                    kind: EventKind::SimulationFailure,
                    cause: format!("the plant could not be sampled: {e}"),
                });
                observer.events(&session_events[session_events.len() - 1..]);
                plant_failure = Some(e.to_string());
                break;
            }
        };
        let hip = (std::f64::consts::PI - sample.q[4]).to_degrees();
        let knee_deg = sample.q[5].to_degrees();
        let patient = [std::f64::consts::PI - sample.q[4], sample.q[5]];
        last_patient = patient;
        let speed = sample.qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        end_window.push_back((t, speed));
        while end_window
            .front()
            .is_some_and(|&(t0, _)| t - t0 > crate::plan::REST_WINDOW_S)
        {
            end_window.pop_front();
        }
        // NaN is kept (max would drop it): a NaN speed is not at rest.
        last_speed = end_window.iter().fold(0.0f64, |m, &(_, v)| {
            if v.is_nan() || m.is_nan() {
                f64::NAN
            } else {
                m.max(v)
            }
        });
        if let Some(h) = controller.hold() {
            // The controller's criterion on the plant's truth: how much farther from the
            // held pose the leg gets than it was when the watch started.
            let (_, rest, heel) = *hold_truth.get_or_insert((h.since, patient, sample.foot));
            let from_held = |p: [f64; 2]| pose_distance(p, h.held);
            max_drift = max_drift.max(from_held(patient) - from_held(rest));
            heel_moved = heel_moved.max((sample.foot[0] - heel[0]).hypot(sample.foot[1] - heel[1]));
        }
        if report.mode == Mode::Running {
            running_cycles += 1;
            for i in 0..NA {
                let e = report.reference.q[i] - sample.q[i];
                stats.max_tracking_error_rad[i] = stats.max_tracking_error_rad[i].max(e.abs());
                square_error[i] += e * e;
            }
            if let Some(r) = report.reference_patient {
                let e = [
                    (r[0].to_degrees() - hip).abs(),
                    (r[1].to_degrees() - knee_deg).abs(),
                ];
                for k in 0..2 {
                    stats.max_patient_error_deg[k] = stats.max_patient_error_deg[k].max(e[k]);
                }
            }
        }
        for i in 0..NA {
            stats.peak_link_torque_nm[i] =
                stats.peak_link_torque_nm[i].max(sample.tau_link[i].abs());
        }
        stats.peak_heel_force_n = stats
            .peak_heel_force_n
            .max(sample.heel_force[0].hypot(sample.heel_force[1]));
        stats.peak_heel_force_estimate_n = stats
            .peak_heel_force_estimate_n
            .max(report.heel_force[0].hypot(report.heel_force[1]));
        update_range(&mut stats.hip_range_deg, hip);
        update_range(&mut stats.knee_range_deg, knee_deg);
        let outside_joints = !device_within_limits(&sample.q);
        let (h, k) = (limits.hip_rom, limits.knee_rom);
        let outside_rom = !(h[0]..=h[1]).contains(&(std::f64::consts::PI - sample.q[4]))
            || !(k[0]..=k[1]).contains(&sample.q[5]);
        if outside_joints || (limits.patient_attached && outside_rom) {
            stats.limit_crossings += 1;
        }
        if t + 1e-9 >= next_record {
            next_record += spec.record_period_s;
            let (motor_angle, deflection) = world.bus().readings();
            records.push(Record {
                t,
                q: sample.q,
                qd: sample.qd,
                qdd_a: sample.qdd_a,
                tau_link: sample.tau_link,
                tau_motor: sample.tau_motor,
                tau_demand: report.tau_demand,
                foot: sample.foot,
                heel_force: sample.heel_force,
                heel_force_estimate: report.heel_force,
                knee_torque: sample.knee_torque,
                load: report.load,
                hip_flexion_deg: hip,
                knee_flexion_deg: knee_deg,
                reference_q: report.reference.q,
                reference_patient_deg: report
                    .reference_patient
                    .map(|r| [r[0].to_degrees(), r[1].to_degrees()]),
                mode: report.mode,
                energy: sample.energy,
                motor_angle,
                deflection,
            });
            if let Some(r) = records.last() {
                observer.sample(r, &stats);
            }
        }
        if t - last_progress >= 0.5 {
            last_progress = t;
            observer.progress(t, end_planned);
        }
        if let Some(reason) = stop_rule.over(t, controller.mode(), at_rest(&sample.qd)) {
            ended = Some(reason);
            break;
        }
    }
    observer.progress(world.time(), end_planned);
    if running_cycles > 0 {
        for i in 0..NA {
            stats.rms_tracking_error_rad[i] = (square_error[i] / running_cycles as f64).sqrt();
        }
    }
    stats.simulated_s = world.time();
    stats.wall_s = wall.elapsed().as_secs_f64();

    // What happened, told plainly: the plant's truth decides.
    let mut reasons = Vec::new();
    if let Some(f) = &plant_failure {
        reasons.push(format!("the simulation failed: {f}"));
    }
    let hold = hold_truth.map(|(rest_t, rest, _)| HoldFigures {
        rest_t,
        rest_deg: rest.map(f64::to_degrees),
        final_deg: last_patient.map(f64::to_degrees),
        max_drift_deg: max_drift.to_degrees(),
        heel_moved_mm: heel_moved * 1e3,
    });
    if let (Some(h), Some((_, rest, _))) = (&hold, hold_truth)
        && !within(h.max_drift_deg, HOLD_TOLERANCE_DEG)
    {
        let cause = format!(
            "leg not held (plant): {}, heel moved {:.0} mm after the rest at {:.3} s \
             (tolerance {HOLD_TOLERANCE_DEG:.0}°)",
            describe_drift(rest, last_patient),
            h.heel_moved_mm,
            h.rest_t
        );
        reasons.push(cause.clone());
        session_events.push(Event {
            t: world.time(),
            kind: EventKind::LegNotHeld,
            cause,
        });
        observer.events(&session_events[session_events.len() - 1..]);
    }
    let mut events = controller.events().events().to_vec();
    if let Some(e) = events.iter().find(|e| e.kind == EventKind::LegNotHeld)
        && hold.is_none_or(|h| h.max_drift_deg <= HOLD_TOLERANCE_DEG)
    {
        reasons.push(format!("the controller reports: {}", e.cause));
    }
    let latched = controller.mode().latched();
    if latched && !at_rest(&[last_speed]) && plant_failure.is_none() {
        reasons.push(format!(
            "the record ends with the device still moving (up to {last_speed:.2} rad/s over its \
             last {:.2} s) after the stop",
            crate::plan::REST_WINDOW_S
        ));
    }
    if stats.non_finite_commands > 0 {
        reasons.push(format!(
            "{} non-finite motor torque commands",
            stats.non_finite_commands
        ));
    }
    let status = if !reasons.is_empty() {
        SessionStatus::Failed
    } else if latched {
        SessionStatus::StoppedHeld
    } else if ended == Some(EndReason::Completed) {
        SessionStatus::Completed
    } else {
        SessionStatus::Interrupted
    };
    events.extend(session_events);
    events.sort_by(|a, b| a.t.total_cmp(&b.t));
    let outcome = Outcome {
        status,
        ended,
        reasons,
        hold,
        final_speed_rad_s: last_speed,
    };
    Ok(SessionRun {
        records,
        events,
        stats,
        limits,
        final_mode: controller.mode(),
        knee,
        controller: config,
        sea: spec.sea,
        plant_spring_stiffness: spec.plant_spring_stiffness,
        plant_failure,
        outcome,
    })
}

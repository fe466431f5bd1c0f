//! One session plan and one stop rule for every way a session runs: the simulator
//! ([`crate::session`]), the hardware ([`crate::hardware::run`]) and the co-simulation
//! ([`crate::hardware::cosim`]).
//!
//! The plan ([`plan_session`]) turns a [`SessionSpec`] into the routine's trajectory, its start
//! pose, its safety limits and its controller, and refuses options without a meaning (a
//! maximum time that is not a finite positive number, a fault scheduled where the session will
//! never be). The stop rule ([`StopRule`]) says when a running session is over: the trajectory
//! done and settled, or — after a latched stop — the hold watched for its time *and* the
//! device at rest (so the record ends at rest, or says that it did not), or the maximum time.

use serde::Serialize;

use crate::control::{Controller, ControllerConfig, ControllerError, Mode};
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::patient::LegGeometry;
use crate::reference::{DeviceReference, device_reference};
use crate::routine::{RoutineError, Trajectory};
use crate::safety::SafetyLimits;
use crate::session::{SessionSpec, patient_knee};

/// The largest joint speed |q̇| (every coordinate) at which the device counts as at rest, rad/s.
pub const AT_REST_SPEED: f64 = 0.05;
/// How long after a latched stop's hold time the session waits for the device to come to rest
/// before it ends anyway (and says it did not), s.
pub const REST_TIMEOUT_S: f64 = 3.0;
/// How long the device must stay at rest for a latched stop to count as held at rest, s: one
/// sample at rest can be the turning point of an oscillation (a 3 Hz swing of ±1.3 rad/s is
/// below [`AT_REST_SPEED`] for about 1 ms of each half period).
pub const REST_WINDOW_S: f64 = 0.25;

/// Why a session could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("routine: {0}")]
    Routine(#[from] RoutineError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("{0}")]
    Options(String),
}

/// A session's controller, its start pose and its planned end (trajectory end + settling).
pub struct SessionPlan<M: LegModel, D: DeviceModel> {
    pub controller: Controller<M, D>,
    pub start: DeviceReference,
    pub limits: SafetyLimits,
    pub config: ControllerConfig,
    pub end_planned: f64,
}

/// Checks the options of `spec` against the session's planned end `end_planned` (s).
pub fn check_options(spec: &SessionSpec, end_planned: f64) -> Result<(), PlanError> {
    if let Some(max) = spec.max_duration_s
        && !(max.is_finite() && max > 0.0)
    {
        return Err(PlanError::Options(format!(
            "the maximum time {max} s must be a finite number of seconds above 0"
        )));
    }
    let end = spec
        .max_duration_s
        .map_or(end_planned, |max| max.min(end_planned));
    for f in &spec.faults {
        // A fault the session never reaches would let a fault test pass without a fault.
        if !(f.at_s.is_finite() && f.at_s >= 0.0 && f.at_s <= end) {
            return Err(PlanError::Options(format!(
                "fault {:?} at {} s is outside the session (0–{end:.1} s: planned end \
                 {end_planned:.1} s{}): it would never be injected",
                f.fault,
                f.at_s,
                match spec.max_duration_s {
                    Some(max) => format!(", maximum time {max} s"),
                    None => String::new(),
                }
            )));
        }
    }
    Ok(())
}

/// Plans the routine of `spec` for the patient in `model` and builds its controller.
pub fn plan_session<M: LegModel + Clone, D: DeviceModel>(
    model: M,
    device: D,
    spec: &SessionSpec,
) -> Result<SessionPlan<M, D>, PlanError> {
    let p = *model.leg_parameters();
    let leg = LegGeometry::new(p.thigh_length, p.shank_length)
        .map_err(|e| ModelError::Backend(e.to_string()))?;
    let trajectory = match spec.unloaded_path_limits {
        Some([speed, acceleration]) if !spec.patient_attached => {
            Trajectory::plan_unloaded(&spec.settings, &leg, speed, acceleration)?
        }
        Some(_) => {
            return Err(PlanError::Options(
                "path limits beyond the therapy's are for the device alone (no patient)".into(),
            ));
        }
        None => Trajectory::plan(&spec.settings, &leg)?,
    };
    let start = device_reference(&model, &trajectory.sample(trajectory.start_time())?)?;
    let end_planned = trajectory.end_time() + spec.settle_s;
    check_options(spec, end_planned)?;
    let period = spec.sim.control_period_s;
    let mut limits = SafetyLimits::for_session(&spec.settings, period);
    if !spec.patient_attached {
        limits = limits.without_patient();
    }
    let config = spec.controller.unwrap_or_else(|| {
        if spec.patient_attached {
            ControllerConfig::for_actuator(&spec.sea, period)
        } else {
            ControllerConfig::for_device_alone(&spec.sea, period)
        }
    });
    let knee = if spec.patient_attached {
        patient_knee(&spec.settings)
    } else {
        crate::knee_joint::KneeJoint::none()
    };
    let controller = Controller::new(
        model,
        device,
        [spec.sea; NA],
        config,
        limits,
        trajectory,
        knee.behaviour,
    )?;
    Ok(SessionPlan {
        controller,
        start,
        limits,
        config,
        end_planned,
    })
}

/// Why a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The trajectory and its settling time are over.
    Completed,
    /// A latched stop was held for its time with the device at rest.
    HeldAtRest,
    /// A latched stop was held for its time and the rest timeout, the device still moving.
    StillMoving,
    /// The maximum time was reached.
    MaxTime,
}

/// When a session is over.
#[derive(Debug, Clone)]
pub struct StopRule {
    end_planned: f64,
    hold_after_stop_s: f64,
    max_duration_s: Option<f64>,
    latched_since: Option<f64>,
    /// Since when the device has been at rest without a break, while latched.
    rest_since: Option<f64>,
}

impl StopRule {
    pub fn new(spec: &SessionSpec, end_planned: f64) -> Self {
        Self {
            end_planned,
            hold_after_stop_s: spec.hold_after_stop_s,
            max_duration_s: spec.max_duration_s,
            latched_since: None,
            rest_since: None,
        }
    }

    /// Whether the session is over at `t` with the controller in `mode`; `at_rest`: whether
    /// the device is at rest now (the simulator knows it, the hardware has its estimate).
    pub fn over(&mut self, t: f64, mode: Mode, at_rest: bool) -> Option<EndReason> {
        if self.max_duration_s.is_some_and(|max| t >= max) {
            return Some(EndReason::MaxTime);
        }
        if mode.latched() {
            let held = t - *self.latched_since.get_or_insert(t);
            let rested = if at_rest {
                t - *self.rest_since.get_or_insert(t)
            } else {
                self.rest_since = None;
                0.0
            };
            if held >= self.hold_after_stop_s {
                if rested >= REST_WINDOW_S && !matches!(mode, Mode::Stopping) {
                    return Some(EndReason::HeldAtRest);
                }
                if held >= self.hold_after_stop_s + REST_TIMEOUT_S {
                    return Some(EndReason::StillMoving);
                }
            }
            return None;
        }
        (t >= self.end_planned).then_some(EndReason::Completed)
    }
}

/// Whether every joint speed in `qd` is within [`AT_REST_SPEED`] (NaN is not at rest).
pub fn at_rest(qd: &[f64]) -> bool {
    qd.iter().all(|v| v.abs() <= AT_REST_SPEED)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::routine::TherapySettings;

    fn rule() -> StopRule {
        let mut spec = SessionSpec::new(TherapySettings::heel_slide(90.0));
        spec.hold_after_stop_s = 1.0;
        spec.max_duration_s = Some(100.0);
        StopRule::new(&spec, 50.0)
    }

    #[test]
    fn a_latched_stop_ends_only_at_rest_or_after_the_rest_timeout() {
        let mut r = rule();
        assert_eq!(r.over(10.0, Mode::Stopping, true), None);
        // The hold time is over but the device still moves: go on.
        assert_eq!(r.over(11.5, Mode::Stopped, false), None);
        // At rest for one sample is not at rest: a turning point of an oscillation looks so.
        assert_eq!(r.over(11.6, Mode::Stopped, true), None);
        assert_eq!(r.over(11.7, Mode::Stopped, false), None);
        assert_eq!(r.over(11.8, Mode::Stopped, true), None);
        assert_eq!(
            r.over(11.8 + 0.9 * REST_WINDOW_S, Mode::Stopped, true),
            None
        );
        assert_eq!(
            r.over(11.8 + REST_WINDOW_S, Mode::Stopped, true),
            Some(EndReason::HeldAtRest)
        );
        let mut r = rule();
        assert_eq!(r.over(10.0, Mode::DriveStopped, false), None);
        assert_eq!(
            r.over(11.0 + REST_TIMEOUT_S, Mode::DriveStopped, false),
            Some(EndReason::StillMoving)
        );
        // Still decelerating is not at rest, whatever the speed says.
        let mut r = rule();
        assert_eq!(r.over(10.0, Mode::Stopping, true), None);
        assert_eq!(r.over(12.0, Mode::Stopping, true), None);
    }

    #[test]
    fn a_running_session_ends_at_its_planned_end_or_its_maximum_time() {
        let mut r = rule();
        assert_eq!(r.over(49.9, Mode::Running, false), None);
        assert_eq!(
            r.over(50.0, Mode::Finished, false),
            Some(EndReason::Completed)
        );
        assert_eq!(
            r.over(100.0, Mode::Stopping, false),
            Some(EndReason::MaxTime)
        );
        assert!(at_rest(&[0.0, 0.05, -0.05]));
        assert!(!at_rest(&[0.0, f64::NAN]));
    }
}

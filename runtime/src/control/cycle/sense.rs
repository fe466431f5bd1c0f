//! The sense phase of a control cycle: the loop deadline, every sensor read through the driver
//! traits and checked (a motor encoder's implausible jump, each device's watchdog, a read that
//! fails), and the state estimate from the readings. Any violation found here latches the
//! protective stop before the reference is computed, so this cycle already follows the stop.

use crate::control::estimator::{Estimate, Readings};
use crate::control::io::DeviceIo;
use crate::control::{Controller, DEFLECTION_ENCODERS, MOTOR_ENCODERS, Mode};
use crate::drivers::hal::{Actuator, ActuatorState, LinkAngleSensor};
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::safety::Violation;
use crate::safety::cross_check::{
    BALANCE_BOUND_NM, IMU_DEVIATION_BOUND_DEG, IMU_DEVIATION_SAMPLES,
};
use crate::safety::events::EventKind;

/// The sources of this phase's own violations, per joint or IMU (see `Violation::source`).
const MOTOR_VALUES: [&str; NA] = ["drive Q1 values", "drive Q2 values"];
const DEFLECTION_VALUES: [&str; NA] = ["deflection Q1 values", "deflection Q2 values"];
const IMU_VALUES: [&str; NA] = ["IMU L3 values", "IMU L4 values"];
/// How long a reading must not have changed to be the stuck one when the torque balance
/// fails, s (in motion a motor encoder changes by several counts per cycle).
const STILL_S: f64 = 0.005;
const BALANCE_SOURCES: [&str; NA] = ["Q1 torque balance", "Q2 torque balance"];
const IMU_CROSS_SOURCES: [&str; NA] = ["IMU L3 cross-check", "IMU L4 cross-check"];

/// What the sensors gave this cycle.
#[derive(Debug, Clone, Copy)]
pub(in crate::control) struct Sensed {
    pub readings: Readings,
    /// Motor velocities (gearbox output), rad/s.
    pub theta_dot: [f64; NA],
    /// The drives' measured torques (None: a drive not read or not finite).
    pub measured_torque: Option<[f64; NA]>,
}

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// Reads and checks every sensor at `t` (the violations found wait in `self.violations`
    /// for [`Self::check_estimate`]).
    #[inline(always)]
    pub(in crate::control) fn read_sensors<A, S, I>(
        &mut self,
        io: &mut DeviceIo<A, S, I>,
        t: f64,
    ) -> Sensed
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        let period = self.config.period_s;
        let mut violations = std::mem::take(&mut self.violations);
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
        // The drives' measured torques, for the torque balance (None: a drive not read).
        let mut measured_torque = Some([0.0; NA]);
        for i in 0..NA {
            match io.actuators[i].read() {
                Ok(mut s) => {
                    // A non-finite value from a sensor is no measurement: a stop at once, and
                    // the reading replaced by the last good one (or, before any, by the
                    // estimate's link angle plus the spring's deflection).
                    let finite =
                        s.position.is_finite() && s.velocity.is_finite() && s.torque.is_finite();
                    if !finite {
                        violations.push(non_finite_drive(i, &s));
                        // With a last good reading the rejection below stands it in (and gives the
                        // encoder up after its timeout); before any, θ ≈ q̂_a + δ.
                        if self.last_theta[i].is_none() {
                            s.position = self.estimator.coordinates()[i] + self.last_deflection[i];
                            s.velocity = 0.0;
                        } else {
                            s.position = f64::NAN;
                        }
                        s.torque = f64::NAN;
                    }
                    match measured_torque.as_mut() {
                        Some(m) if s.torque.is_finite() => m[i] = s.torque,
                        _ => measured_torque = None,
                    }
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
                            // (A non-finite value has its own event above.)
                            if finite {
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
                            }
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
                            // How long the reading has not changed, for the torque balance to
                            // tell a stuck encoder.
                            match self.last_theta[i] {
                                Some((p, _)) if p == s.position => self.unchanged_theta[i] += 1,
                                _ => self.unchanged_theta[i] = 0,
                            }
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
                    measured_torque = None;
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
                Ok(s) if !s.angle.is_finite() => {
                    readings.deflection[i] = self.last_deflection[i];
                    self.unchanged_deflection[i] += 1;
                    violations.push(non_finite_deflection(i, s.angle));
                }
                Ok(s) => {
                    readings.deflection[i] = s.angle;
                    if s.angle == self.last_deflection[i] {
                        self.unchanged_deflection[i] += 1;
                    } else {
                        self.unchanged_deflection[i] = 0;
                    }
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
                Ok(s) if !s.angle.is_finite() => {
                    violations.push(non_finite_imu(i, s.angle));
                    if let Some(v) = self.watchdogs.imus[i].stale(t) {
                        violations.push(v);
                    }
                }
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

        self.violations = violations;
        Sensed {
            readings,
            theta_dot,
            measured_torque,
        }
    }

    /// The checks on this cycle's estimate (its loop solve, the cross-checks of sensors that may
    /// answer with a stuck value); every violation of the sense phase then latches the stop.
    /// (The estimate itself is made by the caller, so that it lives in the cycle's frame: no
    /// copy of it on the way.)
    #[inline(always)]
    pub(in crate::control) fn check_estimate<A, S, I>(
        &mut self,
        io: &mut DeviceIo<A, S, I>,
        t: f64,
        sensed: &Sensed,
        estimate: &Estimate,
        model_error: Option<ModelError>,
    ) where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        let period = self.config.period_s;
        let Sensed {
            readings,
            theta_dot,
            measured_torque,
        } = *sensed;
        let mut violations = std::mem::take(&mut self.violations);
        if let Some(e) = model_error {
            violations.push(Violation::new(
                EventKind::ModelError,
                "state estimate",
                format!("state estimate: {e}"),
            ));
        }

        // Cross-checks of sensors that may answer with a stuck value.
        let drives_act = matches!(
            self.mode,
            Mode::Running | Mode::Finished | Mode::Stopping | Mode::Stopped
        );
        match measured_torque {
            Some(torque) if drives_act => {
                let residual = self
                    .torque_balance
                    .observe(torque, theta_dot, readings.deflection);
                for i in 0..NA {
                    let Some(r) = residual[i] else { continue };
                    // Which one: a reading that has not changed for `STILL_S` while
                    // the balance says the motor accelerates is the stuck one.
                    let still = (STILL_S / period) as u32;
                    // A spring reading that does not change is suspected first: a motor at rest
                    // legitimately reads the same, while a stuck motor encoder in motion leaves
                    // the spring's reading changing.
                    let motor_stuck =
                        self.unchanged_theta[i] >= still && self.unchanged_deflection[i] < still;
                    let suspect = if self.unchanged_deflection[i] >= still {
                        "the spring encoder reads the same value"
                    } else if motor_stuck {
                        "the motor encoder reads the same value"
                    } else {
                        "one of them is wrong"
                    };
                    let v = torque_imbalance(i, r, suspect);
                    if motor_stuck {
                        // Without the motor angle the motor loop is blind: the drives hold
                        // on their own (quick stop, brakes).
                        self.record_violation(t, &v);
                        self.drive_stop(io, t, v.cause);
                    } else {
                        violations.push(v);
                    }
                }
            }
            _ => self.torque_balance.reset(),
        }
        if estimate.closed && self.mode != Mode::Idle {
            let new: [Option<f64>; NA] =
                std::array::from_fn(|i| readings.imu[i].map(|a| a - estimate.q[2 + i]));
            let deviation = self.imu_check.observe(new);
            for i in 0..NA {
                if let Some(d) = deviation[i] {
                    violations.push(imu_disagrees(i, estimate.q[2 + i], d));
                }
            }
        }
        for v in violations.drain(..) {
            self.protective_stop(t, v, Some(estimate));
        }
        self.violations = violations;
    }
}

// The violations this phase builds, out of the cycle's hot path (they format their causes).

#[cold]
#[inline(never)]
fn non_finite_drive(i: usize, s: &ActuatorState) -> Violation {
    Violation::new(
        EventKind::SensorFault,
        MOTOR_VALUES[i],
        format!(
            "drive Q{}: non-finite reading (position {}, velocity {}, torque {}): reading \
             rejected",
            i + 1,
            s.position,
            s.velocity,
            s.torque
        ),
    )
}

#[cold]
#[inline(never)]
fn non_finite_deflection(i: usize, angle: f64) -> Violation {
    Violation::new(
        EventKind::SensorFault,
        DEFLECTION_VALUES[i],
        format!(
            "deflection encoder Q{}: non-finite reading {angle}: the last held",
            i + 1
        ),
    )
}

#[cold]
#[inline(never)]
fn non_finite_imu(i: usize, angle: f64) -> Violation {
    Violation::new(
        EventKind::SensorFault,
        IMU_VALUES[i],
        format!("IMU L{}: non-finite angle {angle}: dropped", i + 3),
    )
}

#[cold]
#[inline(never)]
fn torque_imbalance(i: usize, residual: f64, suspect: &str) -> Violation {
    Violation::new(
        EventKind::Plausibility,
        BALANCE_SOURCES[i],
        format!(
            "Q{}: drive torque, motor encoder and spring encoder disagree by {residual:.1} N·m \
             (bound {BALANCE_BOUND_NM:.0} N·m): {suspect}",
            i + 1
        ),
    )
}

#[cold]
#[inline(never)]
fn imu_disagrees(i: usize, kinematic: f64, deviation: f64) -> Violation {
    Violation::new(
        EventKind::Plausibility,
        IMU_CROSS_SOURCES[i],
        format!(
            "IMU L{}: Q{} {:.1}° against {:.1}° from the encoders' kinematics (bound \
             {IMU_DEVIATION_BOUND_DEG:.0}° on {IMU_DEVIATION_SAMPLES} samples)",
            i + 3,
            i + 3,
            (kinematic + deviation).to_degrees(),
            kinematic.to_degrees()
        ),
    )
}

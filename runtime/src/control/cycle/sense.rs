//! The sense phase of a control cycle: the loop deadline, every sensor read through the driver
//! traits and checked (a motor encoder's implausible jump, each device's watchdog, a read that
//! fails), and the state estimate from the readings. Any violation found here latches the
//! protective stop before the reference is computed, so this cycle already follows the stop.

use crate::control::estimator::{Estimate, Readings};
use crate::control::io::DeviceIo;
use crate::control::{Controller, DEFLECTION_ENCODERS, MOTOR_ENCODERS};
use crate::drivers::hal::{Actuator, LinkAngleSensor};
use crate::model::{DeviceModel, LegModel, NA};
use crate::safety::Violation;
use crate::safety::events::EventKind;

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// Reads and checks every sensor at `t` and estimates the state; returns the estimate and
    /// the model's state at its configuration (None when the loops did not close).
    #[inline]
    pub(in crate::control) fn sense<A, S, I>(
        &mut self,
        io: &mut DeviceIo<A, S, I>,
        t: f64,
    ) -> (Estimate, Option<M::Kinematics>)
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
        self.violations = violations;
        (estimate, estimate_kin)
    }
}

//! The supervise phase of a control cycle: the supervisor's checks on the estimated state
//! (every violation recorded, the first latching the stop), the watch on a latched stop's hold,
//! reverse-on-load while running, and the mode's transitions (trajectory over, stop at rest).

use crate::control::estimator::Estimate;
use crate::control::{Controller, Mode};
use crate::model::{DeviceModel, LegModel, NA};
use crate::safety::events::EventKind;
use crate::safety::hold::{FOLLOW_TOLERANCE_DEG, HoldWatch, describe_drift, pose_distance};
use crate::safety::{SupervisorInputs, Violation, within};

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    #[inline(always)]
    pub(in crate::control) fn supervise(
        &mut self,
        t: f64,
        estimate: &Estimate,
        tau_demand: [f64; NA],
        load: f64,
    ) {
        let period = self.config.period_s;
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
                self.protective_stop(t, v, Some(estimate));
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
            // A leg that does not follow the stop (pushed by a spasm, or too heavy for the
            // drives) is locked where it is: the command phase quick-stops the drives onto
            // their motor and link-side brakes, which hold it rigidly (heel fixed, hip fixed).
            if matches!(self.mode, Mode::Stopping | Mode::Stopped)
                && estimate.closed
                && self.brake_request.is_none()
                && let Some(tg) = self.last_target.as_ref()
            {
                let reference = [std::f64::consts::PI - tg.q[4], tg.q[5]];
                let off = pose_distance(estimate.patient(), reference);
                if !within(off, FOLLOW_TOLERANCE_DEG.to_radians()) {
                    self.brake_request = Some(format!(
                        "the leg does not follow the stop: {} against the stop's reference, \
                         beyond {FOLLOW_TOLERANCE_DEG}°",
                        describe_drift(reference, estimate.patient())
                    ));
                }
            }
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
                            Some(estimate),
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
                            Some(estimate),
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
    }
}

//! The command phase of a control cycle: each SEA's inner loop turns the clamped link-torque
//! demand into a motor torque, which is sent to its drive. Never a non-finite torque to a motor
//! (the last command is held and the stop latched); a drive that refuses a command leaves
//! nothing to hold the leg with, so every drive is told to quick-stop.

use crate::control::estimator::Estimate;
use crate::control::io::DeviceIo;
use crate::control::{Controller, Inner, Mode};
use crate::drivers::hal::{Actuator, LinkAngleSensor};
use crate::model::{DeviceModel, LegModel, NA};
use crate::safety::Violation;
use crate::safety::events::EventKind;
use crate::safety::stop::JointState;
use crate::sea::{DeflectionDemand, SeaSensors, TorqueDemand};

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// Runs the inner loops and commands the drives; the motor torques sent, if any.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(in crate::control) fn command<A, S, I>(
        &mut self,
        io: &mut DeviceIo<A, S, I>,
        t: f64,
        estimate: &Estimate,
        joints: &JointState,
        tau_demand: [f64; NA],
        feed_rate: [f64; NA],
    ) -> Option<[f64; NA]>
    where
        A: Actuator,
        S: LinkAngleSensor,
        I: LinkAngleSensor,
    {
        let period = self.config.period_s;
        if let Some(cause) = self.brake_request.take() {
            self.drive_stop(io, t, cause);
        }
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
                    Some(estimate),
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
        motor_torque
    }
}

//! The SEA's deflection-referenced torque loop: a link torque demand τ_d becomes a spring
//! deflection to hold, τ_d / k, about the *reference* link angle, and the motor is position
//! controlled to θ_d = q_d + τ_d / k:
//!
//! τ_m = τ̂_s + D θ̇ + B (θ̈_d + 2ζω (θ̇_d − θ̇) + ω² (θ_d − θ)),   τ̂_s = k (θ̂ − q̂),
//!
//! so the motor obeys θ̈ − θ̈_d + 2ζω (θ̇ − θ̇_d) + ω² (θ − θ_d) = 0 whatever the link does (the
//! measured spring torque is fed forward), and the spring torque is k (θ − q) = τ_d + k (q_d − q).
//!
//! Why not the torque-feedback loop of [`super::controller`]: that loop makes the actuator a
//! torque source and so removes the spring's stiffness below its bandwidth, which is capped at
//! √(k/B) = 12 rad/s by the motor's reflected inertia. The device with a patient's leg pinned at
//! the heel is gravitationally unstable (the leg is an inverted arch: generalised-eigenvalue
//! poles of 9–20 rad/s along the heel slide), faster than such a loop can act. Referenced to the
//! desired link angle, the loop keeps the spring's k acting on the link instantaneously, with
//! the motor held stiffly behind it (ω = 250 rad/s, ζ = 0.8 on the motor side, which has no
//! resonance once τ̂_s is fed forward), and the outer feedback adds to it.
//!
//! Saturates at the drive limit; rejects non-finite input without changing anything.

use serde::Serialize;

use super::{SeaError, SeaParameters, SeaSensors, TorqueCommand, finite, time_step};

/// The motor position loop's design.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DeflectionLoopDesign {
    /// ω of the motor position loop, rad/s.
    pub bandwidth: f64,
    /// ζ of the motor position loop.
    pub damping_ratio: f64,
}

impl Default for DeflectionLoopDesign {
    fn default() -> Self {
        Self {
            bandwidth: 250.0,
            damping_ratio: 0.8,
        }
    }
}

/// What the outer loop asks for, link side.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct DeflectionDemand {
    /// Desired link torque, N·m.
    pub link_torque: f64,
    /// Its rate, N·m/s (0 if unknown).
    pub link_torque_rate: f64,
    /// The reference link angle, rate and acceleration (rad, rad/s, rad/s²).
    pub link_reference: f64,
    pub link_reference_rate: f64,
    pub link_reference_acceleration: f64,
}

/// A deflection-referenced torque loop for one actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeflectionController {
    stiffness: f64,
    inertia: f64,
    damping: f64,
    max_torque: f64,
    design: DeflectionLoopDesign,
}

impl DeflectionController {
    pub fn new(params: &SeaParameters, design: DeflectionLoopDesign) -> Result<Self, SeaError> {
        params.validate()?;
        let w = design.bandwidth;
        if !(w.is_finite() && w > 0.0) {
            return Err(SeaError::BandwidthOutOfRange {
                requested: w,
                limit: f64::INFINITY,
            });
        }
        let zeta = design.damping_ratio;
        if !(zeta.is_finite() && zeta > 0.0 && zeta <= 2.0) {
            return Err(SeaError::DampingRatioOutOfRange { value: zeta });
        }
        Ok(Self {
            stiffness: params.stiffness,
            inertia: params.reflected_inertia(),
            damping: params.damping,
            max_torque: params.max_torque,
            design,
        })
    }

    /// The motor angle the loop holds for a demand.
    pub fn motor_setpoint(&self, demand: &DeflectionDemand) -> f64 {
        demand.link_reference + demand.link_torque / self.stiffness
    }

    /// One step of length `dt` (s).
    pub fn step(
        &self,
        demand: DeflectionDemand,
        sensors: &SeaSensors,
        dt: f64,
    ) -> Result<TorqueCommand, SeaError> {
        let tau_d = finite("desired link torque", demand.link_torque)?;
        let tau_rate = finite("desired link torque rate", demand.link_torque_rate)?;
        let q_d = finite("link reference", demand.link_reference)?;
        let qd_d = finite("link reference rate", demand.link_reference_rate)?;
        let qdd_d = finite(
            "link reference acceleration",
            demand.link_reference_acceleration,
        )?;
        let theta = finite("motor angle", sensors.motor_angle)?;
        let theta_dot = finite("motor velocity", sensors.motor_velocity)?;
        let q = finite("link angle", sensors.link_angle)?;
        time_step(dt)?;
        let (w, z) = (self.design.bandwidth, self.design.damping_ratio);
        let k = self.stiffness;
        let setpoint = q_d + tau_d / k;
        let setpoint_rate = qd_d + tau_rate / k;
        let measured = k * (theta - q);
        let command = measured
            + self.damping * theta_dot
            + self.inertia
                * (qdd_d + 2.0 * z * w * (setpoint_rate - theta_dot) + w * w * (setpoint - theta));
        if !command.is_finite() {
            return Err(SeaError::NonFinite {
                what: "torque command",
                value: command,
            });
        }
        Ok(TorqueCommand {
            motor_torque: command.clamp(-self.max_torque, self.max_torque),
            measured_torque: measured,
            saturated: command.abs() > self.max_torque,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_the_deflection_that_carries_the_demand() {
        // Link held at q = 0.1: the motor settles at q + τ_d / k and the spring carries τ_d.
        let p = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
        let c = DeflectionController::new(&p, DeflectionLoopDesign::default()).unwrap();
        let (mut theta, mut omega) = (0.1, 0.0);
        let dt = 1e-4;
        let demand = DeflectionDemand {
            link_torque: 30.0,
            link_reference: 0.1,
            ..DeflectionDemand::default()
        };
        for _ in 0..20_000 {
            let s = SeaSensors {
                motor_angle: theta,
                motor_velocity: omega,
                link_angle: 0.1,
                link_velocity: 0.0,
            };
            let tau_m = c.step(demand, &s, dt).unwrap().motor_torque;
            let tau_s = p.stiffness * (theta - 0.1);
            let acc = (tau_m - p.damping * omega - tau_s) / p.reflected_inertia();
            omega += acc * dt;
            theta += omega * dt;
        }
        assert!((p.stiffness * (theta - 0.1) - 30.0).abs() < 1e-6);
        assert!(
            c.step(
                DeflectionDemand {
                    link_torque: f64::NAN,
                    ..demand
                },
                &SeaSensors::default(),
                dt
            )
            .is_err()
        );
    }
}

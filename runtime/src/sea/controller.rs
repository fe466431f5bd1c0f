//! The motor-side torque controller of one SEA: from a desired link torque to a motor torque.
//!
//! Law (link side of the gear, τ̂ = k(θ̂ − q̂), its rate k(θ̂̇ − q̂̇) from the velocity readings):
//!
//! τ_m = B q̈_d + D q̂̇ + w τ_d − K_p τ̂ + K_i ∫(τ_d − τ̂) dt − K_d dτ̂/dt
//!
//! The first two terms feed forward the link's motion: with the deflection δ = θ − q the motor
//! obeys B δ̈ + D δ̇ + k δ = τ_m − B q̈ − D q̇, so once they are removed the torque loop behaves as
//! with the link held. Then (B/k) τ̈ + (D/k + K_d) τ̇ + (1 + K_p) τ + K_i ∫τ = w τ_d + K_i ∫τ_d, and
//! the gains place the closed-loop poles at (s + ω)(s² + 2ζω s + ω²):
//! K_d = (B/k)(1 + 2ζ)ω − D/k, K_p = (B/k)(1 + 2ζ)ω² − 1, K_i = (B/k) ω³.
//! The reference weight w = K_i/ω = ω²/ω_n² puts the loop's zero on the real pole, so a demand
//! is followed as the plain second order ω²/(s² + 2ζωs + ω²) (no overshoot for ζ ≥ 1), while
//! disturbances (friction, model error) meet the full PID. The design requires ω ≤ ω_n = √(k/B):
//! the reference weight, the instantaneous share of a demand sent straight to the motor, is then
//! at most 1, and the loop does not try to outrun the spring–inertia resonance. For low ω, K_p
//! turns negative: the feedforward alone would be faster than asked.
//!
//! The output saturates at the drive's torque limit; the integrator is frozen while the output is
//! saturated in the direction the error pushes (conditional integration), so a demand the drive
//! cannot meet does not wind it up. `step` does not allocate and rejects non-finite input
//! without changing its state.

use serde::{Deserialize, Serialize};

use super::{SeaError, SeaParameters, finite, time_step};

/// What the torque loop should achieve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueLoopDesign {
    /// Closed-loop natural frequency ω, rad/s; 0 < ω ≤ √(k/B).
    pub natural_frequency: f64,
    /// Damping ratio ζ of the complex pole pair, 0 < ζ ≤ 2.
    pub damping_ratio: f64,
}

impl TorqueLoopDesign {
    /// ω = √(k/B), ζ = 1: the fastest loop the design allows, without overshoot.
    pub fn critically_damped_at_natural_frequency(params: &SeaParameters) -> Self {
        Self {
            natural_frequency: params.natural_frequency(),
            damping_ratio: 1.0,
        }
    }
}

/// The gains the design produced (see the module notes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueGains {
    /// Share of the demand fed straight through, w = ω²/ω_n².
    pub reference_weight: f64,
    /// On the measured spring torque.
    pub kp: f64,
    /// On the integral of the torque error, 1/s.
    pub ki: f64,
    /// On the measured spring torque rate, s.
    pub kd: f64,
}

/// The readings one step needs, link side of the gear (rad, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SeaSensors {
    /// Motor encoder angle divided by the gear ratio.
    pub motor_angle: f64,
    pub motor_velocity: f64,
    pub link_angle: f64,
    pub link_velocity: f64,
}

/// What the outer controller asks of the actuator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TorqueDemand {
    /// Desired spring (link) torque, N·m.
    pub link_torque: f64,
    /// The link's planned acceleration, rad/s² (0 if unknown), for the motion feedforward.
    pub link_acceleration: f64,
}

/// One step's output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueCommand {
    /// Motor torque on the link side, N·m, within ± the drive limit.
    pub motor_torque: f64,
    /// The spring torque measured this step, N·m.
    pub measured_torque: f64,
    /// The unsaturated command exceeded the drive limit.
    pub saturated: bool,
}

/// A torque loop with its integrator state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueController {
    stiffness: f64,
    inertia: f64,
    damping: f64,
    max_torque: f64,
    gains: TorqueGains,
    integral: f64,
}

impl TorqueController {
    pub fn new(params: &SeaParameters, design: TorqueLoopDesign) -> Result<Self, SeaError> {
        params.validate()?;
        let limit = params.natural_frequency();
        let w = design.natural_frequency;
        if !w.is_finite() || w <= 0.0 || w > limit * (1.0 + 1e-12) {
            return Err(SeaError::BandwidthOutOfRange {
                requested: w,
                limit,
            });
        }
        let zeta = design.damping_ratio;
        if !zeta.is_finite() || zeta <= 0.0 || zeta > 2.0 {
            return Err(SeaError::DampingRatioOutOfRange { value: zeta });
        }
        let (b, d, k) = (params.reflected_inertia(), params.damping, params.stiffness);
        let ratio = b / k;
        // A negative K_d would mean removing more damping than the drive train has; the loop
        // is then left with the physical damping (poles slightly more damped than designed).
        let kd = (ratio * (1.0 + 2.0 * zeta) * w - d / k).max(0.0);
        let gains = TorqueGains {
            reference_weight: ratio * w * w,
            kp: ratio * (1.0 + 2.0 * zeta) * w * w - 1.0,
            ki: ratio * w * w * w,
            kd,
        };
        Ok(Self {
            stiffness: k,
            inertia: b,
            damping: d,
            max_torque: params.max_torque,
            gains,
            integral: 0.0,
        })
    }

    pub fn gains(&self) -> TorqueGains {
        self.gains
    }

    /// Clears the integrator (after a stop, before re-enabling the drive).
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// Presets the integrator so that holding the spring torque `torque` with the motor at rest
    /// and the demand equal to it is an equilibrium of the loop: a bumpless start on a spring
    /// that already carries a load. From τ_m = w τ_d − K_p τ̂ + K_i I with τ_m = τ̂ = τ_d = τ:
    /// I = τ (1 − w + K_p) / K_i.
    pub fn preset_for_hold(&mut self, torque: f64) {
        let g = self.gains;
        if torque.is_finite() && g.ki > 0.0 {
            let integral = torque * (1.0 - g.reference_weight + g.kp) / g.ki;
            if integral.is_finite() {
                self.integral = integral;
            }
        }
    }

    /// One control step of length `dt` (s).
    pub fn step(
        &mut self,
        demand: TorqueDemand,
        sensors: &SeaSensors,
        dt: f64,
    ) -> Result<TorqueCommand, SeaError> {
        let tau_d = finite("desired link torque", demand.link_torque)?;
        let qdd = finite("link acceleration demand", demand.link_acceleration)?;
        let theta = finite("motor angle", sensors.motor_angle)?;
        let theta_dot = finite("motor velocity", sensors.motor_velocity)?;
        let q = finite("link angle", sensors.link_angle)?;
        let q_dot = finite("link velocity", sensors.link_velocity)?;
        let dt = time_step(dt)?;

        let g = self.gains;
        let measured = self.stiffness * (theta - q);
        let rate = self.stiffness * (theta_dot - q_dot);
        let error = tau_d - measured;
        let without_integral =
            self.inertia * qdd + self.damping * q_dot + g.reference_weight * tau_d
                - g.kp * measured
                - g.kd * rate;
        // Every input is finite, but their combination may still overflow.
        let candidate = self.integral + error * dt;
        let mut command = without_integral + g.ki * candidate;
        if !command.is_finite() {
            return Err(SeaError::NonFinite {
                what: "torque command",
                value: command,
            });
        }
        let saturated = command.abs() > self.max_torque;
        let winding_up = saturated && (g.ki * error) * command > 0.0;
        if winding_up {
            command = without_integral + g.ki * self.integral;
        } else {
            self.integral = candidate;
        }
        Ok(TorqueCommand {
            motor_torque: command.clamp(-self.max_torque, self.max_torque),
            measured_torque: measured,
            saturated,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gains_place_the_designed_poles() {
        let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
        let design = TorqueLoopDesign::critically_damped_at_natural_frequency(&params);
        let c = TorqueController::new(&params, design).unwrap();
        let g = c.gains();
        // With ω = ω_n and ζ = 1: w = 1, K_p = 2, K_i = ω_n.
        assert!((g.reference_weight - 1.0).abs() < 1e-12);
        assert!((g.kp - 2.0).abs() < 1e-12);
        assert!((g.ki - params.natural_frequency()).abs() < 1e-9);
        // Characteristic polynomial coefficients against (s + ω)³ scaled by B/k.
        let (b, k, d, w) = (
            params.reflected_inertia(),
            params.stiffness,
            params.damping,
            params.natural_frequency(),
        );
        assert!(((d / k + g.kd) - b / k * 3.0 * w).abs() < 1e-12);
    }

    #[test]
    fn bandwidth_above_the_resonance_is_refused() {
        let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
        let design = TorqueLoopDesign {
            natural_frequency: params.natural_frequency() * 1.01,
            damping_ratio: 1.0,
        };
        assert!(matches!(
            TorqueController::new(&params, design),
            Err(SeaError::BandwidthOutOfRange { .. })
        ));
    }
}

//! The series elastic actuator (SEA) that drives each actuated joint: its physical parameters,
//! a simulation model, and the motor-side torque controller.
//!
//! Model (all angles and torques on the link side of the gear):
//! - motor: B θ̈ + D θ̇ + τ_s = τ_m, with B = N² J_m (rotor and gear input inertia reflected
//!   through the ratio N) and τ_m = N k_t i (ideal gear: losses are left to the damping D);
//! - spring: τ_s = k (θ − q), θ the motor angle after the gear, q the link angle;
//! - sensing: τ̂ = k (θ̂ − q̂), θ̂ = motor encoder angle / N, q̂ from the link encoder.
//!
//! With the link held, the spring and the reflected inertia resonate at ω_n = √(k/B); the
//! torque loop is designed for a closed-loop natural frequency at or below it ([`controller`]).

pub mod controller;
pub mod deflection;
pub mod plant;

pub use controller::{
    SeaSensors, TorqueCommand, TorqueController, TorqueDemand, TorqueGains, TorqueLoopDesign,
};
pub use deflection::{DeflectionController, DeflectionDemand, DeflectionLoopDesign};
pub use plant::{LinkMotion, SeaPlant, SeaState};

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why an SEA computation was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SeaError {
    #[error("{what} must be a finite number, got {value}")]
    NonFinite { what: &'static str, value: f64 },
    #[error("SEA parameter {name} = {value} is invalid: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error(
        "torque loop natural frequency {requested} rad/s must be positive and at most the \
         spring–inertia frequency √(k/B) = {limit} rad/s"
    )]
    BandwidthOutOfRange { requested: f64, limit: f64 },
    #[error("torque loop damping ratio {value} must lie in (0, 2]")]
    DampingRatioOutOfRange { value: f64 },
    #[error("time step {dt} s must be positive and at most {max} s")]
    InvalidTimeStep { dt: f64, max: f64 },
}

/// The longest step the controller and the plant accept, s.
pub const MAX_TIME_STEP_S: f64 = 0.01;

/// Physical parameters of one actuator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeaParameters {
    /// Gear ratio N (motor turns per link turn).
    pub gear_ratio: f64,
    /// Motor torque constant k_t, N·m/A.
    pub torque_constant: f64,
    /// Rotor plus gear-input inertia on the motor shaft, kg·m².
    pub motor_inertia: f64,
    /// Viscous damping D on the link side (motor and gear losses), N·m·s/rad.
    pub damping: f64,
    /// Spring stiffness k, N·m/rad.
    pub stiffness: f64,
    /// The drive's torque limit on the link side, N·m (mirrored in EPOS4 0x6072).
    pub max_torque: f64,
    /// Motor rated torque on the motor shaft, N·m (EPOS4 0x6076; per-mille commands refer to it).
    pub rated_motor_torque: f64,
}

impl SeaParameters {
    /// A plausible actuator for this device; every number is a stated assumption to be
    /// replaced by the chosen parts' datasheets:
    /// - motor: maxon EC 90 flat, Ø90 mm, brushless, 260 W, 48 V class: k_t = 0.231 N·m/A,
    ///   rotor inertia 5060 g·cm², nominal torque ≈ 0.964 N·m (catalogue values as quoted by
    ///   third-party projects; check against the maxon data sheet of the part ordered);
    /// - gear: 100:1 (strain-wave or three-stage planetary of the 80 mm class), input inertia
    ///   taken as 0.4 kg·cm² (estimate), losses folded into D;
    /// - D = 2.0 N·m·s/rad on the link side (estimate: motor no-load losses ≈ 2·10⁻⁴ N·m·s/rad
    ///   times N², plus gear friction);
    /// - spring: k = 800 N·m/rad, stiff as in the paper's tests (50 N·m deflects it 3.6°; a 17-bit
    ///   link encoder then resolves 0.04 N·m);
    /// - drive limit 120 N·m on the link (i = 5.2 A, 1.25 × rated), the continuous rating of a
    ///   gear of that class.
    ///
    /// Then B = 5.46 kg·m² and √(k/B) = 12.1 rad/s (1.9 Hz), well above therapy motion
    /// (≈ 0.05 Hz).
    pub fn maxon_ec90_flat_with_100_to_1_gear() -> Self {
        Self {
            gear_ratio: 100.0,
            torque_constant: 0.231,
            motor_inertia: 5.06e-4 + 0.4e-4,
            damping: 2.0,
            stiffness: 800.0,
            max_torque: 120.0,
            rated_motor_torque: 0.964,
        }
    }

    /// Checks every parameter is finite and positive (damping may be zero).
    pub fn validate(&self) -> Result<(), SeaError> {
        let positive = [
            ("gear_ratio", self.gear_ratio),
            ("torque_constant", self.torque_constant),
            ("motor_inertia", self.motor_inertia),
            ("stiffness", self.stiffness),
            ("max_torque", self.max_torque),
            ("rated_motor_torque", self.rated_motor_torque),
        ];
        for (name, value) in positive {
            if !value.is_finite() || value <= 0.0 {
                return Err(SeaError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        if !self.damping.is_finite() || self.damping < 0.0 {
            return Err(SeaError::InvalidParameter {
                name: "damping",
                value: self.damping,
                reason: "must be finite and non-negative",
            });
        }
        Ok(())
    }

    /// B = N² J_m, kg·m² on the link side.
    pub fn reflected_inertia(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.motor_inertia
    }

    /// √(k/B), rad/s: the locked-link resonance and the torque loop's frequency ceiling.
    pub fn natural_frequency(&self) -> f64 {
        (self.stiffness / self.reflected_inertia()).sqrt()
    }

    /// τ_s = k (θ − q).
    pub fn spring_torque(&self, motor_angle: f64, link_angle: f64) -> f64 {
        self.stiffness * (motor_angle - link_angle)
    }

    /// The motor angle on the link side of the gear from the motor shaft angle (rad).
    pub fn link_side_motor_angle(&self, motor_shaft_angle: f64) -> f64 {
        motor_shaft_angle / self.gear_ratio
    }

    /// Motor current (A) for a link-side motor torque τ_m = N k_t i.
    pub fn current_for_torque(&self, motor_torque: f64) -> f64 {
        motor_torque / (self.gear_ratio * self.torque_constant)
    }

    /// Link-side motor torque (N·m) produced by a motor current (A).
    pub fn torque_for_current(&self, current: f64) -> f64 {
        self.gear_ratio * self.torque_constant * current
    }

    /// The link-side motor torque as a CiA 402 target torque (0x6071): per mille of the rated
    /// motor torque, on the motor shaft, rounded and clamped to the INT16 range.
    pub fn torque_per_mille(&self, motor_torque: f64) -> Result<i16, SeaError> {
        if !motor_torque.is_finite() {
            return Err(SeaError::NonFinite {
                what: "motor torque",
                value: motor_torque,
            });
        }
        let per_mille = (motor_torque / self.gear_ratio / self.rated_motor_torque * 1000.0).round();
        Ok(per_mille.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16)
    }
}

pub(crate) fn finite(what: &'static str, value: f64) -> Result<f64, SeaError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SeaError::NonFinite { what, value })
    }
}

pub(crate) fn time_step(dt: f64) -> Result<f64, SeaError> {
    if dt.is_finite() && dt > 0.0 && dt <= MAX_TIME_STEP_S {
        Ok(dt)
    } else {
        Err(SeaError::InvalidTimeStep {
            dt,
            max: MAX_TIME_STEP_S,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_actuator_figures() {
        let p = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
        p.validate().unwrap();
        assert!((p.reflected_inertia() - 5.46).abs() < 1e-9);
        assert!((p.natural_frequency() - 12.104).abs() < 1e-3);
        assert!((p.current_for_torque(p.max_torque) - 5.195).abs() < 1e-3);
        assert_eq!(p.torque_per_mille(96.4).unwrap(), 1000);
        assert_eq!(p.torque_per_mille(-1e9).unwrap(), i16::MIN);
        assert!(p.torque_per_mille(f64::NAN).is_err());
    }

    #[test]
    fn invalid_parameters_are_named() {
        let p = SeaParameters {
            stiffness: -1.0,
            ..SeaParameters::maxon_ec90_flat_with_100_to_1_gear()
        };
        assert!(p.validate().unwrap_err().to_string().contains("stiffness"));
    }
}

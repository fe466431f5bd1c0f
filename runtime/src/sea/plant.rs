//! The SEA's motor side as a simulated plant: B θ̈ + D θ̇ + k (θ − q) = τ_m, integrated with
//! RK4 for a given link motion (the link is driven by the mechanism, not by this model).

use serde::{Deserialize, Serialize};

use super::{SeaError, SeaParameters, finite, time_step};

/// Motor angle and velocity on the link side of the gear (rad, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SeaState {
    pub motor_angle: f64,
    pub motor_velocity: f64,
}

/// The link's motion over a step: angle, velocity, acceleration (rad, rad/s, rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LinkMotion {
    pub angle: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

impl LinkMotion {
    fn check(&self) -> Result<(), SeaError> {
        finite("link angle", self.angle)?;
        finite("link velocity", self.velocity)?;
        finite("link acceleration", self.acceleration)?;
        Ok(())
    }
}

/// The motor side of one actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeaPlant {
    params: SeaParameters,
    inertia: f64,
    state: SeaState,
}

impl SeaPlant {
    pub fn new(params: SeaParameters, initial: SeaState) -> Result<Self, SeaError> {
        params.validate()?;
        finite("motor angle", initial.motor_angle)?;
        finite("motor velocity", initial.motor_velocity)?;
        Ok(Self {
            params,
            inertia: params.reflected_inertia(),
            state: initial,
        })
    }

    pub fn state(&self) -> SeaState {
        self.state
    }

    pub fn params(&self) -> &SeaParameters {
        &self.params
    }

    /// τ_s = k (θ − q) for the current motor angle.
    pub fn spring_torque(&self, link_angle: f64) -> f64 {
        self.params
            .spring_torque(self.state.motor_angle, link_angle)
    }

    /// Advances by `dt` with motor torque `motor_torque` (link side, held over the step) while
    /// the link moves as `link` describes at the step's start (constant acceleration).
    pub fn step(
        &mut self,
        motor_torque: f64,
        link: LinkMotion,
        dt: f64,
    ) -> Result<SeaState, SeaError> {
        let tau = finite("motor torque", motor_torque)?;
        link.check()?;
        let dt = time_step(dt)?;
        let (b, d, k) = (self.inertia, self.params.damping, self.params.stiffness);
        let q = |s: f64| link.angle + link.velocity * s + 0.5 * link.acceleration * s * s;
        let f =
            |s: f64, theta: f64, omega: f64| (omega, (tau - d * omega - k * (theta - q(s))) / b);
        let (t0, w0) = (self.state.motor_angle, self.state.motor_velocity);
        let (k1t, k1w) = f(0.0, t0, w0);
        let (k2t, k2w) = f(0.5 * dt, t0 + 0.5 * dt * k1t, w0 + 0.5 * dt * k1w);
        let (k3t, k3w) = f(0.5 * dt, t0 + 0.5 * dt * k2t, w0 + 0.5 * dt * k2w);
        let (k4t, k4w) = f(dt, t0 + dt * k3t, w0 + dt * k3w);
        self.state = SeaState {
            motor_angle: t0 + dt / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t),
            motor_velocity: w0 + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
        };
        Ok(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_torque_settles_at_the_spring_deflection() {
        // Extra damping so that the lightly damped resonance dies out within the test.
        let params = SeaParameters {
            damping: 50.0,
            ..SeaParameters::maxon_ec90_flat_with_100_to_1_gear()
        };
        let mut plant = SeaPlant::new(params, SeaState::default()).unwrap();
        for _ in 0..10_000 {
            plant.step(40.0, LinkMotion::default(), 1e-3).unwrap();
        }
        assert!((plant.spring_torque(0.0) - 40.0).abs() < 1e-6);
    }

    #[test]
    fn non_finite_inputs_leave_the_state_alone() {
        let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
        let mut plant = SeaPlant::new(params, SeaState::default()).unwrap();
        assert!(plant.step(f64::NAN, LinkMotion::default(), 1e-3).is_err());
        let bad_link = LinkMotion {
            velocity: f64::INFINITY,
            ..LinkMotion::default()
        };
        assert!(plant.step(1.0, bad_link, 1e-3).is_err());
        assert!(plant.step(1.0, LinkMotion::default(), 0.0).is_err());
        assert_eq!(plant.state(), SeaState::default());
    }
}

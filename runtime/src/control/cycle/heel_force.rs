//! The heel-force phase of a control cycle: the force between device and heel estimated from
//! the measured spring torques through the device model alone, F̂ = J⁻ᵀ (τ̂_s − τ_device(q̂,
//! q̂̇, q̈_d)) (the `heel` closure's constraint force when the model holds), low-passed; and the
//! load, its difference from the force the reference motion should produce.

use crate::control::Controller;
use crate::control::estimator::Estimate;
use crate::control::feedforward::Feedforward;
use crate::model::linalg::solve2_transposed;
use crate::model::{Configuration, DeviceModel, LegModel};
use crate::safety::stop::JointState;

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// Updates the heel-force estimate; returns the load |F̂ − F_expected|, N.
    #[inline(always)]
    pub(in crate::control) fn estimate_heel_force(
        &mut self,
        estimate: &Estimate,
        estimate_kin: Option<&M::Kinematics>,
        joints: &JointState,
        ff_now: Option<&Feedforward>,
    ) -> f64 {
        let alpha = self.factors.heel_force;
        let qdev = [estimate.q[0], estimate.q[1], estimate.q[2], estimate.q[3]];
        // The device's coordinates are the first four of the estimate's: their sines and
        // cosines are already known.
        let device_kin = match estimate_kin.and_then(|k| k.sin_cos()) {
            Some((sin, cos)) => self.device.kinematics_from(
                &qdev,
                &[sin[0], sin[1], sin[2], sin[3]],
                &[cos[0], cos[1], cos[2], cos[3]],
            ),
            None => self.device.kinematics(&qdev),
        };
        if let Ok(f) = device_kin.and_then(|kin| {
            let tau_dev = self
                .device
                .inverse_dynamics_at(&kin, &estimate.qd_a, &joints.qdd)?;
            let j = self.device.foot_jacobian_at(&kin)?;
            let diff = [
                estimate.spring_torque[0] - tau_dev[0],
                estimate.spring_torque[1] - tau_dev[1],
            ];
            solve2_transposed(&j, &diff)
        }) {
            if self.heel_force_started {
                for k in 0..2 {
                    self.heel_force[k] += alpha * (f[k] - self.heel_force[k]);
                }
            } else {
                self.heel_force = f;
                self.heel_force_started = true;
            }
        }
        let expected = ff_now.map(|f| f.heel_force).unwrap_or(self.heel_force);
        (self.heel_force[0] - expected[0]).hypot(self.heel_force[1] - expected[1])
    }
}

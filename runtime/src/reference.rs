//! From a routine sample in the patient's joints to the device's reference: the heel's position,
//! velocity and acceleration from the leg dyad (hip fixed, thigh at ρ1, shank at ρ1 + ρ2), the
//! device's coordinates from the generated IK at the heel (each chain in its working mode), and
//! q̇_a = J⁻¹ ḣ, q̈_a = J⁻¹ (ḧ − J̇ q̇_a) with the foot Jacobian of the closed chain.

use serde::Serialize;

use crate::model::linalg::Factored2;
use crate::model::{LegModel, ModelError, NA, RHO1, RHO2};
use crate::routine::{Phase, TrajectorySample};

/// The device state a routine sample asks for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DeviceReference {
    pub time_s: f64,
    /// Q1 Q2 Q3 Q4 ρ1 ρ2.
    pub q: [f64; 6],
    pub qd_a: [f64; NA],
    pub qdd_a: [f64; NA],
    /// Heel (= foot) position, m.
    pub heel: [f64; 2],
    /// Hip flexion φ_h and knee flexion κ, rad.
    pub patient: [f64; 2],
    pub phase: Phase,
}

/// The heel's position, velocity and acceleration for leg angles ρ (with rates) and a hip.
pub fn heel_motion(
    hip: [f64; 2],
    thigh: f64,
    shank: f64,
    rho: [f64; 2],
    rho_dot: [f64; 2],
    rho_ddot: [f64; 2],
) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let (s1, c1) = rho[0].sin_cos();
    let (s12, c12) = (rho[0] + rho[1]).sin_cos();
    let w1 = rho_dot[0];
    let w12 = rho_dot[0] + rho_dot[1];
    let a1 = rho_ddot[0];
    let a12 = rho_ddot[0] + rho_ddot[1];
    let position = [
        hip[0] + thigh * c1 + shank * c12,
        hip[1] + thigh * s1 + shank * s12,
    ];
    let velocity = [
        -thigh * s1 * w1 - shank * s12 * w12,
        thigh * c1 * w1 + shank * c12 * w12,
    ];
    let acceleration = [
        thigh * (-s1 * a1 - c1 * w1 * w1) + shank * (-s12 * a12 - c12 * w12 * w12),
        thigh * (c1 * a1 - s1 * w1 * w1) + shank * (c12 * a12 - s12 * w12 * w12),
    ];
    (position, velocity, acceleration)
}

/// The device reference for one routine sample.
pub fn device_reference<M: LegModel>(
    model: &M,
    sample: &TrajectorySample,
) -> Result<DeviceReference, ModelError> {
    Ok(device_reference_at(model, sample)?.0)
}

/// [`device_reference`] with the model's state at the reference configuration
/// ([`kinematics`](crate::model::Mechanism::kinematics)): J and J̇ q̇_a read it, and so can every
/// later call at the same configuration (the feedforward, the reduced inertia).
#[inline]
pub fn device_reference_at<M: LegModel>(
    model: &M,
    sample: &TrajectorySample,
) -> Result<(DeviceReference, M::Kinematics), ModelError> {
    let p = model.leg_parameters();
    let leg = sample.leg;
    let (heel, heel_velocity, heel_acceleration) = heel_motion(
        model.hip(),
        p.thigh_length,
        p.shank_length,
        leg.position,
        leg.velocity,
        leg.acceleration,
    );
    let q = model.foot_inverse_kinematics(&heel, &model.working_modes())?;
    // The IK's leg angles are the routine's own: anything else means a wrong working mode.
    let mismatch = (q[RHO1] - leg.position[0])
        .abs()
        .max((q[RHO2] - leg.position[1]).abs());
    if mismatch > 1e-6 {
        return Err(ModelError::Backend(format!(
            "IK leg angles differ from the routine's by {mismatch:e} rad"
        )));
    }
    let kin = model.kinematics(&q)?;
    let j = Factored2::new(&model.foot_jacobian_at(&kin)?)?;
    let qd_a = j.solve(&heel_velocity)?;
    let bias = model.foot_jdot_qd_at(&kin, &qd_a)?;
    let qdd_a = j.solve(&[
        heel_acceleration[0] - bias[0],
        heel_acceleration[1] - bias[1],
    ])?;
    let reference = DeviceReference {
        time_s: sample.time_s,
        q,
        qd_a,
        qdd_a,
        heel,
        patient: sample.patient.position,
        phase: sample.phase,
    };
    Ok((reference, kin))
}

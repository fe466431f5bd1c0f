//! The patient's knee as a joint that can carry a torque, and how the controller expects the
//! load to be shared between the knee and the device.
//!
//! The generated leg model has a free (frictionless) knee. With the heel pinned to the foot
//! plate and the hip fixed, the leg is then a three-hinge arch: the gravity moment at the knee
//! can only be carried by a force along the hip–heel line, which grows as 1/sin κ. For a
//! straight-leg raise ("knee locked", κ ≈ 5°) that is ≈ 530 N on the heel and over 400 N·m at
//! the actuators for the default patient: far beyond the drives. In the exercise the patient
//! keeps the knee extended with the quadriceps, so the plant adds the knee torque
//! τ_k = −K (ρ2 − ρ_ref) − C ρ̇2 as a generalised force on ρ2 (projected onto the actuated
//! coordinates by Sᵀ, like any passive-joint torque):
//! - [`KneeJoint::locked`]: the straight-leg raise; K = 400 N·m/rad and C = 4 N·m·s/rad about
//!   the held flexion, an assumed co-contraction stiffness of the order reported for the knee
//!   (a few hundred N·m/rad), so the gravity moment (≈ 10–15 N·m) deflects the knee by ≈ 2°;
//! - [`KneeJoint::relaxed`]: the heel slide; no stiffness, C = 0.5 N·m·s/rad of passive damping.
//!
//! The controller's feedforward needs to know who carries what. With the knee locked the leg is
//! statically indeterminate along its axis, and the controller assumes the patient carries the
//! knee moment: [`locked_knee_share`] picks the knee torque for which the heel force has no
//! component along the hip–heel line (the device only lifts and guides the leg, it does not
//! push along it). With the knee relaxed the expected knee torque is its damping alone.

use model_kernel::ModelError as KernelError;
use serde::Serialize;

use crate::model::linalg::{dot2, solve2_transposed, sub2};
use crate::model::{Configuration, LegModel, ModelError, NA, RHO2};

/// The largest knee torque the controller assumes a patient holds, N·m.
pub const MAX_ASSUMED_KNEE_TORQUE_NM: f64 = 60.0;

/// How the patient's knee behaves in a routine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KneeBehaviour {
    /// Held at a flexion by the patient (straight-leg raise).
    Locked,
    /// Passive (heel slide).
    Relaxed,
}

/// A viscoelastic knee: τ_k = −K (ρ2 − ρ_ref) − C ρ̇2 on the knee coordinate ρ2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KneeJoint {
    pub behaviour: KneeBehaviour,
    /// ρ_ref, rad.
    pub reference: f64,
    /// K, N·m/rad.
    pub stiffness: f64,
    /// C, N·m·s/rad.
    pub damping: f64,
}

impl KneeJoint {
    /// The knee held at `flexion` (rad) by the patient.
    pub fn locked(flexion: f64) -> Self {
        Self {
            behaviour: KneeBehaviour::Locked,
            reference: flexion,
            stiffness: 400.0,
            damping: 4.0,
        }
    }

    /// A relaxed knee: passive damping only.
    pub fn relaxed() -> Self {
        Self {
            behaviour: KneeBehaviour::Relaxed,
            reference: 0.0,
            stiffness: 0.0,
            damping: 0.5,
        }
    }

    /// No knee at all (a device-only session): no torque, and the plant's knee stop is off
    /// ([`crate::sim::plant::Plant::without_patient`]).
    pub fn none() -> Self {
        Self {
            behaviour: KneeBehaviour::Relaxed,
            reference: 0.0,
            stiffness: 0.0,
            damping: 0.0,
        }
    }

    /// τ_k at knee angle ρ2 moving at ρ̇2.
    pub fn torque(&self, rho2: f64, rho2_dot: f64) -> f64 {
        -self.stiffness * (rho2 - self.reference) - self.damping * rho2_dot
    }
}

/// The actuated generalised force of a knee torque: Sᵀ e_ρ2 τ_k (the ρ2 row of S times τ_k).
pub fn knee_torque_actuated<M: LegModel>(
    model: &M,
    q: &[f64; 6],
    knee_torque: f64,
) -> Result<[f64; NA], ModelError> {
    knee_torque_actuated_at(model, &model.kinematics(q)?, knee_torque)
}

/// [`knee_torque_actuated`] at a configuration's state
/// ([`kinematics`](crate::model::Mechanism::kinematics)).
pub fn knee_torque_actuated_at<M: LegModel>(
    model: &M,
    kin: &M::Kinematics,
    knee_torque: f64,
) -> Result<[f64; NA], ModelError> {
    let s = model.velocity_map_at(kin)?;
    Ok([s[RHO2][0] * knee_torque, s[RHO2][1] * knee_torque])
}

/// The heel force (the `heel` closure's λ: foot on heel, device frame) for the motion
/// (q, q̇_a, q̈_a) with the knee torque τ_k acting: λ = λ₀ − Φ_ρ⁻ᵀ [0, τ_k]ᵀ, from the ρ rows of
/// M q̈ + C q̇ + G = τ + Φ_qᵀ λ (only the heel closure involves ρ1, ρ2).
pub fn heel_force<M: LegModel>(
    model: &M,
    q: &[f64; 6],
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
    knee_torque: f64,
) -> Result<[f64; 2], ModelError> {
    heel_force_at(model, &model.kinematics(q)?, qd_a, qdd_a, knee_torque)
}

/// [`heel_force`] at a configuration's state
/// ([`kinematics`](crate::model::Mechanism::kinematics)).
pub fn heel_force_at<M: LegModel>(
    model: &M,
    kin: &M::Kinematics,
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
    knee_torque: f64,
) -> Result<[f64; 2], ModelError> {
    let lambda = model.constraint_forces_at(kin, qd_a, qdd_a)?;
    with_knee_torque(model, kin.q(), &lambda, None, knee_torque)
}

/// The heel force of the closure forces `lambda` (knee free) with the knee torque τ_k acting;
/// `direction` is [`knee_force_direction`] at q when already known.
pub(crate) fn with_knee_torque<M: LegModel>(
    model: &M,
    q: &[f64; 6],
    lambda: &[f64; 4],
    direction: Option<[f64; 2]>,
    knee_torque: f64,
) -> Result<[f64; 2], ModelError> {
    let free = [lambda[2], lambda[3]];
    if knee_torque == 0.0 {
        return Ok(free);
    }
    let w = match direction {
        Some(w) => w,
        None => knee_force_direction(model, q)?,
    };
    Ok([free[0] - w[0] * knee_torque, free[1] - w[1] * knee_torque])
}

/// Φ_ρ⁻ᵀ e_2: the change of the heel force per unit knee torque (with the sign of −λ).
pub(crate) fn knee_force_direction<M: LegModel>(
    model: &M,
    q: &[f64; 6],
) -> Result<[f64; 2], ModelError> {
    let jac = model.closure_jacobian(q);
    let phi_rho = [[jac[2][4], jac[2][5]], [jac[3][4], jac[3][5]]];
    solve2_transposed(&phi_rho, &[0.0, 1.0])
}

/// The knee torque a patient holding the knee carries so that the heel force has no component
/// along the hip–heel line, clamped to ±[`MAX_ASSUMED_KNEE_TORQUE_NM`].
pub fn locked_knee_share<M: LegModel>(
    model: &M,
    q: &[f64; 6],
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
) -> Result<f64, ModelError> {
    let kin = model.kinematics(q)?;
    let lambda = model.constraint_forces_at(&kin, qd_a, qdd_a)?;
    Ok(locked_share(model, q, &lambda)?.0)
}

/// [`locked_knee_share`] from the closure forces `lambda` of the motion at q (knee free), with
/// the [`knee_force_direction`] it used.
pub(crate) fn locked_share<M: LegModel>(
    model: &M,
    q: &[f64; 6],
    lambda: &[f64; 4],
) -> Result<(f64, [f64; 2]), ModelError> {
    let free = [lambda[2], lambda[3]];
    let heel = model.foot_position(q);
    let axis = sub2(&heel, &model.hip());
    let length = axis[0].hypot(axis[1]);
    if length.is_nan() || length <= 0.0 {
        return Err(KernelError::Singular { measure: 0.0 }.into());
    }
    let u = [axis[0] / length, axis[1] / length];
    let w = knee_force_direction(model, q)?;
    let along = dot2(&u, &w);
    if along.abs() < 1e-9 {
        return Ok((0.0, w));
    }
    let share = dot2(&u, &free) / along;
    if !share.is_finite() {
        return Err(KernelError::NonFinite.into());
    }
    Ok((
        share.clamp(-MAX_ASSUMED_KNEE_TORQUE_NM, MAX_ASSUMED_KNEE_TORQUE_NM),
        w,
    ))
}

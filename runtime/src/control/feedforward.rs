//! The computed-torque feedforward: the link torques that produce the reference motion of
//! device + leg, τ = M_r q̈_d + h_r at the desired state (the generated reduced inverse
//! dynamics), with the patient's knee carrying its share when it is held (see
//! [`crate::knee_joint`]): τ = M_r q̈_d + h_r − Sᵀ e_ρ2 τ_k. It also gives the heel force the
//! motion should produce, against which the measured one is compared (reverse on load).

use model_kernel::ModelError as KernelError;
use serde::Serialize;

use crate::knee_joint::{KneeBehaviour, knee_torque_actuated_at, locked_share, with_knee_torque};
use crate::model::{Configuration, LegModel, ModelError, NA};

/// The feedforward at one reference state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Feedforward {
    /// Link torques, N·m.
    pub tau: [f64; NA],
    /// The knee torque assumed carried by the patient, N·m.
    pub knee_torque: f64,
    /// The heel force this motion produces (foot on heel), N.
    pub heel_force: [f64; 2],
}

/// The feedforward for the reference (q, q̇_a, q̈_a).
pub fn feedforward<M: LegModel>(
    model: &M,
    knee: KneeBehaviour,
    q: &[f64; 6],
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
) -> Result<Feedforward, ModelError> {
    feedforward_at(model, knee, &model.kinematics(q)?, qd_a, qdd_a)
}

/// [`feedforward`] at a configuration's state
/// ([`kinematics`](crate::model::Mechanism::kinematics)): τ and λ each evaluated once, reading
/// the sines and cosines from `kin` (τ and λ in one call, which shares their work); S only where
/// a knee torque acts.
pub fn feedforward_at<M: LegModel>(
    model: &M,
    knee: KneeBehaviour,
    kin: &M::Kinematics,
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
) -> Result<Feedforward, ModelError> {
    let q = kin.q();
    let (free, lambda) = model.inverse_dynamics_with_constraint_forces_at(kin, qd_a, qdd_a)?;
    let (knee_torque, direction) = match knee {
        KneeBehaviour::Locked => {
            let (share, w) = locked_share(model, q, &lambda)?;
            (share, Some(w))
        }
        KneeBehaviour::Relaxed => (0.0, None),
    };
    // Sᵀ e_ρ2 τ_k: nothing to subtract without a knee torque.
    let tau = if knee_torque == 0.0 {
        free
    } else {
        let share = knee_torque_actuated_at(model, kin, knee_torque)?;
        [free[0] - share[0], free[1] - share[1]]
    };
    let heel_force = with_knee_torque(model, q, &lambda, direction, knee_torque)?;
    if tau.iter().chain(&heel_force).all(|v| v.is_finite()) {
        Ok(Feedforward {
            tau,
            knee_torque,
            heel_force,
        })
    } else {
        Err(KernelError::NonFinite.into())
    }
}

//! The computed-torque feedforward: the link torques that produce the reference motion of
//! device + leg, τ = M_r q̈_d + h_r at the desired state (the generated reduced inverse
//! dynamics), with the patient's knee carrying its share when it is held (see
//! [`crate::knee_joint`]): τ = M_r q̈_d + h_r − Sᵀ e_ρ2 τ_k. It also gives the heel force the
//! motion should produce, against which the measured one is compared (reverse on load).

use model_kernel::ModelError as KernelError;
use serde::Serialize;

use crate::knee_joint::{KneeBehaviour, heel_force, knee_torque_actuated, locked_knee_share};
use crate::model::{LegModel, ModelError, NA};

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
    let free = model.inverse_dynamics(q, qd_a, qdd_a)?;
    let knee_torque = match knee {
        KneeBehaviour::Locked => locked_knee_share(model, q, qd_a, qdd_a)?,
        KneeBehaviour::Relaxed => 0.0,
    };
    let share = knee_torque_actuated(model, q, knee_torque)?;
    let tau = [free[0] - share[0], free[1] - share[1]];
    let heel_force = heel_force(model, q, qd_a, qdd_a, knee_torque)?;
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

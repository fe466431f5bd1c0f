//! The series elastic actuators' spring stiffness from a recorded session
//! (`knee-rehab identify --stiffness`). Each spring carries the link torque its joint needs for
//! the recorded motion, so with τ_i(t) the link torque the model predicts at the recorded
//! (q, q̇_a, q̈_a) (the device alone, or the device + leg with the knee's torque through S, as
//! in the leg's identification) and δ_i(t) the spring encoder's reading,
//!
//! τ_i(t) = k_i δ_i(t) + e_i(t),
//!
//! fitted per joint by least squares through the origin (the spring encoder reads 0 unloaded):
//! k̂_i = Σ δ τ / Σ δ², its standard error s/√Σδ² with s² = Σ (τ − k̂ δ)² / (n − 1), and the
//! fit's residual RMS. The motor encoder is not needed for the fit (δ is measured directly);
//! its reading is kept beside it in `trajectory.csv` for a check of the link angle
//! (θ_m − δ = q_a). A spring whose deflection barely moves (its torque range under 20 times
//! the encoder's torque resolution at the nominal stiffness, or a relative standard error above
//! 10 %) is refused as not excited rather than reported.

// Samples are walked by index: the neighbours (central differences) and several parallel
// columns are read at once, or both joints' entries in parallel.
#![allow(clippy::needless_range_loop)]

use serde::Serialize;

use super::{Estimate, IdentifyError, Trajectory};

/// Names of the joints, in order.
const JOINTS: [&str; 2] = ["Q1", "Q2"];
/// The largest relative standard error reported as an identification.
const MAX_RELATIVE_ERROR: f64 = 0.1;

/// One spring identified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpringEstimate {
    pub joint: &'static str,
    /// k̂, N·m/rad, with its standard error.
    pub stiffness_nm_per_rad: Estimate,
    /// The stiffness the controller assumed (the session's SEA parameters), N·m/rad.
    pub nominal_nm_per_rad: f64,
    /// k̂ / nominal − 1.
    pub relative_to_nominal: f64,
    /// RMS of τ − k̂ δ over the samples used, N·m.
    pub residual_rms_nm: f64,
    /// The recorded deflection's range [min, max], rad.
    pub deflection_range_rad: [f64; 2],
    /// The predicted link torque's range [min, max], N·m.
    pub torque_range_nm: [f64; 2],
}

/// Both springs identified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StiffnessIdentification {
    /// Which model predicted the link torques.
    pub torque_model: String,
    pub samples: usize,
    pub springs: Vec<SpringEstimate>,
}

/// The regression data: per usable sample, the deflections and the predicted link torques.
pub struct SpringData {
    pub deflection: Vec<[f64; 2]>,
    pub torque: Vec<[f64; 2]>,
}

/// The usable samples of `traj` (running, central differences possible) with the link torque
/// `predict(k, q̈_a)` gives at sample k (None: left out, e.g. a loop that cannot be closed).
pub fn spring_data(
    traj: &Trajectory,
    mut predict: impl FnMut(usize, [f64; 2]) -> Option<[f64; 2]>,
) -> Result<SpringData, IdentifyError> {
    let deflection = traj.deflection()?;
    let mut data = SpringData {
        deflection: Vec::new(),
        torque: Vec::new(),
    };
    for (k, qdd_a) in traj.accelerations(1) {
        if let Some(tau) = predict(k, qdd_a).filter(|t| t.iter().all(|v| v.is_finite())) {
            data.deflection.push(deflection[k]);
            data.torque.push(tau);
        }
    }
    Ok(data)
}

/// Fits both springs; `nominal` is the stiffness the controller assumed, `resolution_rad` the
/// spring encoder's step.
pub fn fit_springs(
    data: &SpringData,
    nominal: [f64; 2],
    resolution_rad: f64,
    torque_model: String,
) -> Result<StiffnessIdentification, IdentifyError> {
    let n = data.deflection.len();
    if n < 8 {
        return Err(IdentifyError::NotExcited {
            usable: n,
            condition: f64::INFINITY,
        });
    }
    let mut springs = Vec::new();
    for i in 0..2 {
        let (mut sdd, mut sdt) = (0.0, 0.0);
        let mut d_range = [f64::INFINITY, f64::NEG_INFINITY];
        let mut t_range = [f64::INFINITY, f64::NEG_INFINITY];
        for (d, t) in data.deflection.iter().zip(&data.torque) {
            sdd += d[i] * d[i];
            sdt += d[i] * t[i];
            d_range = [d_range[0].min(d[i]), d_range[1].max(d[i])];
            t_range = [t_range[0].min(t[i]), t_range[1].max(t[i])];
        }
        // Too little deflection to tell the spring from the encoder's steps.
        let spread = d_range[1] - d_range[0];
        if sdd.is_nan() || sdd <= 0.0 || spread < 20.0 * resolution_rad {
            return Err(IdentifyError::SpringNotExcited {
                joint: JOINTS[i],
                reason: format!(
                    "its deflection spans {spread:.2e} rad over {n} samples, under 20 steps of \
                     the spring encoder ({resolution_rad:.2e} rad)"
                ),
            });
        }
        let k = sdt / sdd;
        let rss: f64 = data
            .deflection
            .iter()
            .zip(&data.torque)
            .map(|(d, t)| (t[i] - k * d[i]).powi(2))
            .sum();
        let s2 = rss / (n as f64 - 1.0);
        let se = (s2 / sdd).sqrt();
        if !(k.is_finite() && k > 0.0 && se.is_finite()) || se > MAX_RELATIVE_ERROR * k {
            return Err(IdentifyError::SpringNotExcited {
                joint: JOINTS[i],
                reason: format!(
                    "k = {k:.4e} ± {se:.2e} N·m/rad: not a positive stiffness within {:.0} %",
                    100.0 * MAX_RELATIVE_ERROR
                ),
            });
        }
        springs.push(SpringEstimate {
            joint: JOINTS[i],
            stiffness_nm_per_rad: Estimate {
                value: k,
                std_error: se,
            },
            nominal_nm_per_rad: nominal[i],
            relative_to_nominal: k / nominal[i] - 1.0,
            residual_rms_nm: (rss / n as f64).sqrt(),
            deflection_range_rad: d_range,
            torque_range_nm: t_range,
        });
    }
    Ok(StiffnessIdentification {
        torque_model,
        samples: n,
        springs,
    })
}

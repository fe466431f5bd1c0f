//! Identification of the patient's leg from a recorded session (`knee-rehab identify`): the
//! link torques of the device + leg model are linear in its base parameters
//! (`generated::knee_5bar_leg::regressor`, `base_parameter_values`), the device's own are the
//! spec's, and the leg enters through the thigh's and shank's mass and inertia. Four
//! combinations of the leg's six standard parameters are identifiable (the base parameters it
//! moves: the thigh turns about the fixed hip, so its mass is seen only through its first
//! moment); with the segment lengths and the centre-of-mass positions of the session's set-up
//! (the anthropometric table's fractions) assumed, the unknowns are
//! ψ = (m_thigh, I_thigh about the hip, m_shank, I_shank about the knee), and
//!
//! τ_link + S_ρ2ᵀ τ_knee = Y_b(q, q̇_a, q̈_a) · θ_b(ψ),  θ_b(ψ) = θ_b(ψ₀) + A (ψ − ψ₀),
//!
//! with A = ∂θ_b/∂ψ exact by central differences (θ_b is affine in ψ). q̈_a comes from central
//! differences of the recorded q̇_a (as a real session would have it), the passive
//! coordinates from the loop solve at the recorded actuated ones. The fit is weighted least
//! squares (each joint's rows weighted by the inverse of its residual spread from an ordinary
//! fit first), with standard errors from the weighted residual and the condition number of the
//! column-scaled weighted regressor; samples where the controller was not following the
//! routine (brakes may hold the links there) are left out.

pub mod calibration;
pub mod device;
pub mod excitation;
pub mod stiffness;
pub mod trajectory;

use std::collections::BTreeMap;
use std::path::Path;

use generated::knee_5bar_leg as leg;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

pub use trajectory::Trajectory;

/// Why an identification was refused.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("{place}: {reason}")]
    Input { place: String, reason: String },
    #[error("{0}")]
    Model(String),
    #[error(
        "the recorded motion does not excite the parameters to identify: {usable} usable samples, condition number {condition:.1e}"
    )]
    NotExcited { usable: usize, condition: f64 },
    /// A spring whose deflection the recorded motion does not excite.
    #[error("the recorded motion does not excite spring {joint}: {reason}")]
    SpringNotExcited { joint: &'static str, reason: String },
}

/// Index of ρ2 (the knee) in the model's coordinates.
const RHO2: usize = 5;
/// Central-difference steps of ψ (kg, kg·m²): θ_b is affine in ψ, so any step is exact.
const STEP: [f64; 4] = [0.5, 0.05, 0.5, 0.05];
/// Above this the fit is refused as not excited.
const MAX_CONDITION: f64 = 1e8;

/// One identified quantity with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub std_error: f64,
}

/// A base parameter of the leg model that the leg moves, identified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaseEstimate {
    pub name: &'static str,
    pub value: f64,
    pub std_error: f64,
}

/// The identified leg.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LegIdentification {
    pub samples: usize,
    pub condition_number: f64,
    /// RMS of the weighted fit's residual per joint, N·m.
    pub residual_rms_nm: [f64; 2],
    pub thigh_mass_kg: Estimate,
    pub shank_mass_kg: Estimate,
    /// About the hip and the knee (the segment frames' origins), kg·m².
    pub thigh_inertia_about_hip_kgm2: Estimate,
    pub shank_inertia_about_knee_kgm2: Estimate,
    /// m·c (kg·m), with the assumed COM positions.
    pub thigh_first_moment_kgm: Estimate,
    pub shank_first_moment_kgm: Estimate,
    /// The COM positions assumed (from the session's set-up), m from the hip and the knee.
    pub assumed_thigh_com_m: f64,
    pub assumed_shank_com_m: f64,
    /// The base parameters the leg moves (the identifiable combinations), identified.
    pub base_parameters: Vec<BaseEstimate>,
    /// The leg model's runtime parameters with the identified masses and inertias (about the
    /// COM), for `--leg-params`.
    pub params: BTreeMap<&'static str, f64>,
}

/// The leg's parameters under ψ = (m_t, I_t,o, m_s, I_s,o), the COM positions of `p`.
fn params_of(p: &leg::Params, psi: &[f64; 4]) -> leg::Params {
    leg::Params {
        thigh_mass: psi[0],
        thigh_inertia: psi[1] - psi[0] * p.thigh_com * p.thigh_com,
        shank_mass: psi[2],
        shank_inertia: psi[3] - psi[2] * p.shank_com * p.shank_com,
        ..*p
    }
}

fn psi_of(p: &leg::Params) -> [f64; 4] {
    [
        p.thigh_mass,
        p.thigh_inertia + p.thigh_mass * p.thigh_com * p.thigh_com,
        p.shank_mass,
        p.shank_inertia + p.shank_mass * p.shank_com * p.shank_com,
    ]
}

/// A = ∂θ_b/∂ψ (NB × 4).
pub(crate) fn sensitivity(p: &leg::Params) -> DMatrix<f64> {
    let psi0 = psi_of(p);
    let mut a = DMatrix::zeros(leg::NB, 4);
    for k in 0..4 {
        let (mut up, mut down) = (psi0, psi0);
        up[k] += STEP[k];
        down[k] -= STEP[k];
        let (bu, bd) = (
            leg::base_parameter_values(&params_of(p, &up)),
            leg::base_parameter_values(&params_of(p, &down)),
        );
        for j in 0..leg::NB {
            a[(j, k)] = (bu[j] - bd[j]) / (2.0 * STEP[k]);
        }
    }
    a
}

/// A JSON file (`summary.json`, an identification's output), errors naming it.
pub fn read_json(path: &Path) -> Result<serde_json::Value, IdentifyError> {
    let place = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| IdentifyError::Input {
        place: place.clone(),
        reason: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| IdentifyError::Input {
        place: format!("{place}:{}:{}", e.line(), e.column()),
        reason: e.to_string(),
    })
}

/// The leg model's runtime parameters from `summary.json`'s `params`.
pub fn params_from_summary(path: &Path) -> Result<leg::Params, IdentifyError> {
    params_from_json(&read_json(path)?, "params", &path.display().to_string())
}

/// The spring stiffness the session's controller assumed (`summary.json`'s
/// `sea.controller.stiffness`).
pub fn nominal_stiffness(summary: &serde_json::Value, place: &str) -> Result<f64, IdentifyError> {
    summary
        .pointer("/sea/controller/stiffness")
        .and_then(|v| v.as_f64())
        .filter(|k| k.is_finite() && *k > 0.0)
        .ok_or_else(|| IdentifyError::Input {
            place: place.to_string(),
            reason: "no positive number `sea.controller.stiffness` (the springs the controller \
                     assumed; sessions recorded before it was written cannot identify the springs)"
                .into(),
        })
}

/// The spring encoder's step, rad (the simulator's and the device's 20-bit encoder).
pub fn deflection_resolution_rad() -> f64 {
    std::f64::consts::TAU / crate::sim::devices::SensorConfig::default().deflection_counts_per_turn
}

/// Identifies the device's base parameters from a session without a patient.
pub fn identify_device_session(dir: &Path) -> Result<device::DeviceIdentification, IdentifyError> {
    let path = dir.join("summary.json");
    let summary = read_json(&path)?;
    let place = path.display().to_string();
    if patient_attached(&summary) {
        return Err(IdentifyError::Input {
            place,
            reason: "a session with a patient strapped in: the link torques include the leg's, \
                     so the device's own parameters cannot be told from them; record a session \
                     without a patient (`simulate --routine device-excitation`)"
                .into(),
        });
    }
    let k = nominal_stiffness(&summary, &place)?;
    let traj = Trajectory::read(&dir.join("trajectory.csv"))?;
    device::identify_device(&traj, k)
}

/// Identifies both springs from a session without a patient (`dir`, its springs' `nominal`
/// stiffness read from its summary): the link torques from the device model with `device`
/// (the spec's when None).
fn identify_stiffness_device_only(
    dir: &Path,
    nominal: f64,
    device: Option<(crate::model::device_params::DeviceParameters, String)>,
) -> Result<stiffness::StiffnessIdentification, IdentifyError> {
    use crate::model::device_params::regressor_times;
    let (d, source) = device.unwrap_or_else(|| {
        (
            crate::model::device_params::DeviceParameters::spec(),
            "the spec's".into(),
        )
    });
    let traj = Trajectory::read(&dir.join("trajectory.csv"))?;
    let p = generated::knee_5bar::Params {};
    let data = stiffness::spring_data(&traj, |k, qdd_a| {
        let g = [traj.q[k][0], traj.q[k][1], traj.q[k][2], traj.q[k][3]];
        let q = generated::knee_5bar::passive_coordinates(&p, &[g[0], g[1]], &g).ok()?;
        regressor_times(&q, &traj.qd_a[k], &qdd_a, &d.base).ok()
    })?;
    stiffness::fit_springs(
        &data,
        [nominal; 2],
        deflection_resolution_rad(),
        format!("knee_5bar (no patient; device: {source})"),
    )
}

/// Both springs from a session, with or without a patient (`summary.json` says which): the
/// leg model of `leg` or the session's, the device of `device` or the spec's.
pub fn identify_stiffness_session(
    dir: &Path,
    leg_params: Option<(leg::Params, String)>,
    device: Option<(crate::model::device_params::DeviceParameters, String)>,
) -> Result<stiffness::StiffnessIdentification, IdentifyError> {
    let summary_path = dir.join("summary.json");
    let place = summary_path.display().to_string();
    let summary = read_json(&summary_path)?;
    let nominal = nominal_stiffness(&summary, &place)?;
    if patient_attached(&summary) {
        if device.is_some() {
            return Err(IdentifyError::Input {
                place,
                reason: "--device-params with a patient's session: the device + leg model \
                         uses the spec's device"
                    .into(),
            });
        }
        let leg_params = match leg_params {
            Some(l) => l,
            None => (
                params_from_json(&summary, "params", &place)?,
                "the session's set-up leg".to_string(),
            ),
        };
        identify_stiffness_with_leg(dir, nominal, leg_params)
    } else {
        identify_stiffness_device_only(dir, nominal, device)
    }
}

/// Identifies both springs from a session with a patient (`dir`, its springs' `nominal`
/// stiffness): the link torques from the device + leg model with the leg `(p, source)`, the
/// knee's recorded torque through S.
fn identify_stiffness_with_leg(
    dir: &Path,
    nominal: f64,
    (p, source): (leg::Params, String),
) -> Result<stiffness::StiffnessIdentification, IdentifyError> {
    let traj = Trajectory::read(&dir.join("trajectory.csv"))?;
    let data = stiffness::spring_data(&traj, |k, qdd_a| {
        let qa = [traj.q[k][0], traj.q[k][1]];
        let q = leg::passive_coordinates(&p, &qa, &traj.q[k]).ok()?;
        let tau = leg::inverse_dynamics(&p, &q, &traj.qd_a[k], &qdd_a).ok()?;
        let s = leg::velocity_map(&p, &q).ok()?;
        // τ_link + S_ρ2ᵀ τ_knee = τ(q, q̇_a, q̈_a): the springs carry the rest.
        Some(std::array::from_fn(|i| {
            tau[i] - s[RHO2][i] * traj.knee_torque[k]
        }))
    })?;
    stiffness::fit_springs(
        &data,
        [nominal; 2],
        deflection_resolution_rad(),
        format!("knee_5bar_leg (device from the spec, leg: {source})"),
    )
}

/// The leg parameters under `key` of a JSON object (`summary.json`, or an identification's
/// output for `--leg-params`).
pub fn params_from_json(
    json: &serde_json::Value,
    key: &str,
    place: &str,
) -> Result<leg::Params, IdentifyError> {
    let object = json
        .get(key)
        .and_then(|v| v.as_object())
        .ok_or_else(|| IdentifyError::Input {
            place: place.to_string(),
            reason: format!("no object `{key}` (the leg model's runtime parameters)"),
        })?;
    let get = |name: &str| -> Result<f64, IdentifyError> {
        object
            .get(name)
            .and_then(|v| v.as_f64())
            .filter(|v| v.is_finite())
            .ok_or_else(|| IdentifyError::Input {
                place: place.to_string(),
                reason: format!("`{key}.{name}` is missing or not a finite number"),
            })
    };
    let p = leg::Params {
        x: get("x")?,
        hip_y: get("hip_y")?,
        thigh_length: get("thigh_length")?,
        shank_length: get("shank_length")?,
        thigh_mass: get("thigh_mass")?,
        shank_mass: get("shank_mass")?,
        thigh_com: get("thigh_com")?,
        shank_com: get("shank_com")?,
        thigh_inertia: get("thigh_inertia")?,
        shank_inertia: get("shank_inertia")?,
    };
    p.check().map_err(|e| IdentifyError::Input {
        place: place.to_string(),
        reason: format!("`{key}`: {e}"),
    })?;
    Ok(p)
}

/// Whether the session had a patient strapped in (`summary.json`'s `patient_attached`; a
/// summary written before it existed had one).
pub fn patient_attached(summary: &serde_json::Value) -> bool {
    summary
        .get("patient_attached")
        .and_then(|v| v.as_bool())
        .unwrap_or(true)
}

/// Identifies the leg from a session directory (`trajectory.csv`, `summary.json`).
pub fn identify_session(dir: &Path) -> Result<LegIdentification, IdentifyError> {
    let path = dir.join("summary.json");
    let summary = read_json(&path)?;
    let place = path.display().to_string();
    if !patient_attached(&summary) {
        return Err(IdentifyError::Input {
            place,
            reason: "a session without a patient (`patient_attached`: false) has no leg to \
                     identify: use `identify --device` for the device's own parameters"
                .into(),
        });
    }
    let p = params_from_json(&summary, "params", &place)?;
    let trajectory = Trajectory::read(&dir.join("trajectory.csv"))?;
    identify(&trajectory, &p)
}

/// Regression rows W ψ = r and the joint of each row.
type Rows = (Vec<[f64; 4]>, Vec<f64>, Vec<usize>);

/// The regression rows of the usable samples.
fn rows(traj: &Trajectory, p: &leg::Params, a: &DMatrix<f64>) -> Rows {
    let theta0 = DVector::from_column_slice(&leg::base_parameter_values(p));
    let psi0 = DVector::from_column_slice(&psi_of(p));
    // θ_b(ψ) = c + A ψ.
    let c = &theta0 - a * &psi0;
    let (mut w, mut r, mut joint) = (Vec::new(), Vec::new(), Vec::new());
    for (k, qdd_a) in traj.accelerations(1) {
        let qa = [traj.q[k][0], traj.q[k][1]];
        let Ok(q) = leg::passive_coordinates(p, &qa, &traj.q[k]) else {
            continue;
        };
        let (Ok(y), Ok(s)) = (
            leg::regressor(p, &q, &traj.qd_a[k], &qdd_a),
            leg::velocity_map(p, &q),
        ) else {
            continue;
        };
        for i in 0..2 {
            let tau = traj.tau_link[k][i] + s[RHO2][i] * traj.knee_torque[k];
            let yrow = DVector::from_column_slice(&y[i]);
            let wrow = a.transpose() * &yrow;
            w.push([wrow[0], wrow[1], wrow[2], wrow[3]]);
            r.push(tau - yrow.dot(&c));
            joint.push(i);
        }
    }
    (w, r, joint)
}

/// A weighted fit: ψ, its covariance, the residuals (unweighted) and the condition number.
type Fit = (DVector<f64>, DMatrix<f64>, Vec<f64>, f64);

/// Least squares of `w ψ = r` with row weights.
fn weighted_fit(w: &[[f64; 4]], r: &[f64], weights: &[f64]) -> Option<Fit> {
    let m = w.len();
    let wm = DMatrix::from_fn(m, 4, |i, j| w[i][j] * weights[i]);
    let rv = DVector::from_fn(m, |i, _| r[i] * weights[i]);
    // Column scaling for the condition number (units differ: kg and kg·m²).
    let norms: Vec<f64> = (0..4).map(|j| wm.column(j).norm()).collect();
    if norms.iter().any(|n| n.is_nan() || *n <= 0.0) {
        return None;
    }
    let scaled = DMatrix::from_fn(m, 4, |i, j| wm[(i, j)] / norms[j]);
    let sv = scaled.singular_values();
    let condition = sv.max() / sv.min();
    let svd = scaled.svd(true, true);
    let x_scaled = svd.solve(&rv, 0.0).ok()?;
    let psi = DVector::from_fn(4, |j, _| x_scaled[j] / norms[j]);
    let residual: Vec<f64> = (0..m)
        .map(|i| r[i] - (0..4).map(|j| w[i][j] * psi[j]).sum::<f64>())
        .collect();
    let weighted_rss: f64 = residual
        .iter()
        .zip(weights)
        .map(|(e, wt)| (e * wt).powi(2))
        .sum();
    let dof = (m as f64 - 4.0).max(1.0);
    let normal = wm.transpose() * &wm;
    let cov = normal.try_inverse()? * (weighted_rss / dof);
    Some((psi, cov, residual, condition))
}

/// Identifies the leg from `traj`, the set-up's leg parameters `p` giving its geometry.
pub fn identify(traj: &Trajectory, p: &leg::Params) -> Result<LegIdentification, IdentifyError> {
    let a = sensitivity(p);
    let (w, r, joint) = rows(traj, p, &a);
    let usable = w.len() / 2;
    if usable < 8 {
        return Err(IdentifyError::NotExcited {
            usable,
            condition: f64::INFINITY,
        });
    }
    // Ordinary fit, then each joint weighted by the inverse of its residual spread.
    let ones = vec![1.0; w.len()];
    let (_, _, residual, _) = weighted_fit(&w, &r, &ones).ok_or(IdentifyError::NotExcited {
        usable,
        condition: f64::INFINITY,
    })?;
    let spread: Vec<f64> = (0..2)
        .map(|i| {
            let e: Vec<f64> = residual
                .iter()
                .zip(&joint)
                .filter(|(_, j)| **j == i)
                .map(|(e, _)| *e)
                .collect();
            (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64)
                .sqrt()
                .max(1e-9)
        })
        .collect();
    let weights: Vec<f64> = joint.iter().map(|j| 1.0 / spread[*j]).collect();
    let (psi, cov, residual, condition) =
        weighted_fit(&w, &r, &weights).ok_or(IdentifyError::NotExcited {
            usable,
            condition: f64::INFINITY,
        })?;
    if condition.is_nan() || condition > MAX_CONDITION || psi.iter().any(|v| !v.is_finite()) {
        return Err(IdentifyError::NotExcited { usable, condition });
    }
    let rms: Vec<f64> = (0..2)
        .map(|i| {
            let e: Vec<f64> = residual
                .iter()
                .zip(&joint)
                .filter(|(_, j)| **j == i)
                .map(|(e, _)| *e)
                .collect();
            (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
        })
        .collect();
    let se = |k: usize| cov[(k, k)].max(0.0).sqrt();
    let est = |k: usize| Estimate {
        value: psi[k],
        std_error: se(k),
    };
    let moment = |k: usize, c: f64| Estimate {
        value: psi[k] * c,
        std_error: se(k) * c,
    };
    let psi_arr = [psi[0], psi[1], psi[2], psi[3]];
    let identified = params_of(p, &psi_arr);
    let theta = leg::base_parameter_values(&identified);
    let base_cov = &a * &cov * a.transpose();
    let base_parameters = (0..leg::NB)
        .filter(|j| (0..4).any(|k| a[(*j, k)].abs() > 1e-12))
        .map(|j| BaseEstimate {
            name: leg::BASE_PARAMETERS[j],
            value: theta[j],
            std_error: base_cov[(j, j)].max(0.0).sqrt(),
        })
        .collect();
    let params = [
        ("x", identified.x),
        ("hip_y", identified.hip_y),
        ("thigh_length", identified.thigh_length),
        ("shank_length", identified.shank_length),
        ("thigh_mass", identified.thigh_mass),
        ("shank_mass", identified.shank_mass),
        ("thigh_com", identified.thigh_com),
        ("shank_com", identified.shank_com),
        ("thigh_inertia", identified.thigh_inertia),
        ("shank_inertia", identified.shank_inertia),
    ]
    .into_iter()
    .collect();
    Ok(LegIdentification {
        samples: usable,
        condition_number: condition,
        residual_rms_nm: [rms[0], rms[1]],
        thigh_mass_kg: est(0),
        shank_mass_kg: est(2),
        thigh_inertia_about_hip_kgm2: est(1),
        shank_inertia_about_knee_kgm2: est(3),
        thigh_first_moment_kgm: moment(0, p.thigh_com),
        shank_first_moment_kgm: moment(2, p.shank_com),
        assumed_thigh_com_m: p.thigh_com,
        assumed_shank_com_m: p.shank_com,
        base_parameters,
        params,
    })
}

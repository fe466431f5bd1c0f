//! The device's own base parameters from a session without a patient (`knee-rehab identify
//! --device`): τ_s = Y_b(q, q̇_a, q̈_a) θ_b with Y_b = `generated::knee_5bar::regressor`, the
//! NB = 11 base parameters all unknown. The spring torques are what the hardware measures,
//! the nominal stiffness times the spring encoder's reading (`deflection1_rad`, …); q̈_a from
//! central differences of the recorded q̇_a; samples outside `running` left out. Weighted least
//! squares as for the leg (each joint weighted by the inverse of its residual spread from an
//! ordinary fit), standard errors from the weighted residual, the condition number of the
//! column-scaled weighted regressor. The standard errors assume an exact regressor, but q̈_a is
//! differentiated from quantised, noisy velocities, which biases the inertias in ways the
//! residual does not show (measured: standard errors near 1 % on estimates 10–85 % off). So
//! no estimate is called identified: a base parameter is `consistent` when the data agree
//! with themselves — its standard error, the change when q̈_a is differentiated over twice
//! the interval, and the difference between the fits of the session's first and second halves
//! each under 10 % of max(|spec value|, 0.01) (kg·m or kg·m²); `spread` reports the larger of
//! the last two. Consistency is necessary, not sufficient: on simulated devices a consistent
//! first moment was still 22 % off (a bias common to the whole session), and only Q1's first
//! moment has been validated against the truth (runtime/tests/identify_device.rs).

// Samples are walked by index: the neighbours (central differences) and several parallel
// columns are read at once, or both joints' entries in parallel.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;

use generated::knee_5bar as dev;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{IdentifyError, Trajectory};
use crate::model::device_params::DeviceParameters;

/// Above this the fit is refused as not excited.
const MAX_CONDITION: f64 = 1e8;
/// A base parameter is identified when its standard error is under this share of its scale.
const IDENTIFIED_SHARE: f64 = 0.1;
/// The smallest scale of a base parameter (kg·m or kg·m²), for those the spec has at 0.
const MIN_SCALE: f64 = 0.01;

/// One base parameter of the device, identified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceBaseEstimate {
    pub name: &'static str,
    pub value: f64,
    pub std_error: f64,
    /// The spec's value.
    pub spec: f64,
    /// The larger of |θ(q̈ over twice the interval) − θ| and |θ(first half) − θ(second half)|.
    pub spread: f64,
    /// Whether the session agrees with itself on it (standard error and spread under 10 % of
    /// its scale): necessary for an identification, not proof of one.
    pub consistent: bool,
}

/// The identified device.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceIdentification {
    pub samples: usize,
    pub condition_number: f64,
    /// RMS of the weighted fit's residual per joint, N·m.
    pub residual_rms_nm: [f64; 2],
    /// The spring stiffness the spring torques were computed with, N·m/rad.
    pub spring_stiffness_nm_per_rad: f64,
    pub base_parameters: Vec<DeviceBaseEstimate>,
    /// How many of them are consistent.
    pub consistent: usize,
    /// The base parameters by name, for `--device-params`.
    pub params: BTreeMap<&'static str, f64>,
}

/// Identifies the device from `traj` with springs of stiffness `stiffness`.
pub fn identify_device(
    traj: &Trajectory,
    stiffness: f64,
) -> Result<DeviceIdentification, IdentifyError> {
    let data = regression(traj, stiffness, 1)?;
    let usable = data.rows.len() / 2;
    let refused = |condition| IdentifyError::NotExcited { usable, condition };
    let f = weighted(&data).ok_or(refused(f64::INFINITY))?;
    if f.condition.is_nan() || f.condition > MAX_CONDITION || f.theta.iter().any(|v| !v.is_finite())
    {
        return Err(refused(f.condition));
    }
    // The data's own checks: q̈_a over twice the interval, and each half of the session alone.
    let wide = weighted(&regression(traj, stiffness, 2)?);
    let (first, second) = data.halves();
    let halves = weighted(&first).zip(weighted(&second));
    let spec = DeviceParameters::spec().base;
    let base_parameters: Vec<DeviceBaseEstimate> = (0..dev::NB)
        .map(|j| {
            let se = f.cov[(j, j)].max(0.0).sqrt();
            let by_interval = wide
                .as_ref()
                .map_or(f64::INFINITY, |w| (w.theta[j] - f.theta[j]).abs());
            let by_half = halves
                .as_ref()
                .map_or(f64::INFINITY, |(a, b)| (a.theta[j] - b.theta[j]).abs());
            let spread = by_interval.max(by_half);
            let scale = IDENTIFIED_SHARE * spec[j].abs().max(MIN_SCALE);
            DeviceBaseEstimate {
                name: dev::BASE_PARAMETERS[j],
                value: f.theta[j],
                std_error: se,
                spec: spec[j],
                spread,
                // NaN fails both comparisons: not consistent.
                consistent: se < scale && spread < scale,
            }
        })
        .collect();
    Ok(DeviceIdentification {
        samples: usable,
        condition_number: f.condition,
        residual_rms_nm: per_joint_rms(&f.residual, &data.joint),
        spring_stiffness_nm_per_rad: stiffness,
        consistent: base_parameters.iter().filter(|b| b.consistent).count(),
        params: base_parameters.iter().map(|b| (b.name, b.value)).collect(),
        base_parameters,
    })
}

/// The stacked regression: per usable sample two rows (Q1, Q2) of the device's regressor and
/// the measured spring torques.
struct Regression {
    rows: Vec<[f64; dev::NB]>,
    r: Vec<f64>,
    joint: Vec<usize>,
}

impl Regression {
    /// The first and the second half of the samples (each sample's two rows kept together).
    fn halves(&self) -> (Regression, Regression) {
        let cut = self.rows.len() / 4 * 2;
        let part = |range: std::ops::Range<usize>| Regression {
            rows: self.rows[range.clone()].to_vec(),
            r: self.r[range.clone()].to_vec(),
            joint: self.joint[range].to_vec(),
        };
        (part(0..cut), part(cut..self.rows.len()))
    }
}

/// The regression of `traj`'s running samples, q̈_a by central differences over ±`h` samples.
fn regression(traj: &Trajectory, stiffness: f64, h: usize) -> Result<Regression, IdentifyError> {
    let deflection = traj.deflection()?;
    let p = dev::Params {};
    let mut data = Regression {
        rows: Vec::new(),
        r: Vec::new(),
        joint: Vec::new(),
    };
    for (k, qdd_a) in traj.accelerations(h) {
        let guess = [traj.q[k][0], traj.q[k][1], traj.q[k][2], traj.q[k][3]];
        let Ok(q) = dev::passive_coordinates(&p, &[guess[0], guess[1]], &guess) else {
            continue;
        };
        let Ok(y) = dev::regressor(&p, &q, &traj.qd_a[k], &qdd_a) else {
            continue;
        };
        for i in 0..2 {
            data.rows.push(y[i]);
            data.r.push(stiffness * deflection[k][i]);
            data.joint.push(i);
        }
    }
    Ok(data)
}

/// The weighted fit of `data` (each joint weighted by the inverse of its residual spread from
/// an ordinary fit first); None when there are too few samples or the fit fails.
fn weighted(data: &Regression) -> Option<Fit> {
    if data.rows.len() / 2 < 2 * dev::NB {
        return None;
    }
    let ones = vec![1.0; data.rows.len()];
    let first = fit(&data.rows, &data.r, &ones)?;
    let spread = per_joint_rms(&first.residual, &data.joint).map(|s| s.max(1e-9));
    let weights: Vec<f64> = data.joint.iter().map(|j| 1.0 / spread[*j]).collect();
    fit(&data.rows, &data.r, &weights)
}

/// The device's base parameters from an identification's JSON (its `params` object, every
/// base parameter by name), for `--device-params`.
pub fn device_params_from_json(
    json: &serde_json::Value,
    place: &str,
) -> Result<DeviceParameters, IdentifyError> {
    let object = json
        .get("params")
        .and_then(|v| v.as_object())
        .ok_or_else(|| IdentifyError::Input {
            place: place.to_string(),
            reason: "no object `params` (the device's base parameters, as `identify --device \
                     --json` writes them)"
                .into(),
        })?;
    let mut base = [0.0; dev::NB];
    for (j, name) in dev::BASE_PARAMETERS.iter().enumerate() {
        base[j] = object
            .get(*name)
            .and_then(|v| v.as_f64())
            .filter(|v| v.is_finite())
            .ok_or_else(|| IdentifyError::Input {
                place: place.to_string(),
                reason: format!("`params.{name}` is missing or not a finite number"),
            })?;
    }
    Ok(DeviceParameters { base })
}

fn per_joint_rms(residual: &[f64], joint: &[usize]) -> [f64; 2] {
    std::array::from_fn(|i| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (e, j) in residual.iter().zip(joint) {
            if *j == i {
                sum += e * e;
                n += 1;
            }
        }
        (sum / n.max(1) as f64).sqrt()
    })
}

/// A weighted fit's estimate, covariance, unweighted residuals and condition number.
struct Fit {
    theta: DVector<f64>,
    cov: DMatrix<f64>,
    residual: Vec<f64>,
    condition: f64,
}

/// Least squares of `rows θ = r` with row weights.
fn fit(rows: &[[f64; dev::NB]], r: &[f64], weights: &[f64]) -> Option<Fit> {
    let m = rows.len();
    let n = dev::NB;
    let wm = DMatrix::from_fn(m, n, |i, j| rows[i][j] * weights[i]);
    let rv = DVector::from_fn(m, |i, _| r[i] * weights[i]);
    // Column scaling: the base parameters' units differ (kg·m and kg·m²).
    let norms: Vec<f64> = (0..n).map(|j| wm.column(j).norm()).collect();
    if norms.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return None;
    }
    let scaled = DMatrix::from_fn(m, n, |i, j| wm[(i, j)] / norms[j]);
    let svd = scaled.clone().svd(true, true);
    let condition = svd.singular_values.max() / svd.singular_values.min();
    let x = svd.solve(&rv, 0.0).ok()?;
    let theta = DVector::from_fn(n, |j, _| x[j] / norms[j]);
    let residual: Vec<f64> = (0..m)
        .map(|i| r[i] - (0..n).map(|j| rows[i][j] * theta[j]).sum::<f64>())
        .collect();
    let rss: f64 = residual
        .iter()
        .zip(weights)
        .map(|(e, w)| (e * w).powi(2))
        .sum();
    let dof = (m as f64 - n as f64).max(1.0);
    // (WᵀW)⁻¹ through the scaled normal matrix (better conditioned than WᵀW itself).
    let normal = scaled.transpose() * &scaled;
    let inv = normal.try_inverse()?;
    let cov = DMatrix::from_fn(n, n, |a, b| inv[(a, b)] / (norms[a] * norms[b])) * (rss / dof);
    Some(Fit {
        theta,
        cov,
        residual,
        condition,
    })
}

//! The device's excitation (`simulate --routine device-excitation`): with no patient at the
//! heel the device need not move at therapy speed, and at therapy speed (≤ 230°/min at the
//! knee, Q1/Q2 ≈ 0.015 rad/s) its inertias are not excited at all. The foot still follows the
//! heel slide's path of the set-up's leg (the device's workspace the patient sessions use),
//! one minimum-jerk move per stroke, but with the path's joint speed and acceleration limits
//! chosen among candidates, like the calibration routine ([`super::calibration`]), for the
//! smallest condition number of what `identify --device` fits: the generated
//! `knee_5bar::regressor` (its 11 base parameters, columns scaled to unit norm) along the
//! candidate's planned device reference at 100 Hz. A candidate whose planned Q1/Q2 speed
//! exceeds three quarters of the supervisor's joint speed limit is left out (the protective stop must
//! still have room to decelerate); the device's torques stay far inside the drives' (its
//! links weigh ≈ 0.24 kg: a few N·m at most).

use generated::knee_5bar as dev;
use nalgebra::DMatrix;
use serde::Serialize;

use super::IdentifyError;
use crate::model::LegModel;
use crate::patient::LegGeometry;
use crate::reference::device_reference;
use crate::routine::{TherapySettings, Trajectory};

/// Sampling period of the planned reference, s (the recording's rate).
const PERIOD_S: f64 = 0.01;
/// The share of the joint speed limit a candidate may plan up to.
const SPEED_SHARE: f64 = 0.75;
/// Path joint speeds (rad/s) and accelerations (rad/s²) tried.
const PATH_SPEEDS: [f64; 6] = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0];
const PATH_ACCELERATIONS: [f64; 2] = [4.0, 16.0];
/// Strokes (flex and extend) of one excitation.
const REPETITIONS: u32 = 6;

/// One candidate excitation and its figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExcitationCandidate {
    pub knee_deg: [f64; 2],
    pub path_speed_rad_s: f64,
    pub path_acceleration_rad_s2: f64,
    pub duration_s: f64,
    /// The planned reference's largest |q̇_a|, rad/s.
    pub peak_joint_speed_rad_s: f64,
    pub condition_number: f64,
}

/// The chosen excitation and every candidate considered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceExcitation {
    pub settings: TherapySettings,
    /// [speed rad/s, acceleration rad/s²] of the path's joints
    /// ([`crate::session::SessionSpec::unloaded_path_limits`]).
    pub path_limits: [f64; 2],
    pub chosen: ExcitationCandidate,
    pub candidates: Vec<ExcitationCandidate>,
}

/// The planned reference's condition number (column-scaled device base regressor), duration
/// and peak joint speed for `settings` at the path limits `[speed, acceleration]`.
pub fn device_excitation_condition<M: LegModel>(
    model: &M,
    settings: &TherapySettings,
    path_limits: [f64; 2],
) -> Result<(f64, f64, f64), IdentifyError> {
    let model_error = |e: String| IdentifyError::Model(e);
    let p = *model.leg_parameters();
    let geometry =
        LegGeometry::new(p.thigh_length, p.shank_length).map_err(|e| model_error(e.to_string()))?;
    let trajectory = Trajectory::plan_unloaded(settings, &geometry, path_limits[0], path_limits[1])
        .map_err(|e| model_error(e.to_string()))?;
    let d = dev::Params {};
    let mut rows: Vec<f64> = Vec::new();
    let mut peak: f64 = 0.0;
    let mut t = trajectory.start_time();
    while t <= trajectory.end_time() {
        let sample = trajectory
            .sample(t)
            .map_err(|e| model_error(e.to_string()))?;
        let r = device_reference(model, &sample).map_err(|e| model_error(e.to_string()))?;
        peak = peak.max(r.qd_a[0].abs()).max(r.qd_a[1].abs());
        let q = [r.q[0], r.q[1], r.q[2], r.q[3]];
        let y =
            dev::regressor(&d, &q, &r.qd_a, &r.qdd_a).map_err(|e| model_error(e.to_string()))?;
        for row in y {
            rows.extend(row.iter());
        }
        t += PERIOD_S;
    }
    let m = DMatrix::from_row_slice(rows.len() / dev::NB, dev::NB, &rows);
    let norms: Vec<f64> = (0..dev::NB).map(|j| m.column(j).norm()).collect();
    if norms.iter().any(|n| n.is_nan() || *n <= 0.0) {
        return Ok((f64::INFINITY, trajectory.duration(), peak));
    }
    let scaled = DMatrix::from_fn(m.nrows(), dev::NB, |i, j| m[(i, j)] / norms[j]);
    let sv = scaled.singular_values();
    Ok((sv.max() / sv.min(), trajectory.duration(), peak))
}

/// The device's excitation within the knee range `knee_deg` of the set-up's leg in `model`
/// (a [`crate::model::no_patient::NoPatient`]), planned Q1/Q2 speeds up to 0.75 of
/// `max_joint_speed` (rad/s): 0.75, the rest left for the protective stop's deceleration.
pub fn device_excitation<M: LegModel>(
    model: &M,
    knee_deg: [f64; 2],
    max_joint_speed: f64,
) -> Result<DeviceExcitation, IdentifyError> {
    let span = knee_deg[1] - knee_deg[0];
    let mut candidates = Vec::new();
    let mut best: Option<(ExcitationCandidate, TherapySettings)> = None;
    for (lo, hi) in [(0.0, 1.0), (0.0, 0.5), (0.5, 1.0), (0.25, 0.75)] {
        let range = [knee_deg[0] + lo * span, knee_deg[0] + hi * span];
        let settings = TherapySettings {
            knee_rom_deg: range,
            warm_up_cycles: 0,
            repetitions: REPETITIONS,
            pause_at_extension_s: 0.2,
            pause_at_flexion_s: 0.2,
            ..TherapySettings::heel_slide(range[1])
        };
        if settings.validate().is_err() {
            continue;
        }
        for speed in PATH_SPEEDS {
            for acceleration in PATH_ACCELERATIONS {
                let limits = [speed, acceleration];
                let Ok((condition, duration, peak)) =
                    device_excitation_condition(model, &settings, limits)
                else {
                    continue;
                };
                let c = ExcitationCandidate {
                    knee_deg: range,
                    path_speed_rad_s: speed,
                    path_acceleration_rad_s2: acceleration,
                    duration_s: duration,
                    peak_joint_speed_rad_s: peak,
                    condition_number: condition,
                };
                candidates.push(c);
                if peak <= SPEED_SHARE * max_joint_speed
                    && best
                        .as_ref()
                        .is_none_or(|(b, _)| condition < b.condition_number)
                {
                    best = Some((c, settings.clone()));
                }
            }
        }
    }
    let (chosen, settings) = best.ok_or_else(|| {
        IdentifyError::Model(format!(
            "no device excitation within knee {:.0}°–{:.0}° stays under {:.2} rad/s",
            knee_deg[0],
            knee_deg[1],
            SPEED_SHARE * max_joint_speed
        ))
    })?;
    Ok(DeviceExcitation {
        settings,
        path_limits: [chosen.path_speed_rad_s, chosen.path_acceleration_rad_s2],
        chosen,
        candidates,
    })
}

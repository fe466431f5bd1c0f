//! The calibration routine (`simulate --routine calibration`): a short heel slide, one
//! repetition without warm-up, chosen among knee ranges inside the patient's set range and
//! speeds inside the therapy limit for the smallest condition number of what `identify` will
//! fit: the identification regressor (the generated `regressor` times ∂θ_b/∂ψ, columns scaled)
//! stacked along the candidate's planned device reference (routine sample → heel → IK →
//! q, q̇_a, q̈_a, as the controller follows it) at 20 Hz. The heel slide is the exercise whose
//! heel stays pinned without the patient holding the knee, so every sample is usable.

use generated::knee_5bar_leg as leg;
use nalgebra::DMatrix;
use serde::Serialize;

use super::{IdentifyError, sensitivity};
use crate::model::LegModel;
use crate::patient::LegGeometry;
use crate::reference::device_reference;
use crate::routine::settings::SPEED_LIMITS_DEG_PER_MIN;
use crate::routine::{TherapySettings, Trajectory};

/// Sampling period of the planned reference, s.
const PERIOD_S: f64 = 0.05;

/// One candidate excitation and its condition number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    pub knee_deg: [f64; 2],
    pub speed_deg_per_min: f64,
    pub duration_s: f64,
    pub condition_number: f64,
}

/// The chosen routine and every candidate considered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub settings: TherapySettings,
    pub chosen: Candidate,
    pub candidates: Vec<Candidate>,
}

/// The condition number of the column-scaled identification regressor along `settings`'
/// planned trajectory for the leg of `model`.
pub fn excitation_condition<M: LegModel>(
    model: &M,
    settings: &TherapySettings,
) -> Result<(f64, f64), IdentifyError> {
    let p: leg::Params = *model.leg_parameters();
    let geometry = LegGeometry::new(p.thigh_length, p.shank_length)
        .map_err(|e| IdentifyError::Model(e.to_string()))?;
    let trajectory =
        Trajectory::plan(settings, &geometry).map_err(|e| IdentifyError::Model(e.to_string()))?;
    let a = sensitivity(&p);
    let mut rows: Vec<f64> = Vec::new();
    let mut t = trajectory.start_time();
    while t <= trajectory.end_time() {
        let sample = trajectory
            .sample(t)
            .map_err(|e| IdentifyError::Model(e.to_string()))?;
        let r =
            device_reference(model, &sample).map_err(|e| IdentifyError::Model(e.to_string()))?;
        let y = leg::regressor(&p, &r.q, &r.qd_a, &r.qdd_a)
            .map_err(|e| IdentifyError::Model(e.to_string()))?;
        for row in y {
            let w = a.transpose() * nalgebra::DVector::from_column_slice(&row);
            rows.extend(w.iter());
        }
        t += PERIOD_S;
    }
    let m = DMatrix::from_row_slice(rows.len() / 4, 4, &rows);
    let norms: Vec<f64> = (0..4).map(|j| m.column(j).norm()).collect();
    if norms.iter().any(|n| n.is_nan() || *n <= 0.0) {
        return Ok((f64::INFINITY, trajectory.duration()));
    }
    let scaled = DMatrix::from_fn(m.nrows(), 4, |i, j| m[(i, j)] / norms[j]);
    let sv = scaled.singular_values();
    Ok((sv.max() / sv.min(), trajectory.duration()))
}

/// The calibration routine for the leg of `model` within the knee range `knee_deg` and up to
/// `max_speed_deg_per_min`.
pub fn calibration<M: LegModel>(
    model: &M,
    knee_deg: [f64; 2],
    max_speed_deg_per_min: f64,
) -> Result<Calibration, IdentifyError> {
    let top = max_speed_deg_per_min.min(SPEED_LIMITS_DEG_PER_MIN.1);
    let span = knee_deg[1] - knee_deg[0];
    let mut candidates = Vec::new();
    let mut best: Option<(Candidate, TherapySettings)> = None;
    for lo in [0.0, 0.25, 0.5] {
        for hi in [1.0, 0.75] {
            let range = [knee_deg[0] + lo * span, knee_deg[0] + hi * span];
            if range[1] - range[0] < 0.25 * span {
                continue;
            }
            for speed in [0.5 * top, 0.75 * top, top] {
                let settings = TherapySettings {
                    knee_rom_deg: range,
                    speed_deg_per_min: speed.max(SPEED_LIMITS_DEG_PER_MIN.0),
                    warm_up_cycles: 0,
                    repetitions: 1,
                    pause_at_extension_s: 0.5,
                    pause_at_flexion_s: 0.5,
                    ..TherapySettings::heel_slide(range[1])
                };
                if settings.validate().is_err() {
                    continue;
                }
                let Ok((condition, duration)) = excitation_condition(model, &settings) else {
                    continue;
                };
                let c = Candidate {
                    knee_deg: range,
                    speed_deg_per_min: settings.speed_deg_per_min,
                    duration_s: duration,
                    condition_number: condition,
                };
                candidates.push(c);
                if best
                    .as_ref()
                    .is_none_or(|(b, _)| condition < b.condition_number)
                {
                    best = Some((c, settings));
                }
            }
        }
    }
    let (chosen, settings) = best.ok_or_else(|| {
        IdentifyError::Model(format!(
            "no heel slide within knee {:.0}°–{:.0}° could be planned for calibration",
            knee_deg[0], knee_deg[1]
        ))
    })?;
    Ok(Calibration {
        settings,
        chosen,
        candidates,
    })
}

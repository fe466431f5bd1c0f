//! A session's outputs on disk: `trajectory.csv` (the plant's state and the torques applied,
//! one row per recorded sample), `summary.json` (parameters, patient, routine, limits, what was
//! reached, peaks, events), and SVG figures (joint angles, hip and knee, torques, heel force,
//! the foot path over the workspace with the mechanism at a few poses).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::{Map, Value, json};
use thiserror::Error;

pub use crate::figures::{workspace_outline, write_figures};
use crate::model::{DeviceModel, LegModel};
use crate::patient::Patient;
use crate::plots::PlotError;
use crate::routine::TherapySettings;
use crate::session::{Record, SessionRun};
use crate::setup::Setup;

/// Why the outputs could not be written.
#[derive(Debug, Error)]
pub enum ReportError {
    #[error("cannot create {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("summary: {0}")]
    Json(#[from] serde_json::Error),
    #[error("figure: {0}")]
    Plot(#[from] PlotError),
}

/// The columns of `trajectory.csv`, in order, each with its unit in its name (`_rad`, `_rad_s`,
/// `_rad_s2`, `_nm`, `_m`, `_n`, `_j`, `_deg`, `_s`; `mode` and `phase_reference` are words).
/// The first 17 are the contract; the rest add the passive rates, the torques asked for and
/// applied at the motors, the heel force (plant and estimate, device frame), the knee torque,
/// the reference and the controller's mode, then what the encoders read (quantised, as the
/// drives and spring encoders report it: what identifies the springs' stiffness).
pub const CSV_COLUMNS: [&str; 41] = [
    "t_s",
    "q1_rad",
    "q2_rad",
    "q3_rad",
    "q4_rad",
    "rho1_rad",
    "rho2_rad",
    "qd1_rad_s",
    "qd2_rad_s",
    "qdd1_rad_s2",
    "qdd2_rad_s2",
    "tau_link1_nm",
    "tau_link2_nm",
    "foot_x_m",
    "foot_y_m",
    "hip_flexion_deg",
    "knee_flexion_deg",
    "qd3_rad_s",
    "qd4_rad_s",
    "rho1_dot_rad_s",
    "rho2_dot_rad_s",
    "tau_motor1_nm",
    "tau_motor2_nm",
    "tau_demand1_nm",
    "tau_demand2_nm",
    "heel_force_x_n",
    "heel_force_y_n",
    "heel_force_estimate_x_n",
    "heel_force_estimate_y_n",
    "knee_torque_nm",
    "ref_q1_rad",
    "ref_q2_rad",
    "ref_hip_flexion_deg",
    "ref_knee_flexion_deg",
    "energy_j",
    "mode",
    "phase_reference",
    "motor1_rad",
    "motor2_rad",
    "deflection1_rad",
    "deflection2_rad",
];

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `trajectory.csv`.
pub fn write_trajectory_csv(path: &Path, records: &[Record]) -> Result<(), ReportError> {
    let csv_error = |source| ReportError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(csv_error)?;
    w.write_record(CSV_COLUMNS).map_err(csv_error)?;
    for r in records {
        let reference = r.reference_patient_deg;
        let number = |v: f64| format!("{v:.9e}");
        let mut row: Vec<String> = vec![number(r.t)];
        row.extend(r.q.iter().map(|v| number(*v)));
        row.extend([r.qd[0], r.qd[1]].map(number));
        row.extend(r.qdd_a.map(number));
        row.extend(r.tau_link.map(number));
        row.extend(r.foot.map(number));
        row.push(number(r.hip_flexion_deg));
        row.push(number(r.knee_flexion_deg));
        row.extend([r.qd[2], r.qd[3], r.qd[4], r.qd[5]].map(number));
        row.extend(r.tau_motor.map(number));
        row.extend(r.tau_demand.map(number));
        row.extend(r.heel_force.map(number));
        row.extend(r.heel_force_estimate.map(number));
        row.push(number(r.knee_torque));
        row.extend(r.reference_q.map(number));
        match reference {
            Some([h, k]) => {
                row.push(number(h));
                row.push(number(k));
            }
            None => {
                row.push(String::new());
                row.push(String::new());
            }
        }
        row.push(number(r.energy));
        row.push(
            serde_json::to_value(r.mode)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default(),
        );
        row.push(
            if reference.is_some() {
                "routine"
            } else {
                "stop"
            }
            .to_string(),
        );
        row.extend(r.motor_angle.map(number));
        row.extend(r.deflection.map(number));
        w.write_record(&row).map_err(csv_error)?;
    }
    w.flush().map_err(io_error(path))?;
    Ok(())
}

/// The range [min, max] of `f` over the records (NaN-free).
fn range(records: &[Record], f: impl Fn(&Record) -> f64) -> [f64; 2] {
    records
        .iter()
        .map(f)
        .filter(|v| v.is_finite())
        .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
            [lo.min(v), hi.max(v)]
        })
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryInputs<'a> {
    pub patient: &'a Patient,
    pub settings: &'a TherapySettings,
    pub setup: &'a Setup,
    pub model_name: &'a str,
    /// The set-up's capacity check of this patient and routine.
    pub capacity: Option<&'a crate::capacity::Capacity>,
    /// The simulated patient's leg, when it differs from the model the controller used (the
    /// truth an identification is checked against).
    #[serde(skip)]
    pub simulated_patient: Option<&'a generated::knee_5bar_leg::Params>,
    /// What the controller's leg model is (the table, or an identification's file).
    pub model_source: &'a str,
    /// What the controller's device model is (the spec's, or an identification's file).
    pub device_source: &'a str,
    /// The simulated device's base parameters, when they differ from the controller's.
    #[serde(skip)]
    pub simulated_device: Option<&'a crate::model::device_params::DeviceParameters>,
}

/// Builds `summary.json`'s object.
pub fn summary_json<M: LegModel>(
    model: &M,
    run: &SessionRun,
    inputs: &SummaryInputs,
) -> Result<Value, ReportError> {
    let mut params = Map::new();
    for (name, value) in model.parameters() {
        params.insert(name, json!(value));
    }
    let l = &run.limits;
    let hip_reached = range(&run.records, |r| r.hip_flexion_deg);
    let knee_reached = range(&run.records, |r| r.knee_flexion_deg);
    let s = &run.stats;
    let mut out = Map::new();
    out.insert("model".into(), json!(inputs.model_name));
    out.insert("params".into(), Value::Object(params));
    out.insert("patient".into(), serde_json::to_value(inputs.patient)?);
    out.insert(
        "routine".into(),
        json!({
            "settings": inputs.settings,
            "knee": run.knee,
        }),
    );
    out.insert("setup".into(), serde_json::to_value(inputs.setup)?);
    // Which leg model the controller computed with, and the simulated patient's own when the
    // two differ.
    out.insert(
        "controller_model".into(),
        json!({"leg": inputs.model_source, "device": inputs.device_source, "params": "params"}),
    );
    // Whether a patient was strapped in, and which safety checks therefore did not apply
    // (not run, rather than passed).
    out.insert("patient_attached".into(), json!(l.patient_attached));
    out.insert(
        "safety_checks_not_applicable".into(),
        json!(l.not_applicable()),
    );
    if let Some(d) = inputs.simulated_device {
        let mut sim = Map::new();
        for (name, value) in generated::knee_5bar::BASE_PARAMETERS.iter().zip(d.base) {
            sim.insert((*name).into(), json!(value));
        }
        out.insert("simulated_device".into(), Value::Object(sim));
    }
    if let Some(p) = inputs.simulated_patient {
        use crate::model::LegPlacement;
        let mut sim = Map::new();
        for (name, value) in p.named() {
            sim.insert(name.into(), json!(value));
        }
        out.insert("simulated_patient".into(), Value::Object(sim));
    }
    if let Some(c) = inputs.capacity {
        out.insert("capacity".into(), serde_json::to_value(c)?);
    }
    out.insert(
        "rom_limits".into(),
        json!({
            "hip_deg": [l.hip_rom[0].to_degrees(), l.hip_rom[1].to_degrees()],
            "knee_deg": [l.knee_rom[0].to_degrees(), l.knee_rom[1].to_degrees()],
        }),
    );
    out.insert(
        "rom_reached".into(),
        json!({ "hip_deg": hip_reached, "knee_deg": knee_reached }),
    );
    out.insert(
        "peak_torques".into(),
        json!({
            "link_nm": s.peak_link_torque_nm,
            "motor_nm": s.peak_motor_torque_nm,
        }),
    );
    out.insert("peak_foot_force_n".into(), json!(s.peak_heel_force_n));
    out.insert(
        "peak_foot_force_estimate_n".into(),
        json!(s.peak_heel_force_estimate_n),
    );
    out.insert(
        "tracking".into(),
        json!({
            "max_error_rad": s.max_tracking_error_rad,
            "rms_error_rad": s.rms_tracking_error_rad,
            "max_patient_error_deg": s.max_patient_error_deg,
        }),
    );
    out.insert("events".into(), serde_json::to_value(&run.events)?);
    out.insert("final_mode".into(), serde_json::to_value(run.final_mode)?);
    out.insert("safety_limits".into(), serde_json::to_value(run.limits)?);
    out.insert("controller".into(), serde_json::to_value(run.controller)?);
    // The actuators the controller computed with, and the simulated springs when they differ
    // (the truth a stiffness identification is checked against).
    let mut sea = Map::new();
    sea.insert("controller".into(), serde_json::to_value(run.sea)?);
    if let Some(k) = run.plant_spring_stiffness {
        sea.insert("simulated_spring_stiffness_nm_per_rad".into(), json!(k));
    }
    out.insert("sea".into(), Value::Object(sea));
    out.insert("run".into(), serde_json::to_value(s)?);
    if let Some(f) = &run.plant_failure {
        out.insert("plant_failure".into(), json!(f));
    }
    // How it went: "completed", "stopped_held", "interrupted" or "failed", with the reasons.
    out.insert("outcome".into(), serde_json::to_value(&run.outcome)?);
    Ok(Value::Object(out))
}

/// Writes the CSV, the summary and the figures into `dir` (created if needed).
pub fn write_session<M: LegModel, D: DeviceModel>(
    dir: &Path,
    model: &M,
    device: &D,
    run: &SessionRun,
    inputs: &SummaryInputs,
    title: &str,
) -> Result<Vec<PathBuf>, ReportError> {
    fs::create_dir_all(dir).map_err(io_error(dir))?;
    let csv = dir.join("trajectory.csv");
    write_trajectory_csv(&csv, &run.records)?;
    let summary = dir.join("summary.json");
    let value = summary_json(model, run, inputs)?;
    let mut file = fs::File::create(&summary).map_err(io_error(&summary))?;
    file.write_all(serde_json::to_string_pretty(&value)?.as_bytes())
        .map_err(io_error(&summary))?;
    let mut written = vec![csv, summary];
    written.extend(crate::figures::write_session_figures(
        dir,
        model,
        device,
        run,
        Some(inputs.settings),
        title,
    )?);
    Ok(written)
}

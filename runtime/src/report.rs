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

use crate::model::{DeviceModel, LegModel, device_margin};
use crate::patient::Patient;
use crate::plots::{
    MechanismDrawing, PlotError, Pose, Series, TimeSeriesChart, write_mechanism_drawing,
    write_time_series,
};
use crate::routine::TherapySettings;
use crate::session::{Record, SessionRun};
use crate::setup::{Setup, device_within_limits};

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

/// The columns of `trajectory.csv`, in order. The first 17 are the contract; the rest add the
/// passive rates, the torques asked for and applied at the motors, the heel force (plant and
/// estimate), the knee torque, the reference and the controller's mode.
pub const CSV_COLUMNS: [&str; 37] = [
    "t",
    "q1",
    "q2",
    "q3",
    "q4",
    "rho1",
    "rho2",
    "qd1",
    "qd2",
    "qdd1",
    "qdd2",
    "tau_link1",
    "tau_link2",
    "foot_x",
    "foot_y",
    "hip_flexion_deg",
    "knee_flexion_deg",
    "qd3",
    "qd4",
    "rho1_dot",
    "rho2_dot",
    "tau_motor1",
    "tau_motor2",
    "tau_demand1",
    "tau_demand2",
    "heel_force_x",
    "heel_force_y",
    "heel_force_estimate_x",
    "heel_force_estimate_y",
    "knee_torque",
    "ref_q1",
    "ref_q2",
    "ref_hip_flexion_deg",
    "ref_knee_flexion_deg",
    "energy",
    "mode",
    "phase_reference",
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
        json!({"leg": inputs.model_source, "params": "params"}),
    );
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
    out.insert("run".into(), serde_json::to_value(s)?);
    if let Some(f) = &run.plant_failure {
        out.insert("plant_failure".into(), json!(f));
    }
    // How it went: "completed", "stopped_held", "interrupted" or "failed", with the reasons.
    out.insert("outcome".into(), serde_json::to_value(&run.outcome)?);
    Ok(Value::Object(out))
}

fn series(records: &[Record], name: &str, f: impl Fn(&Record) -> f64) -> Series {
    Series::new(name, records.iter().map(|r| (r.t, f(r))).collect())
}

fn reference_series(records: &[Record], name: &str, k: usize) -> Series {
    Series::new(
        name,
        records
            .iter()
            .filter_map(|r| r.reference_patient_deg.map(|p| (r.t, p[k])))
            .collect(),
    )
}

/// The mechanism's polylines at `q`: ground, both device chains, the leg.
fn pose_lines<M: LegModel>(model: &M, q: &[f64; 6]) -> Vec<Vec<(f64, f64)>> {
    let p = model.parameters();
    let get = |n: &str| p.iter().find(|(k, _)| k == n).map_or(f64::NAN, |(_, v)| *v);
    let (l1, l2, l5) = (get("L1"), get("L2"), get("L5"));
    let leg = model.leg_parameters();
    let foot = model.foot_position(q);
    let b1 = (l1 * q[0].cos(), l1 * q[0].sin());
    let b2 = (l5 + l2 * q[1].cos(), l2 * q[1].sin());
    let hip = model.hip();
    let knee = (
        hip[0] + leg.thigh_length * q[4].cos(),
        hip[1] + leg.thigh_length * q[4].sin(),
    );
    vec![
        vec![(0.0, 0.0), b1, (foot[0], foot[1])],
        vec![(l5, 0.0), b2, (foot[0], foot[1])],
        vec![(hip[0], hip[1]), knee, (foot[0], foot[1])],
        vec![(0.0, 0.0), (l5, 0.0)],
    ]
}

/// The foot's workspace in the device's working modes, inside the joint limits and with the
/// device margin ≥ 0.1, as a polygon around `centre` (radial search, 120 directions).
pub fn workspace_outline<D: DeviceModel>(device: &D, centre: [f64; 2]) -> Vec<(f64, f64)> {
    let modes = device.working_modes();
    let ok = |p: [f64; 2]| match device.foot_inverse_kinematics(&p, &modes) {
        Ok(q) => {
            device_within_limits(&q)
                && device_margin(&device.serial_measures(&q), device.parallel_measures(&q)[0])
                    >= 0.1
        }
        Err(_) => false,
    };
    if !ok(centre) {
        return Vec::new();
    }
    let mut out = Vec::new();
    for i in 0..120 {
        let a = std::f64::consts::TAU * f64::from(i) / 120.0;
        let (dx, dy) = (a.cos(), a.sin());
        let (mut lo, mut hi) = (0.0, 1.5);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if ok([centre[0] + mid * dx, centre[1] + mid * dy]) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        out.push((centre[0] + lo * dx, centre[1] + lo * dy));
    }
    out
}

/// Writes the SVG figures into `dir`; returns their paths.
pub fn write_figures<M: LegModel, D: DeviceModel>(
    dir: &Path,
    model: &M,
    device: &D,
    run: &SessionRun,
    title: &str,
) -> Result<Vec<PathBuf>, ReportError> {
    let r = &run.records;
    let mut written = Vec::new();
    let deg = f64::to_degrees;
    let path = dir.join("joint_angles.svg");
    write_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: device joints"),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            series: vec![
                series(r, "Q1", |x| deg(x.q[0])),
                series(r, "Q2", |x| deg(x.q[1])),
                series(r, "Q3", |x| deg(x.q[2])),
                series(r, "Q4", |x| deg(x.q[3])),
            ],
        },
    )?;
    written.push(path);
    let path = dir.join("hip_knee.svg");
    write_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: hip and knee flexion"),
            x_label: "time (s)".into(),
            y_label: "flexion (deg)".into(),
            series: vec![
                series(r, "hip", |x| x.hip_flexion_deg),
                series(r, "knee", |x| x.knee_flexion_deg),
                reference_series(r, "hip (routine)", 0),
                reference_series(r, "knee (routine)", 1),
            ],
        },
    )?;
    written.push(path);
    let path = dir.join("torques.svg");
    write_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: torques"),
            x_label: "time (s)".into(),
            y_label: "torque (N m)".into(),
            series: vec![
                // Motors first: their ripple (the stiff motor loop on quantised sensors) would
                // hide the spring torques the links feel.
                series(r, "motor Q1", |x| x.tau_motor[0]),
                series(r, "motor Q2", |x| x.tau_motor[1]),
                series(r, "spring Q1", |x| x.tau_link[0]),
                series(r, "spring Q2", |x| x.tau_link[1]),
                series(r, "knee (patient)", |x| x.knee_torque),
            ],
        },
    )?;
    written.push(path);
    let path = dir.join("heel_force.svg");
    write_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: force of the foot plate on the heel"),
            x_label: "time (s)".into(),
            y_label: "force (N)".into(),
            series: vec![
                series(r, "x", |x| x.heel_force[0]),
                series(r, "y", |x| x.heel_force[1]),
                series(r, "|F| estimated", |x| {
                    x.heel_force_estimate[0].hypot(x.heel_force_estimate[1])
                }),
            ],
        },
    )?;
    written.push(path);

    let foot_path: Vec<(f64, f64)> = r.iter().map(|x| (x.foot[0], x.foot[1])).collect();
    let centre = if foot_path.is_empty() {
        [0.8, -0.4]
    } else {
        let n = foot_path.len() as f64;
        [
            foot_path.iter().map(|p| p.0).sum::<f64>() / n,
            foot_path.iter().map(|p| p.1).sum::<f64>() / n,
        ]
    };
    let mut poses = Vec::new();
    if !r.is_empty() {
        // The start, the furthest flexion, and two in between.
        let furthest = r
            .iter()
            .enumerate()
            .max_by(|a, b| {
                (a.1.hip_flexion_deg + a.1.knee_flexion_deg)
                    .total_cmp(&(b.1.hip_flexion_deg + b.1.knee_flexion_deg))
            })
            .map_or(0, |(i, _)| i);
        for (label, i) in [
            ("start", 0),
            ("1/3", furthest / 3),
            ("2/3", 2 * furthest / 3),
            ("furthest", furthest),
        ] {
            let x = &r[i];
            poses.push(Pose {
                label: format!(
                    "{label}: t {:.1} s, hip {:.0}°, knee {:.0}°",
                    x.t, x.hip_flexion_deg, x.knee_flexion_deg
                ),
                polylines: pose_lines(model, &x.q),
            });
        }
    }
    let path = dir.join("foot_path.svg");
    write_mechanism_drawing(
        &path,
        &MechanismDrawing {
            title: format!("{title}: foot path over the workspace"),
            workspace_outline: workspace_outline(device, centre),
            foot_path,
            poses,
        },
    )?;
    written.push(path);
    Ok(written)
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
    written.extend(write_figures(dir, model, device, run, title)?);
    Ok(written)
}

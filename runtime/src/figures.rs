//! A simulated session's SVG figures, drawn for a clinician: joint angles, hip and knee
//! flexion, torques, heel force and the heel's path over the workspace. Each time series shows
//! the measurement over its dashed reference, the limit it must respect, the events that
//! changed the session (protective stop, reversal, quick stop) as labelled markers and the
//! routine's pauses shaded; torques show the link (spring) torque, what the leg feels, with the
//! motor torque as a light band behind it (its ripple is the stiff motor loop's, not the leg's).

use std::path::{Path, PathBuf};

use crate::model::{DeviceModel, LegModel, device_margin};
use crate::plots::{
    Annotations, Band, DeviceLegPose, EventMarker, HeelPathDrawing, LimitLine, PlotError, Series,
    TimeSeriesChart, TimeSpan, write_annotated_time_series, write_heel_path_drawing,
};
use crate::routine::TherapySettings;
use crate::safety::events::EventKind;
use crate::session::{Record, SessionRun};
use crate::setup::device_within_limits;
use crate::sim::devices::SensorConfig;

/// A pause shorter than this is not shaded (a quintic segment's rest-to-rest end is instantaneous).
const MIN_PAUSE_S: f64 = 0.5;
/// At most this many event markers a figure (a fault can log many protective-stop causes).
const MAX_MARKERS: usize = 8;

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

/// The events a clinician looks for, as markers: protective stops, reversals, quick stops.
fn event_markers(run: &SessionRun) -> Vec<EventMarker> {
    run.events
        .iter()
        .filter_map(|e| {
            let label = match e.kind {
                EventKind::ProtectiveStop => "protective stop",
                EventKind::ReverseOnLoad => "reversal (reverse on load)",
                EventKind::DriveQuickStop => "drive quick stop",
                EventKind::LegNotHeld => "leg not held",
                _ => return None,
            };
            Some(EventMarker {
                label: label.to_owned(),
                t: e.t,
            })
        })
        .take(MAX_MARKERS)
        .collect()
}

/// The routine's pauses: spans of at least [`MIN_PAUSE_S`] over which the routine's reference
/// stands still (its pauses at flexion and extension, and its rest at the end).
fn pauses(records: &[Record]) -> Vec<TimeSpan> {
    let mut spans = Vec::new();
    let mut push = |from: f64, to: f64| {
        if to - from >= MIN_PAUSE_S {
            spans.push(TimeSpan {
                label: "routine pause (reference at rest)".into(),
                start: from,
                end: to,
            });
        }
    };
    // The start and the reference of the stretch of records whose reference has not moved.
    let mut still: Option<(f64, [f64; 2])> = None;
    let mut last_t = 0.0;
    for r in records {
        let moved = match (still, r.reference_patient_deg) {
            (Some((_, p0)), Some(p)) => (p[0] - p0[0]).abs() + (p[1] - p0[1]).abs() > 1e-9,
            _ => true,
        };
        if moved {
            if let Some((t0, _)) = still {
                push(t0, last_t);
            }
            still = r.reference_patient_deg.map(|p| (r.t, p));
        }
        last_t = r.t;
    }
    if let Some((t0, _)) = still {
        push(t0, last_t);
    }
    spans
}

/// The mechanism at `q`: the device's polylines (both chains to the heel, the ground link) and
/// the leg's (hip, knee, heel).
fn pose_lines<M: LegModel>(model: &M, q: &[f64; 6]) -> DeviceLegPose {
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
    DeviceLegPose {
        label: String::new(),
        device: vec![
            vec![(0.0, 0.0), b1, (foot[0], foot[1])],
            vec![(l5, 0.0), b2, (foot[0], foot[1])],
            vec![(0.0, 0.0), (l5, 0.0)],
        ],
        leg: vec![vec![(hip[0], hip[1]), knee, (foot[0], foot[1])]],
    }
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

/// Writes the SVG figures into `dir`; returns their paths. Without the session's settings the
/// reverse-on-load threshold is not drawn.
pub fn write_figures<M: LegModel, D: DeviceModel>(
    dir: &Path,
    model: &M,
    device: &D,
    run: &SessionRun,
    title: &str,
) -> Result<Vec<PathBuf>, PlotError> {
    write_session_figures(dir, model, device, run, None, title)
}

/// Writes the SVG figures into `dir`, with the limits of the session's `settings`; returns
/// their paths.
pub fn write_session_figures<M: LegModel, D: DeviceModel>(
    dir: &Path,
    model: &M,
    device: &D,
    run: &SessionRun,
    settings: Option<&TherapySettings>,
    title: &str,
) -> Result<Vec<PathBuf>, PlotError> {
    let r = &run.records;
    let deg = f64::to_degrees;
    let markers = event_markers(run);
    let spans = pauses(r);
    let timeline = Annotations {
        markers: markers.clone(),
        spans: spans.clone(),
        ..Annotations::default()
    };
    let mut written = Vec::new();

    let path = dir.join("joint_angles.svg");
    write_annotated_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: device joints"),
            x_label: "time (s)".into(),
            y_label: "joint angle (deg)".into(),
            series: vec![
                series(r, "Q1", |x| deg(x.q[0])),
                series(r, "Q2", |x| deg(x.q[1])),
                series(r, "Q3", |x| deg(x.q[2])),
                series(r, "Q4", |x| deg(x.q[3])),
            ],
        },
        &Annotations {
            references: vec![
                series(r, "Q1 reference", |x| deg(x.reference_q[0])),
                series(r, "Q2 reference", |x| deg(x.reference_q[1])),
            ],
            ..timeline.clone()
        },
    )?;
    written.push(path);

    let path = dir.join("hip_knee.svg");
    let rom = |k: &str, lim: [f64; 2]| {
        [
            LimitLine {
                label: format!("{k} ROM min {:.0}°", deg(lim[0])),
                value: deg(lim[0]),
            },
            LimitLine {
                label: format!("{k} ROM max {:.0}°", deg(lim[1])),
                value: deg(lim[1]),
            },
        ]
    };
    write_annotated_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: hip and knee flexion"),
            x_label: "time (s)".into(),
            y_label: "flexion (deg)".into(),
            series: vec![
                series(r, "hip (measured)", |x| x.hip_flexion_deg),
                series(r, "knee (measured)", |x| x.knee_flexion_deg),
            ],
        },
        &Annotations {
            references: vec![
                reference_series(r, "hip (routine)", 0),
                reference_series(r, "knee (routine)", 1),
            ],
            limits: rom("hip", run.limits.hip_rom)
                .into_iter()
                .chain(rom("knee", run.limits.knee_rom))
                .collect(),
            ..timeline.clone()
        },
    )?;
    written.push(path);

    let path = dir.join("torques.svg");
    // The simulated device's drives (the capacity check's limit too).
    let drive_limit = SensorConfig::default().drive_torque_limit;
    write_annotated_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: torques"),
            x_label: "time (s)".into(),
            y_label: "torque at the joint (N m)".into(),
            series: vec![
                series(r, "link Q1 (spring)", |x| x.tau_link[0]),
                series(r, "link Q2 (spring)", |x| x.tau_link[1]),
                series(r, "knee (patient)", |x| x.knee_torque),
            ],
        },
        &Annotations {
            bands: vec![
                Band {
                    series: series(r, "motor Q1 (min–max)", |x| x.tau_motor[0]),
                    colour: 0,
                },
                Band {
                    series: series(r, "motor Q2 (min–max)", |x| x.tau_motor[1]),
                    colour: 1,
                },
            ],
            limits: vec![
                LimitLine {
                    label: format!("drive torque limit +{drive_limit:.0} N m"),
                    value: drive_limit,
                },
                LimitLine {
                    label: format!("drive torque limit −{drive_limit:.0} N m"),
                    value: -drive_limit,
                },
            ],
            ..timeline.clone()
        },
    )?;
    written.push(path);

    let path = dir.join("heel_force.svg");
    let mut limits = vec![LimitLine {
        label: format!(
            "heel force limit {:.0} N (|F|: protective stop)",
            run.limits.max_heel_force
        ),
        value: run.limits.max_heel_force,
    }];
    if let Some(s) = settings {
        limits.push(LimitLine {
            label: format!("reverse on load {:.0} N (load)", s.reverse_on_load_n),
            value: s.reverse_on_load_n,
        });
    }
    write_annotated_time_series(
        &path,
        &TimeSeriesChart {
            title: format!("{title}: force of the foot plate on the heel"),
            x_label: "time (s)".into(),
            y_label: "force on the heel, device frame (N): +x toward Q2's axis, +y up".into(),
            series: vec![
                series(r, "Fx (plant)", |x| x.heel_force[0]),
                series(r, "Fy (plant)", |x| x.heel_force[1]),
                series(r, "|F| (plant)", |x| x.heel_force[0].hypot(x.heel_force[1])),
                series(r, "|F| estimated", |x| {
                    x.heel_force_estimate[0].hypot(x.heel_force_estimate[1])
                }),
                series(r, "load: |F estimated − F expected|", |x| x.load),
            ],
        },
        &Annotations { limits, ..timeline },
    )?;
    written.push(path);

    let heel_path: Vec<(f64, f64)> = r.iter().map(|x| (x.foot[0], x.foot[1])).collect();
    let centre = if heel_path.is_empty() {
        [0.8, -0.4]
    } else {
        let n = heel_path.len() as f64;
        [
            heel_path.iter().map(|p| p.0).sum::<f64>() / n,
            heel_path.iter().map(|p| p.1).sum::<f64>() / n,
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
            poses.push(DeviceLegPose {
                label: format!(
                    "{label}: t {:.1} s, hip {:.0}°, knee {:.0}°",
                    x.t, x.hip_flexion_deg, x.knee_flexion_deg
                ),
                ..pose_lines(model, &x.q)
            });
        }
    }
    let path = dir.join("foot_path.svg");
    write_heel_path_drawing(
        &path,
        &HeelPathDrawing {
            title: format!("{title}: heel path over the workspace"),
            workspace_outline: workspace_outline(device, centre),
            heel_path,
            path_label: "heel path".into(),
            poses,
        },
    )?;
    written.push(path);
    Ok(written)
}

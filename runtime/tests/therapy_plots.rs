//! SVG figures: files are written, look like SVG, carry their text without system fonts, draw
//! the x–y figure to scale, are byte-for-byte deterministic, and refuse bad data.

use std::path::PathBuf;

use runtime::patient::PatientSpec;
use runtime::plots::{
    MechanismDrawing, PlotError, Pose, Series, TimeSeriesChart, mechanism_svg, time_series_svg,
    write_mechanism_drawing, write_time_series,
};
use runtime::routine::{TherapySettings, Trajectory};

fn out_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("therapy_plots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn session() -> (Trajectory, runtime::patient::LegGeometry) {
    let leg = PatientSpec::new(1.75, 75.0).build().unwrap().leg_geometry();
    let settings = TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 1,
        repetitions: 1,
        ..TherapySettings::heel_slide(110.0)
    };
    (Trajectory::plan(&settings, &leg).unwrap(), leg)
}

fn joint_chart() -> TimeSeriesChart {
    let (traj, _) = session();
    let n = 400;
    let samples: Vec<_> = (0..=n)
        .map(|i| {
            traj.sample(traj.duration() * f64::from(i) / f64::from(n))
                .unwrap()
        })
        .collect();
    let series = |name: &str, f: &dyn Fn(&runtime::routine::TrajectorySample) -> f64| {
        Series::new(name, samples.iter().map(|s| (s.time_s, f(s))).collect())
    };
    TimeSeriesChart {
        title: "Heel slide: hip and knee flexion".into(),
        x_label: "time (s)".into(),
        y_label: "angle (deg)".into(),
        series: vec![
            series("hip flexion", &|s| s.patient.position[0].to_degrees()),
            series("knee flexion", &|s| s.patient.position[1].to_degrees()),
            series("rho1", &|s| s.leg.position[0].to_degrees()),
        ],
    }
}

fn looks_like_svg(svg: &str) {
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("xmlns=\"http://www.w3.org/2000/svg\""));
    assert_eq!(svg.matches("<svg").count(), 1);
}

#[test]
fn time_series_file_is_written_with_its_text() {
    let chart = joint_chart();
    let path = out_dir().join("joints.svg");
    write_time_series(&path, &chart).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.len() > 2000, "{} bytes", svg.len());
    looks_like_svg(&svg);
    // One polyline per series (plus the legend's samples).
    assert!(svg.matches("<polyline").count() >= chart.series.len());
    // Text without system fonts: the backend writes <text> elements itself.
    for label in [
        "Heel slide: hip and knee flexion",
        "time (s)",
        "angle (deg)",
        "hip flexion",
        "knee flexion",
        "rho1",
    ] {
        assert!(
            svg.contains(&format!(">\n{label}\n</text>"))
                || svg.contains(&format!(">{label}</text>")),
            "missing text {label:?}"
        );
    }
    assert!(
        svg.matches("<text").count() > 10,
        "tick labels are drawn too"
    );
}

#[test]
fn figures_are_deterministic() {
    let chart = joint_chart();
    let a = time_series_svg(&chart).unwrap();
    let b = time_series_svg(&chart).unwrap();
    assert_eq!(a, b);
    let dir = out_dir();
    let (p1, p2) = (dir.join("det-1.svg"), dir.join("det-2.svg"));
    write_time_series(&p1, &chart).unwrap();
    write_time_series(&p2, &chart).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let drawing = leg_drawing();
    assert_eq!(
        mechanism_svg(&drawing).unwrap(),
        mechanism_svg(&drawing).unwrap()
    );
    // Different data, different figure.
    let mut other = chart.clone();
    other.series[0].points[3].1 += 1.0;
    assert_ne!(time_series_svg(&other).unwrap(), a);
}

#[test]
fn text_is_escaped() {
    let chart = TimeSeriesChart {
        title: "torques <Q1> & <Q2>".into(),
        x_label: "t".into(),
        y_label: "τ (N·m)".into(),
        series: vec![Series::new("τ1 < τmax", vec![(0.0, 1.0), (1.0, 2.0)])],
    };
    let svg = time_series_svg(&chart).unwrap();
    assert!(svg.contains("torques &lt;Q1&gt; &amp; &lt;Q2&gt;"));
    assert!(svg.contains("τ1 &lt; τmax"));
    assert!(!svg.contains("<Q1>"));
}

fn leg_drawing() -> MechanismDrawing {
    let (traj, leg) = session();
    let hip = [0.85, -0.45];
    let n = 200;
    let heel_at = |t: f64| {
        let s = traj.sample(t).unwrap();
        leg.knee_and_heel(hip, s.leg.position[0], s.leg.position[1])
    };
    let foot_path = (0..=n)
        .map(|i| {
            let (_, heel) = heel_at(traj.duration() * f64::from(i) / f64::from(n));
            (heel[0], heel[1])
        })
        .collect();
    // A square pose first: 0.3 m across and 0.3 m up, to check the scale.
    let mut poses = vec![Pose {
        label: "scale".into(),
        polylines: vec![vec![(0.0, 0.0), (0.3, 0.0), (0.3, 0.3)]],
    }];
    for (k, fraction) in [0.0, 0.15, 0.3].into_iter().enumerate() {
        let (knee, heel) = heel_at(traj.duration() * fraction);
        poses.push(Pose {
            label: format!("leg pose {k}"),
            polylines: vec![vec![
                (hip[0], hip[1]),
                (knee[0], knee[1]),
                (heel[0], heel[1]),
            ]],
        });
    }
    MechanismDrawing {
        title: "Heel slide over the workspace".into(),
        workspace_outline: vec![(-0.3, -0.6), (0.9, -0.6), (0.9, 0.4), (-0.3, 0.4)],
        foot_path,
        poses,
    }
}

fn circle_centres(svg: &str) -> Vec<(f64, f64)> {
    let attr = |tag: &str, name: &str| -> f64 {
        let start = tag.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        let end = start + tag[start..].find('"').unwrap();
        tag[start..end].parse().unwrap()
    };
    svg.split("<circle")
        .skip(1)
        .map(|tag| (attr(tag, "cx"), attr(tag, "cy")))
        .collect()
}

#[test]
fn mechanism_drawing_is_written_to_scale() {
    let drawing = leg_drawing();
    let path = out_dir().join("heel-slide-workspace.svg");
    write_mechanism_drawing(&path, &drawing).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    looks_like_svg(&svg);
    for label in ["workspace", "foot path", "leg pose 0", "x (m)", "y (m)"] {
        assert!(svg.contains(label), "missing {label:?}");
    }
    let circles = circle_centres(&svg);
    // One marker per joint of every pose: 3 for the scale pose, 3 per leg pose.
    assert_eq!(circles.len(), 3 + 3 * 3);
    let dx = (circles[1].0 - circles[0].0).abs();
    let dy = (circles[2].1 - circles[1].1).abs();
    assert!(dx > 50.0, "{dx} px for 0.3 m");
    assert!(
        (dx - dy).abs() <= 1.0,
        "x: {dx} px, y: {dy} px for the same 0.3 m"
    );
    assert_eq!(
        circles[0].1, circles[1].1,
        "a horizontal segment stays horizontal"
    );
}

#[test]
fn bad_data_is_refused_with_a_clear_error() {
    let mut chart = joint_chart();
    chart.series[1].points[7].1 = f64::NAN;
    let err = time_series_svg(&chart).unwrap_err();
    assert!(
        matches!(err, PlotError::NonFinite { index: 7, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("knee flexion"));

    let empty = TimeSeriesChart {
        series: vec![Series::new("nothing", vec![])],
        ..joint_chart()
    };
    assert!(matches!(
        time_series_svg(&empty),
        Err(PlotError::NoData { .. })
    ));

    let mut drawing = leg_drawing();
    drawing.poses[1].polylines[0][1].0 = f64::INFINITY;
    let err = mechanism_svg(&drawing).unwrap_err();
    assert!(err.to_string().contains("leg pose 0"), "{err}");

    let nowhere = out_dir().join("no-such-dir").join("x.svg");
    let err = write_time_series(&nowhere, &joint_chart()).unwrap_err();
    assert!(matches!(err, PlotError::Io { .. }));
    assert!(err.to_string().contains("no-such-dir"));
}

#[test]
fn many_series_and_a_flat_series_still_draw() {
    let series = (0..14)
        .map(|k| {
            Series::new(
                format!("Q{k}"),
                (0..50)
                    .map(|i| (f64::from(i) * 0.1, f64::from(k)))
                    .collect(),
            )
        })
        .collect();
    let chart = TimeSeriesChart {
        title: "flat".into(),
        x_label: "t (s)".into(),
        y_label: "rad".into(),
        series,
    };
    let svg = time_series_svg(&chart).unwrap();
    looks_like_svg(&svg);
    let single = TimeSeriesChart {
        series: vec![Series::new("one point", vec![(1.0, 1.0)])],
        ..chart
    };
    looks_like_svg(&time_series_svg(&single).unwrap());
}

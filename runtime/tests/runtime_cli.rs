//! The `knee-rehab` binary: `simulate` writes the CSV with the required columns, the summary with
//! the required keys and the SVG figures; `model --json` has its keys and takes negative pairs in
//! both argument forms; `configure` sets a patient up and refuses one outside the design range;
//! `bench --json` reports the generated functions and their numeric baseline, and one control
//! cycle (`controller/step`).

mod cli_common;

use cli_common::{bin, out_dir};

use std::process::Command;

use serde_json::Value;

/// The coordinate names of a shipped spec, in model order (actuated first).
fn spec_coordinates(file: &str) -> Vec<String> {
    let path = model_spec::shipped_specs_dir().join(file);
    let linkage = model_spec::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    linkage.coordinates().into_iter().map(|c| c.name).collect()
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{:?} failed: {}\n{}",
        cmd,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The required columns of `trajectory.csv` as the README documents them, the contract a
/// reader of the file relies on (the code's own list, `report::CSV_COLUMNS`, is what is checked).
fn required_columns() -> Vec<&'static str> {
    let readme = include_str!("../README.md");
    let marker = "the 17 required columns first: `";
    let start = readme.find(marker).expect(
        "runtime/README.md lists the required columns after `the 17 required columns first:`",
    ) + marker.len();
    let end = start
        + readme[start..]
            .find('`')
            .expect("the column list ends with a backtick");
    let columns: Vec<&str> = readme[start..end].split_whitespace().collect();
    assert_eq!(
        columns.len(),
        17,
        "runtime/README.md's required columns: {columns:?}"
    );
    columns
}

#[test]
fn simulate_writes_the_csv_the_summary_and_the_figures() {
    let dir = out_dir("cli_simulate");
    let stdout = run_ok(
        bin()
            .args([
                "simulate",
                "--routine",
                "knee-flexion",
                "--height",
                "1.90",
                "--mass",
                "80",
                "--knee-max",
                "50",
                "--reps",
                "1",
                "--warm-up",
                "0",
                "--speed",
                "230",
                "--pause",
                "0.5",
                "--quiet",
                "--out",
            ])
            .arg(&dir),
    );
    assert!(stdout.contains("outputs in"), "{stdout}");

    let mut csv = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
    let header: Vec<String> = csv.headers().unwrap().iter().map(str::to_owned).collect();
    let required = required_columns();
    assert_eq!(
        header[..required.len().min(header.len())],
        required,
        "trajectory.csv's first columns are not the required ones runtime/README.md lists"
    );
    let index = |c: &str| header.iter().position(|h| h == c).unwrap();
    let mut rows = 0;
    let mut last_t = -1.0;
    for row in csv.records() {
        let row = row.unwrap();
        for c in &required {
            let v: f64 = row[index(c)].parse().unwrap();
            assert!(v.is_finite(), "{c} = {v}");
        }
        let t: f64 = row[index("t_s")].parse().unwrap();
        assert!(t > last_t);
        last_t = t;
        // The patient angles are the leg coordinates in degrees.
        let rho1: f64 = row[index("rho1_rad")].parse().unwrap();
        let hip: f64 = row[index("hip_flexion_deg")].parse().unwrap();
        assert!((hip - (std::f64::consts::PI - rho1).to_degrees()).abs() < 1e-6);
        rows += 1;
    }
    assert!(rows > 1000, "{rows} rows");

    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "params",
        "patient",
        "routine",
        "rom_limits",
        "rom_reached",
        "peak_torques",
        "peak_foot_force_n",
        "events",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let params = summary["params"].as_object().unwrap();
    for p in [
        "L1",
        "L5",
        "x",
        "hip_y",
        "thigh_length",
        "shank_inertia",
        "L6",
        "hip_x",
    ] {
        assert!(params[p].as_f64().is_some(), "params lacks {p}");
    }
    for joint in ["hip_deg", "knee_deg"] {
        let r = summary["rom_limits"][joint].as_array().unwrap();
        assert_eq!(r.len(), 2);
        assert!(r[0].as_f64().unwrap() < r[1].as_f64().unwrap());
    }
    let reached = summary["rom_reached"]["knee_deg"].as_array().unwrap();
    assert!(reached[1].as_f64().unwrap() > 49.5);
    let events = summary["events"].as_array().unwrap();
    assert!(!events.is_empty());
    for e in events {
        assert!(e["t"].as_f64().is_some() && e["kind"].is_string() && e["cause"].is_string());
    }
    assert!(events.iter().any(|e| e["kind"] == "session_end"));
    assert!(summary["peak_foot_force_n"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["patient"]["height_m"].as_f64().unwrap(), 1.90);

    for figure in [
        "joint_angles.svg",
        "hip_knee.svg",
        "torques.svg",
        "heel_force.svg",
        "foot_path.svg",
    ] {
        let svg = std::fs::read_to_string(dir.join(figure)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("</svg>"),
            "{figure}"
        );
    }
}

#[test]
fn model_prints_the_state_in_json_with_either_argument_form() {
    let a = run_ok(bin().args([
        "model", "--q", "0.3,-1.9", "--qd", "-0.3,0.5", "--qdd", "1,-2", "--json",
    ]));
    let b = run_ok(bin().args([
        "model",
        "--q=0.3,-1.9",
        "--qd=-0.3,0.5",
        "--qdd=1,-2",
        "--json",
    ]));
    assert_eq!(a, b);
    let v: Value = serde_json::from_str(&a).unwrap();
    for key in [
        "params",
        "coordinates",
        "q",
        "qd",
        "M",
        "h",
        "G",
        "tau",
        "closure_residual",
        "foot",
        "J_foot",
        "foot_force",
        "serial_measures",
        "parallel_measures",
    ] {
        assert!(v.get(key).is_some(), "model --json lacks {key}");
    }
    assert_eq!(
        v["coordinates"],
        serde_json::json!(spec_coordinates("knee_5bar_leg.toml")),
        "model --json's coordinates are the joints of model-spec/specs/knee_5bar_leg.toml"
    );
    assert_eq!(v["qd"][0].as_f64().unwrap(), -0.3);
    for r in v["closure_residual"].as_array().unwrap() {
        assert!(r.as_f64().unwrap().abs() < 1e-12);
    }
    // τ = M q̈ + h.
    let m = |i: usize, j: usize| v["M"][i][j].as_f64().unwrap();
    let h = |i: usize| v["h"][i].as_f64().unwrap();
    let tau = |i: usize| v["tau"][i].as_f64().unwrap();
    assert!((tau(0) - (m(0, 0) - 2.0 * m(0, 1) + h(0))).abs() < 1e-9);
    assert!((tau(1) - (m(1, 0) - 2.0 * m(1, 1) + h(1))).abs() < 1e-9);

    let d: Value = serde_json::from_str(&run_ok(bin().args([
        "model",
        "--q",
        "0.3,-1.9",
        "--device-only",
        "--json",
    ])))
    .unwrap();
    assert_eq!(
        d["coordinates"],
        serde_json::json!(spec_coordinates("knee_5bar.toml")),
        "model --device-only --json's coordinates are the joints of model-spec/specs/knee_5bar.toml"
    );
    assert!(d["foot_force"].is_null() && d.get("tau").is_none());
    // Not a pinned value: both sides are computed, from knee_5bar.toml and from
    // knee_5bar_leg.toml, which extends it and must leave the device's geometry alone.
    assert_eq!(
        d["foot"], v["foot"],
        "the device's foot at Q = (0.3, -1.9) differs between knee_5bar.toml (left) and \
         knee_5bar_leg.toml (right): does the leg spec override a device length?"
    );

    let bad = bin()
        .args(["model", "--q", "0.3", "--json"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("two numbers"));
}

#[test]
fn configure_places_a_patient_and_refuses_one_outside_the_range() {
    let s = run_ok(bin().args(["configure", "--height", "1.40", "--mass", "43"]));
    assert!(
        s.contains("placement: x =") && s.contains("reachable"),
        "{s}"
    );
    let v: Value = serde_json::from_str(&run_ok(bin().args([
        "configure",
        "--height",
        "1.90",
        "--mass",
        "80",
        "--json",
    ])))
    .unwrap();
    // The window is not a committed result of any command: it is where the geometry analysis
    // (tests/tests/device_geometry.rs) put a 1.90 m patient for knee_5bar.toml's L1–L5, joint
    // limits and hip height. A change of those moves the placement; review it and the window.
    let x = v["setup"]["x_m"].as_f64().unwrap();
    assert!(
        (0.5..0.65).contains(&x),
        "placement x = {x} m for 1.90 m, 80 kg outside 0.5–0.65 m: depends on \
         model-spec/specs/knee_5bar.toml's L1–L5 and joint limits and knee_5bar_leg.toml's hip_y"
    );
    let margin = v["setup"]["margin"].as_f64().unwrap();
    assert!(
        margin >= 0.3,
        "set-up margin {margin} < 0.3 for 1.90 m, 80 kg: depends on the same spec values"
    );
    let refused = bin()
        .args(["configure", "--height", "2.05", "--mass", "90"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("design range"));
}

#[test]
fn bench_reports_generated_and_baseline_ns_per_call() {
    let v: Value =
        serde_json::from_str(&run_ok(bin().args(["bench", "--json", "--budget-ms", "5"]))).unwrap();
    for f in [
        "knee_5bar/inverse_dynamics",
        "knee_5bar/forward_dynamics",
        "knee_5bar/foot_inverse_kinematics",
        "knee_5bar_leg/inverse_dynamics",
    ] {
        let g = v[f].as_f64().unwrap();
        let b = v[format!("baseline/{f}")].as_f64().unwrap();
        assert!(g > 0.0 && b > g, "{f}: {g} vs {b}");
    }
    // One whole control cycle of the default heel slide (no numeric baseline for it).
    assert!(v["controller/step"].as_f64().unwrap() > 0.0);
    assert!(v.get("baseline/controller/step").is_none());
}

/// The rows of `trajectory.csv` in `dir`, with the first and last `t_s`.
fn csv_rows(dir: &std::path::Path) -> (usize, f64, f64) {
    let mut csv = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
    let t = csv
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "t_s")
        .unwrap();
    let times: Vec<f64> = csv
        .records()
        .map(|r| r.unwrap()[t].parse().unwrap())
        .collect();
    (times.len(), times[0], times[times.len() - 1])
}

#[test]
fn sample_rate_sets_the_rows_of_the_csv_and_bad_rates_are_refused() {
    let short = [
        "simulate",
        "--routine",
        "knee-flexion",
        "--knee-max",
        "40",
        "--reps",
        "1",
        "--warm-up",
        "0",
        "--pause",
        "0.5",
        "--quiet",
    ];
    let mut rows = Vec::new();
    for (name, rate) in [("rate_default", None), ("rate_500", Some("500"))] {
        let dir = out_dir(name);
        let mut cmd = bin();
        cmd.args(short);
        if let Some(r) = rate {
            cmd.args(["--sample-rate", r]);
        }
        run_ok(cmd.arg("--out").arg(&dir));
        rows.push(csv_rows(&dir));
    }
    let (default_rows, t0, t1) = rows[0];
    let (fast_rows, u0, u1) = rows[1];
    // The same session, sampled at 100 Hz (the default) and at 500 Hz.
    assert!((t0 - u0).abs() < 1e-3 && (t1 - u1).abs() < 0.01, "{rows:?}");
    let expected = |hz: f64| (t1 - t0) * hz;
    assert!(
        (default_rows as f64 - expected(100.0)).abs() <= 2.0,
        "{default_rows} rows at 100 Hz over {} s",
        t1 - t0
    );
    assert!(
        (fast_rows as f64 - expected(500.0)).abs() <= 2.0,
        "{fast_rows} rows at 500 Hz over {} s",
        t1 - t0
    );

    for bad in ["0", "-5", "NaN", "inf", "2000"] {
        let out = bin()
            .args(short)
            .arg(format!("--sample-rate={bad}"))
            .arg("--out")
            .arg(out_dir("rate_bad"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "--sample-rate {bad} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--sample-rate") && err.contains("1000 Hz"),
            "--sample-rate {bad}: {err}"
        );
    }
}

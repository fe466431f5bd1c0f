//! The identification loop through the binary: `simulate --routine calibration` with a
//! patient away from the table, `identify --json` on its outputs, then `simulate --leg-params`
//! with that identification in the controller (the summary says which model was used); and
//! bad input to `identify`: a missing column, a non-number, unit-suffixed column names.

mod cli_common;

use cli_common::{bin, out_dir};

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn calibrate_identify_and_use_the_identified_leg() {
    let cal = out_dir("identify-cal");
    let (ok, stdout, stderr) = run(bin()
        .args([
            "simulate",
            "--routine",
            "calibration",
            "--thigh-mass",
            "5.6",
            "--shank-mass",
            "4.6",
            "--speed",
            "230",
            "--quiet",
            "--out",
        ])
        .arg(&cal));
    assert!(ok, "{stderr}");
    assert!(stdout.contains("calibration: knee"), "{stdout}");
    let s = summary(&cal);
    assert_eq!(s["simulated_patient"]["thigh_mass"].as_f64(), Some(5.6));
    assert!(
        s["controller_model"]["leg"]
            .as_str()
            .unwrap()
            .starts_with("anthropometric table")
    );
    let (ok, json, stderr) = run(bin().args(["identify", "--json", "--from"]).arg(&cal));
    assert!(ok, "{stderr}");
    let id: Value = serde_json::from_str(&json).unwrap();
    let thigh = id["thigh_mass_kg"]["value"].as_f64().unwrap();
    let shank = id["shank_mass_kg"]["value"].as_f64().unwrap();
    assert!(
        (thigh - 5.6).abs() < 0.01 && (shank - 4.6).abs() < 0.01,
        "{json}"
    );
    let file = cal.join("leg.json");
    std::fs::write(&file, &json).unwrap();

    let used = out_dir("identify-used");
    let (ok, _, stderr) = run(bin()
        .args([
            "simulate",
            "--routine",
            "knee-flexion",
            "--thigh-mass",
            "5.6",
            "--shank-mass",
            "4.6",
            "--reps",
            "1",
            "--warm-up",
            "0",
            "--speed",
            "230",
            "--quiet",
            "--leg-params",
        ])
        .arg(&file)
        .arg("--out")
        .arg(&used));
    assert!(ok, "{stderr}");
    let s = summary(&used);
    assert!(
        s["controller_model"]["leg"]
            .as_str()
            .unwrap()
            .starts_with("identified"),
        "{}",
        s["controller_model"]
    );
    assert!((s["params"]["thigh_mass"].as_f64().unwrap() - 5.6).abs() < 0.01);
}

/// A session directory holding `csv` as trajectory.csv and a valid summary.json.
fn session_with(name: &str, csv: &str) -> PathBuf {
    let dir = out_dir(name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("trajectory.csv"), csv).unwrap();
    let summary = r#"{"params": {"x": 0.5815, "hip_y": -0.45, "thigh_length": 0.4165,
        "shank_length": 0.4845, "thigh_mass": 6.5, "shank_mass": 3.965, "thigh_com": 0.1803,
        "shank_com": 0.2534, "thigh_inertia": 0.1179, "shank_inertia": 0.1197}}"#;
    std::fs::write(dir.join("summary.json"), summary).unwrap();
    dir
}

#[test]
fn bad_trajectories_are_refused_at_their_place() {
    let header = "t,q1,q2,q3,q4,rho1,rho2,qd1,qd2,tau_link1,tau_link2\n";
    let row = "0.0,0.5,-0.8,-2.0,1.0,2.9,0.3,0.0,0.0,1.0,2.0\n";
    let missing = session_with("identify-missing", "t,q1,q2\n0,0,0\n");
    let (ok, _, stderr) = run(bin().args(["identify", "--from"]).arg(&missing));
    assert!(!ok);
    assert!(
        stderr.contains("trajectory.csv:1") && stderr.contains("no column q3 or q3_rad"),
        "{stderr}"
    );

    let text = format!("{header}{row}{row}0.02,0.5,-0.8,-2.0,1.0,2.9,0.3,abc,0.0,1.0,2.0\n");
    let nan = session_with("identify-nan", &text);
    let (ok, _, stderr) = run(bin().args(["identify", "--from"]).arg(&nan));
    assert!(!ok);
    assert!(
        stderr.contains("trajectory.csv:4") && stderr.contains("column `qd1`"),
        "{stderr}"
    );

    // The unit-suffixed names are read the same (here: too little motion to identify).
    let suffixed = "t_s,q1_rad,q2_rad,q3_rad,q4_rad,rho1_rad,rho2_rad,qd1_rad_s,qd2_rad_s,tau_link1_nm,tau_link2_nm\n";
    let text = format!("{suffixed}{row}{row}{row}");
    let dir = session_with("identify-suffixed", &text);
    let (ok, _, stderr) = run(bin().args(["identify", "--from"]).arg(&dir));
    assert!(!ok);
    assert!(stderr.contains("does not excite"), "{stderr}");
}

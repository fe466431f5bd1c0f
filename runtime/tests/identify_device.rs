//! The device alone, through the binary: `simulate --routine device-excitation` (the device
//! controller `ControllerConfig::for_device_alone`, the excitation chosen by condition number,
//! `identify::excitation`) completes without a protective stop for the spec's links and for
//! links scaled by `--device-mass-scale` 0.8 and 1.25, and `identify --device --json` recovers
//! the scale in the dominant gravity parameter (Q1's first moment). Measured 2026-12-17: that
//! parameter within 1.0–2.4 % of the truth (tolerance 3 %); the inertias and the other first
//! moments are *not* recovered yet (errors up to 85 %, far beyond their standard errors): the
//! heel slide's path moves the device along one curve of (Q1, Q2) and its inertial torques
//! (≈ 0.02 N·m) are a few steps of the 20-bit deflection encoder (0.005 N·m). So `identify`
//! calls no estimate identified, only `consistent` (the session agrees with itself); the test
//! prints each base parameter against the simulated device (`DeviceParameters::scaled_links`)
//! (measured 2026-12-17: at scale 0.8 Q1's and Q2's first moments consistent, the second
//! 22 % off; at 1.25 none, Q1's first moment's halves 11 % apart).

mod cli_common;

use cli_common::{bin, out_dir};

use std::path::PathBuf;

use runtime::model::device_params::DeviceParameters;
use serde_json::Value;

fn excitation(name: &str, scale: Option<&str>) -> (PathBuf, Value) {
    let dir = out_dir(name);
    let mut cmd = bin();
    cmd.args(["simulate", "--routine", "device-excitation", "--quiet"]);
    if let Some(s) = scale {
        cmd.args(["--device-mass-scale", s]);
    }
    let out = cmd.arg("--out").arg(&dir).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    (dir, summary)
}

fn completed_without_stop(summary: &Value) {
    assert_eq!(summary["outcome"]["status"], "completed", "{summary:#}");
    let kinds: Vec<&str> = summary["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["session_start", "session_end"]);
}

#[test]
fn the_device_alone_completes_its_excitation() {
    let (_, summary) = excitation("device_alone_spec", None);
    completed_without_stop(&summary);
    assert_eq!(summary["patient_attached"], false);
}

#[test]
fn the_device_links_scale_is_identified_from_device_sessions() {
    let spec = DeviceParameters::spec().base;
    for (name, scale) in [("device_scale_080", 0.8), ("device_scale_125", 1.25)] {
        let (dir, summary) = excitation(name, Some(&scale.to_string()));
        completed_without_stop(&summary);
        let out = bin()
            .args(["identify", "--device", "--json", "--from"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let id: Value = serde_json::from_slice(&out.stdout).unwrap();
        let mx1 = id["base_parameters"][1]["value"].as_f64().unwrap();
        let truth = scale * spec[1];
        let error = (mx1 - truth).abs() / truth;
        println!(
            "scale {scale}: Q1 first moment {mx1:.6} against {truth:.6} ({:.2} %), condition {:.1}",
            100.0 * error,
            id["condition_number"].as_f64().unwrap()
        );
        assert!(error < 0.03, "scale {scale}: {mx1} against {truth}");
        let simulated = DeviceParameters::scaled_links([scale; 4]).unwrap().base;
        for (j, b) in id["base_parameters"].as_array().unwrap().iter().enumerate() {
            let value = b["value"].as_f64().unwrap();
            let off = (value - simulated[j]).abs();
            let scale_j = simulated[j].abs().max(0.01);
            println!(
                "  {:<68} {value:>11.6} truth {:>11.6} ({:.1} % of scale) spread {:.2e} {}",
                b["name"].as_str().unwrap(),
                simulated[j],
                100.0 * off / scale_j,
                b["spread"].as_f64().unwrap_or(f64::NAN),
                if b["consistent"] == true {
                    "consistent"
                } else {
                    "inconsistent"
                }
            );
        }
    }
}

//! Issue 16's device and spring identification: the springs' stiffness from simulated heel
//! slides whose springs differ from the nominal 800 N·m/rad (the controller keeps the nominal
//! ones), with noise on the recorded velocities; the device's parameter map at the spec; and
//! refusals: missing encoder columns, a patient's session given to `--device`, too little
//! motion. Through the binary (`simulate --spring-stiffness`, `identify --stiffness --json`).

mod cli_common;

use cli_common::{bin, out_dir};

use std::path::{Path, PathBuf};
use std::process::Command;

use runtime::identify::stiffness::{SpringData, fit_springs};
use runtime::identify::{IdentifyError, Trajectory, deflection_resolution_rad};
use runtime::model::device_params::{DeviceParameters, potential_energy};
use serde_json::Value;

fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// One heel slide at 230°/min with the simulated springs at `k`.
fn heel_slide(name: &str, k: Option<&str>) -> PathBuf {
    let dir = out_dir(name);
    let mut cmd = bin();
    cmd.args([
        "simulate",
        "--routine",
        "knee-flexion",
        "--reps",
        "1",
        "--warm-up",
        "0",
        "--speed",
        "230",
        "--quiet",
    ]);
    if let Some(k) = k {
        cmd.args(["--spring-stiffness", k]);
    }
    let (ok, _, stderr) = run(cmd.arg("--out").arg(&dir));
    assert!(ok, "{stderr}");
    dir
}

fn stiffness_json(dir: &Path) -> Value {
    let (ok, json, stderr) = run(bin()
        .args(["identify", "--stiffness", "--json", "--from"])
        .arg(dir));
    assert!(ok, "{stderr}");
    serde_json::from_str(&json).unwrap()
}

/// Adds uniform noise of ±`amplitude` rad/s to the recorded velocities (qd1, qd2) in place,
/// with a fixed-seed generator: the differentiated accelerations then carry it too.
fn add_velocity_noise(dir: &Path, amplitude: f64) {
    let path = dir.join("trajectory.csv");
    let mut reader = csv::Reader::from_path(&path).unwrap();
    let header = reader.headers().unwrap().clone();
    let cols: Vec<usize> = ["qd1_rad_s", "qd2_rad_s"]
        .iter()
        .map(|n| header.iter().position(|h| h == *n).unwrap())
        .collect();
    let mut state: u64 = 0x2545_F491_4F6C_DD1D;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut rows = Vec::new();
    for record in reader.records() {
        let mut row: Vec<String> = record.unwrap().iter().map(str::to_owned).collect();
        for &c in &cols {
            let v: f64 = row[c].parse().unwrap();
            row[c] = format!("{:.9e}", v + amplitude * uniform());
        }
        rows.push(row);
    }
    let mut w = csv::Writer::from_path(&path).unwrap();
    w.write_record(&header).unwrap();
    for r in rows {
        w.write_record(&r).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn perturbed_springs_are_identified_from_noisy_heel_slides() {
    for (name, k) in [
        ("springs-760-840", [760.0, 840.0]),
        ("springs-780-820", [780.0, 820.0]),
    ] {
        let dir = heel_slide(name, Some(&format!("{},{}", k[0], k[1])));
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            summary["sea"]["simulated_spring_stiffness_nm_per_rad"],
            serde_json::json!(k)
        );
        // Quantised encoders (the spring encoders' readings are what is fitted), then
        // ±0.01 rad/s on the velocities.
        let clean = stiffness_json(&dir);
        add_velocity_noise(&dir, 0.01);
        let noisy = stiffness_json(&dir);
        for (id, tolerance) in [(&clean, 1e-5), (&noisy, 5e-4)] {
            for (i, spring) in id["springs"].as_array().unwrap().iter().enumerate() {
                let got = spring["stiffness_nm_per_rad"]["value"].as_f64().unwrap();
                let se = spring["stiffness_nm_per_rad"]["std_error"]
                    .as_f64()
                    .unwrap();
                let rel = (got / k[i] - 1.0).abs();
                println!(
                    "{name} spring {i}: k = {got:.4} ± {se:.4} (true {}), error {:.2e}, residual {:.4} N·m",
                    k[i],
                    rel,
                    spring["residual_rms_nm"].as_f64().unwrap()
                );
                assert!(rel < tolerance, "{name} spring {i}: {got} vs {}", k[i]);
                assert_eq!(spring["nominal_nm_per_rad"].as_f64(), Some(800.0));
            }
        }
    }
}

#[test]
fn refusals_name_what_is_wrong() {
    let dir = heel_slide("springs-refusals", None);
    // A patient's session given to --device.
    let (ok, _, stderr) = run(bin().args(["identify", "--device", "--from"]).arg(&dir));
    assert!(!ok);
    assert!(stderr.contains("a session with a patient"), "{stderr}");
    // Missing encoder columns: the same file without deflection2_rad.
    let path = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let drop = header.iter().position(|h| *h == "deflection2_rad").unwrap();
    let cut: String = text
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(drop);
            cells.join(",") + "\n"
        })
        .collect();
    std::fs::write(&path, cut).unwrap();
    let (ok, _, stderr) = run(bin().args(["identify", "--stiffness", "--from"]).arg(&dir));
    assert!(!ok);
    assert!(
        stderr.contains("trajectory.csv:1") && stderr.contains("deflection1_rad"),
        "{stderr}"
    );
    let t = Trajectory::read(&path).unwrap();
    assert!(matches!(t.deflection(), Err(IdentifyError::Input { .. })));
}

#[test]
fn an_unexcited_spring_is_refused() {
    // A spring that barely deflects: its deflection spans under 20 encoder steps.
    let step = deflection_resolution_rad();
    let data = SpringData {
        deflection: (0..100)
            .map(|i| [0.03 + step * (i % 3) as f64, 0.01 * i as f64])
            .collect(),
        torque: (0..100).map(|i| [24.0, 8.0 * i as f64]).collect(),
    };
    let e = fit_springs(&data, [800.0; 2], step, "test".into()).unwrap_err();
    assert!(
        matches!(e, IdentifyError::SpringNotExcited { joint: "Q1", .. }),
        "{e}"
    );
    // Too few samples.
    let few = SpringData {
        deflection: data.deflection[..5].to_vec(),
        torque: data.torque[..5].to_vec(),
    };
    assert!(matches!(
        fit_springs(&few, [800.0; 2], step, "test".into()),
        Err(IdentifyError::NotExcited { usable: 5, .. })
    ));
}

#[test]
fn the_device_parameter_map_reproduces_the_generated_one() {
    use generated::knee_5bar as dev;
    let spec = DeviceParameters::spec();
    let unit = DeviceParameters::scaled_links([1.0; 4]).unwrap();
    for j in 0..dev::NB {
        assert!(
            (unit.base[j] - spec.base[j]).abs() <= 1e-15,
            "{}: {} vs {}",
            dev::BASE_PARAMETERS[j],
            unit.base[j],
            spec.base[j]
        );
    }
    // Every base parameter is linear in the links' standard parameters: a common scale
    // scales them all.
    let heavy = DeviceParameters::scaled_links([1.3; 4]).unwrap();
    for j in 0..dev::NB {
        assert!((heavy.base[j] - 1.3 * spec.base[j]).abs() <= 1e-15);
    }
    assert!(DeviceParameters::scaled_links([1.0, f64::NAN, 1.0, 1.0]).is_err());
    // V from the base parameters equals the generated potential energy on the closed loop.
    for qa in [[0.3, -0.9], [0.7, -1.4], [0.1, -0.5]] {
        let guess = [qa[0], qa[1], -1.5, 1.5];
        let q = dev::passive_coordinates(&dev::Params {}, &qa, &guess).unwrap();
        let v = dev::potential_energy(&dev::Params {}, &q);
        assert!((potential_energy(&q, &spec.base) - v).abs() <= 1e-12 * v.abs().max(1.0));
    }
}

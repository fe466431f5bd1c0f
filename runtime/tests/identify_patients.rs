//! Identification of known patients from simulated sessions: three patients whose simulated
//! segment masses are 12–25 % away from the anthropometric table the controller plans with
//! (`run_session_with_plant`), a heel slide each, the session written as the CLI writes it
//! (`trajectory.csv`) with a `summary.json` holding the set-up's (table) parameters, then read
//! back by `identify_session` and again with noise added to what was recorded: the actuated
//! angles quantised to the motor encoders' resolution through the gear (4096 × 4 counts per
//! motor turn, 100:1), the velocities with ±0.01 rad/s and the link torques with ±0.2 N·m of
//! uniform noise. The identified thigh and shank masses must be within the stated tolerances
//! of the simulated ones, and the table's values (what a fit that learnt nothing returns)
//! outside them. (A thigh heavier than the table by 12 % or more trips a protective stop within
//! 0.3 s of the start with the table's feed-forward: the lighter thighs here complete.)

use std::path::PathBuf;

use runtime::identify::{Trajectory, identify, identify_session};
use runtime::model::LegPlacement;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::report::write_trajectory_csv;
use runtime::routine::TherapySettings;
use runtime::session::{ProgressOnly, SessionSpec, run_session_with_plant};
use runtime::setup::{SetupTargets, place_patient};

/// Relative error allowed on the masses: without noise, and with the noise above.
const CLEAN: f64 = 1e-3;
const NOISY: f64 = 1e-2;

/// A small deterministic generator for the noise (uniform in ±1).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn directory(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("knee-rehab-identify-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn three_patients_are_identified_from_noisy_sessions() {
    // (height m, body mass kg, thigh mass factor, shank mass factor) of the simulated patient.
    let patients = [
        (1.60, 55.0, 0.85, 1.15),
        (1.85, 85.0, 0.88, 1.2),
        (1.50, 48.0, 0.8, 1.25),
    ];
    for (i, (height, mass, ft, fs)) in patients.into_iter().enumerate() {
        let patient = PatientSpec::new(height, mass).build().unwrap();
        let (_, table) = place_patient(&patient, &SetupTargets::default()).unwrap();
        let mut truth = table;
        truth.thigh_mass *= ft;
        truth.thigh_inertia *= ft;
        truth.shank_mass *= fs;
        truth.shank_inertia *= fs;
        truth.check().unwrap();
        let settings = TherapySettings {
            speed_deg_per_min: 230.0,
            warm_up_cycles: 0,
            repetitions: 1,
            pause_at_extension_s: 0.5,
            pause_at_flexion_s: 0.5,
            ..TherapySettings::heel_slide(110.0)
        };
        let spec = SessionSpec::new(settings);
        let run = run_session_with_plant(
            GeneratedLeg::new(table).unwrap(),
            GeneratedLeg::new(truth).unwrap(),
            GeneratedDevice::new(),
            &spec,
            &mut ProgressOnly(&mut |_, _| {}),
        )
        .unwrap();
        assert!(
            !run.outcome.failed(),
            "patient {i}: {:?}",
            run.outcome.reasons
        );
        let dir = directory(&i.to_string());
        write_trajectory_csv(&dir.join("trajectory.csv"), &run.records).unwrap();
        let params: serde_json::Map<String, serde_json::Value> = table
            .named()
            .into_iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect();
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string(&serde_json::json!({ "params": params })).unwrap(),
        )
        .unwrap();

        let clean = identify_session(&dir).unwrap();
        let mut traj = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
        let mut noise = Noise(0x1D + i as u64);
        let count = std::f64::consts::TAU / (4096.0 * 4.0 * 100.0);
        for k in 0..traj.t.len() {
            for j in 0..2 {
                traj.q[k][j] = (traj.q[k][j] / count).round() * count;
                traj.qd_a[k][j] += 0.01 * noise.next();
                traj.tau_link[k][j] += 0.2 * noise.next();
            }
        }
        let noisy = identify(&traj, &table).unwrap();
        std::fs::remove_dir_all(&dir).ok();

        for (label, id, tol) in [("clean", &clean, CLEAN), ("noisy", &noisy, NOISY)] {
            let et = (id.thigh_mass_kg.value - truth.thigh_mass).abs() / truth.thigh_mass;
            let es = (id.shank_mass_kg.value - truth.shank_mass).abs() / truth.shank_mass;
            println!(
                "patient {i} ({height} m, {mass} kg) {label}: thigh {:.3} ± {:.3} kg (true {:.3}, table {:.3}, error {:.2} %), shank {:.3} ± {:.3} kg (true {:.3}, table {:.3}, error {:.2} %), condition {:.1}, {} samples, residual RMS {:.3}/{:.3} N·m",
                id.thigh_mass_kg.value,
                id.thigh_mass_kg.std_error,
                truth.thigh_mass,
                table.thigh_mass,
                100.0 * et,
                id.shank_mass_kg.value,
                id.shank_mass_kg.std_error,
                truth.shank_mass,
                table.shank_mass,
                100.0 * es,
                id.condition_number,
                id.samples,
                id.residual_rms_nm[0],
                id.residual_rms_nm[1],
            );
            assert!(et <= tol, "patient {i} {label}: thigh mass off by {et:.3}");
            assert!(es <= tol, "patient {i} {label}: shank mass off by {es:.3}");
            // The table is far outside the tolerance: the fit has learnt the patient.
            assert!((table.thigh_mass - truth.thigh_mass).abs() / truth.thigh_mass > 2.0 * tol);
            assert!((table.shank_mass - truth.shank_mass).abs() / truth.shank_mass > 2.0 * tol);
            assert!(id.condition_number.is_finite() && id.thigh_mass_kg.std_error.is_finite());
        }
    }
}

/// The identified model in use: a patient lighter in the thigh and heavier in the shank than
/// the table, one heel slide with the table's model, the leg identified from it, the same
/// session again with the identified model in the controller. The heel-force estimate (what
/// reverse-on-load watches) is compared with the plant's heel force over the running samples.
#[test]
fn the_identified_model_improves_the_heel_force_estimate() {
    let patient = PatientSpec::new(1.70, 65.0).build().unwrap();
    let (_, table) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let mut truth = table;
    truth.thigh_mass *= 0.85;
    truth.thigh_inertia *= 0.85;
    truth.shank_mass *= 1.2;
    truth.shank_inertia *= 1.2;
    let settings = TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.5,
        pause_at_flexion_s: 0.5,
        ..TherapySettings::heel_slide(110.0)
    };
    let spec = SessionSpec::new(settings);
    let session = |model: generated::knee_5bar_leg::Params| {
        run_session_with_plant(
            GeneratedLeg::new(model).unwrap(),
            GeneratedLeg::new(truth).unwrap(),
            GeneratedDevice::new(),
            &spec,
            &mut ProgressOnly(&mut |_, _| {}),
        )
        .unwrap()
    };
    let heel_error = |run: &runtime::session::SessionRun| {
        run.records
            .iter()
            .filter(|r| r.mode == runtime::control::Mode::Running)
            .map(|r| {
                (r.heel_force_estimate[0] - r.heel_force[0])
                    .hypot(r.heel_force_estimate[1] - r.heel_force[1])
            })
            .fold(0.0, f64::max)
    };
    let with_table = session(table);
    assert!(!with_table.outcome.failed());
    let dir = directory("in-use");
    write_trajectory_csv(&dir.join("trajectory.csv"), &with_table.records).unwrap();
    let traj = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let id = identify(&traj, &table).unwrap();
    let identified = generated::knee_5bar_leg::Params {
        thigh_mass: id.params["thigh_mass"],
        shank_mass: id.params["shank_mass"],
        thigh_inertia: id.params["thigh_inertia"],
        shank_inertia: id.params["shank_inertia"],
        ..table
    };
    let with_identified = session(identified);
    assert!(!with_identified.outcome.failed());
    let (a, b) = (heel_error(&with_table), heel_error(&with_identified));
    let track =
        |r: &runtime::session::SessionRun| r.stats.max_tracking_error_rad.map(f64::to_degrees);
    println!(
        "heel-force estimate error (max over running samples): table {a:.2} N, identified {b:.2} N; max tracking error Q1/Q2: table {:?}°, identified {:?}°",
        track(&with_table),
        track(&with_identified)
    );
    assert!(b < a / 3.0, "identified {b} N against the table's {a} N");
}

/// The calibration routine is the best-conditioned of its candidates, inside the range and the
/// speed asked for, and its condition number is what `excitation_condition` computes for it.
#[test]
fn the_calibration_routine_is_the_best_conditioned_candidate() {
    use runtime::identify::calibration::{calibration, excitation_condition};
    let patient = PatientSpec::new(1.70, 65.0).build().unwrap();
    let (_, table) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let model = GeneratedLeg::new(table).unwrap();
    let c = calibration(&model, [20.0, 120.0], 230.0).unwrap();
    assert!(
        c.candidates.len() >= 10,
        "{} candidates",
        c.candidates.len()
    );
    let best = c
        .candidates
        .iter()
        .map(|k| k.condition_number)
        .fold(f64::INFINITY, f64::min);
    let worst = c
        .candidates
        .iter()
        .map(|k| k.condition_number)
        .fold(0.0, f64::max);
    println!(
        "calibration: knee {:?}° at {}°/min, {:.1} s, condition {:.2} (candidates {best:.2}–{worst:.2})",
        c.chosen.knee_deg,
        c.chosen.speed_deg_per_min,
        c.chosen.duration_s,
        c.chosen.condition_number
    );
    assert_eq!(c.chosen.condition_number, best);
    assert!(
        worst > 1.2 * best,
        "the choice matters: {best} against {worst}"
    );
    assert!(c.chosen.knee_deg[0] >= 20.0 && c.chosen.knee_deg[1] <= 120.0);
    assert!(c.chosen.speed_deg_per_min <= 230.0);
    assert!(c.settings.validate().is_ok());
    let (again, _) = excitation_condition(&model, &c.settings).unwrap();
    assert!((again - best).abs() <= 1e-12 * best);
}

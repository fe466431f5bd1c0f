//! Capacity at set-up (issue 12, item 1): before any motion, the torque each joint needs to hold
//! the leg anywhere on the routine's path and to move it through the routine is checked against
//! what the actuators give (the 110 N·m link-torque limit less 10 % for feedback); a patient the
//! device cannot serve is refused by `simulate` and `configure` with the limiting joint, angle
//! and torque, and offered the range it can hold; the accepted body-mass range follows from the
//! capacity (needs are exactly affine in body mass) and a patient just inside it runs without a
//! torque stop.

use std::process::Command;

use runtime::capacity::{Capacity, NeedKind, check_capacity, with_body_mass};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::SafetyLimits;
use runtime::safety::events::EventKind;
use runtime::session::{SessionSpec, run_session};
use runtime::setup::{SetupTargets, place_patient};

fn placed(height: f64, mass: f64) -> generated::knee_5bar_leg::Params {
    let patient = PatientSpec::new(height, mass).build().unwrap();
    place_patient(&patient, &SetupTargets::default()).unwrap().1
}

fn heel_slide() -> TherapySettings {
    TherapySettings {
        speed_deg_per_min: 120.0,
        ..TherapySettings::heel_slide(120.0)
    }
}

fn capacity(params: &generated::knee_5bar_leg::Params, mass: f64, s: &TherapySettings) -> Capacity {
    check_capacity(params, mass, s, &SafetyLimits::for_session(s, 0.001)).unwrap()
}

fn knee_rehab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
}

#[test]
fn heavy_patients_are_refused_with_the_limiting_joint_angle_and_torque() {
    for (height, mass) in [("1.90", "125"), ("1.70", "130")] {
        for command in [
            vec!["simulate", "--routine", "knee-flexion", "--quiet", "--out"],
            vec!["configure"],
        ] {
            let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("heavy");
            let mut cmd = knee_rehab();
            cmd.args(&command);
            if command[0] == "simulate" {
                cmd.arg(&dir);
            }
            let out = cmd
                .args(["--height", height, "--mass", mass])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(1),
                "{command:?} {height} {mass}: {stderr}"
            );
            for word in [
                "Q2 needs",
                "N·m to hold the leg at knee 20°",
                "hold fits for knee",
            ] {
                assert!(stderr.contains(word), "{command:?}: {stderr}");
            }
            // Nothing moved: no session was written.
            if command[0] == "simulate" {
                assert!(!dir.join("summary.json").exists());
            }
        }
    }
}

#[test]
fn the_offered_range_is_served() {
    let params = placed(1.70, 130.0);
    let c = capacity(&params, 130.0, &heel_slide());
    assert!(!c.ok);
    let limiting = c.limiting().unwrap();
    assert_eq!((limiting.joint, limiting.kind), (1, NeedKind::Hold));
    assert!(limiting.torque_nm > c.usable_nm);
    let [lo, hi] = c.servable_rom_deg.unwrap();
    assert!(
        lo > 20.0 && lo < 40.0 && (hi - 120.0).abs() < 1e-9,
        "{lo} {hi}"
    );
    let narrower = TherapySettings {
        knee_rom_deg: [lo.ceil(), 120.0],
        ..heel_slide()
    };
    let c = capacity(&params, 130.0, &narrower);
    assert!(c.ok, "{c:?}");
}

#[test]
fn needs_are_affine_in_body_mass_and_the_mass_range_is_the_capacitys_edge() {
    let params = placed(1.70, 65.0);
    let s = heel_slide();
    let c = capacity(&params, 65.0, &s);
    assert!(c.ok);
    let [_, hi] = c.body_mass_range_kg.unwrap();
    assert!((90.0..130.0).contains(&hi), "{hi}");
    // A third mass, computed directly, lies on the line through the two the check used.
    let at = |m: f64| capacity(&with_body_mass(&params, 65.0, m), m, &s);
    let (n1, n2, n3) = (
        c.hold[1].torque_nm,
        at(130.0).hold[1].torque_nm,
        at(97.5).hold[1].torque_nm,
    );
    assert!((n3 - 0.5 * (n1 + n2)).abs() < 1e-6 * n2, "{n1} {n2} {n3}");
    // Just inside the range fits, just outside does not.
    assert!(at(hi - 0.2).ok);
    assert!(!at(hi + 0.2).ok);
    // The body-mass range is the same whichever mass it was computed from.
    let [_, hi2] = at(100.0).body_mass_range_kg.unwrap();
    assert!((hi - hi2).abs() < 1e-6, "{hi} {hi2}");
}

#[test]
fn a_patient_at_the_capacity_edge_runs_without_a_torque_stop_and_a_light_one_too() {
    // The heel slide's worst hold is its 20° start: a few seconds cover it.
    for (height, mass) in [(1.70, None), (1.40, Some(43.0))] {
        let m = mass.unwrap_or_else(|| {
            let c = capacity(&placed(height, 65.0), 65.0, &heel_slide());
            c.body_mass_range_kg.unwrap()[1] - 1.0
        });
        let params = placed(height, m);
        assert!(capacity(&params, m, &heel_slide()).ok);
        let mut spec = SessionSpec::new(TherapySettings {
            warm_up_cycles: 0,
            repetitions: 1,
            ..heel_slide()
        });
        spec.max_duration_s = Some(6.0);
        let r = run_session(
            GeneratedLeg::new(params).unwrap(),
            GeneratedDevice::new(),
            &spec,
            &mut |_, _| {},
        )
        .unwrap();
        assert!(
            !r.events.iter().any(|e| e.kind == EventKind::ProtectiveStop),
            "{height} m {m} kg: {:?}",
            r.events
        );
        println!(
            "{height} m {m:.1} kg: peak spring torque {:.1} N·m",
            r.stats.peak_link_torque_nm[1]
        );
    }
}

//! Whole simulated sessions for the smallest, the default and the tallest patient, both routines
//! over their full range (straight-leg raise 0–60° with the knee held at 5°, heel slide 20–120°,
//! one repetition at the fastest setting, 230°/min): each completes without a protective stop,
//! tracks the routine, stays inside every joint and range-of-motion limit, and never commands a
//! non-finite torque.
//!
//! Tolerances (stated here, checked below):
//! - device joints Q1, Q2 against the reference: max error ≤ 0.25°;
//! - heel slide: hip and knee flexion against the routine ≤ 0.5°;
//! - straight-leg raise: hip ≤ 1.5°, knee ≤ 2.5°. The patient holds the knee with a stiffness
//!   (see `knee_joint`), so it bends ≈ 1.5–2° under the leg's weight while the device carries
//!   the leg: "knee extended within 5°" still holds (knee flexion stays in 0–5°);
//! - spring torques below the drive limit (120 N·m) and heel force below the supervisor's 300 N.

use runtime::control::Mode;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::EventKind;
use runtime::session::{SessionRun, SessionSpec, run_session};
use runtime::setup::{SetupTargets, place_patient};

fn run(height: f64, mass: f64, settings: TherapySettings) -> SessionRun {
    let patient = PatientSpec::new(height, mass).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let spec = SessionSpec::new(settings);
    run_session(
        GeneratedLeg::new(leg).unwrap(),
        GeneratedDevice::new(),
        &spec,
        &mut |_, _| {},
    )
    .unwrap()
}

fn fast(s: TherapySettings) -> TherapySettings {
    TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.5,
        pause_at_flexion_s: 0.5,
        ..s
    }
}

fn check(label: &str, r: &SessionRun, hip_tol: f64, knee_tol: f64) {
    let s = &r.stats;
    println!(
        "{label}: Q err {:.4}°/{:.4}° rms {:.4}°/{:.4}°, hip/knee err {:.2}°/{:.2}°, spring \
         {:.1}/{:.1} N·m, motor {:.1}/{:.1} N·m, heel {:.0} N, hip {:.1?}°, knee {:.1?}°, \
         {:.1} s simulated in {:.2} s",
        s.max_tracking_error_rad[0].to_degrees(),
        s.max_tracking_error_rad[1].to_degrees(),
        s.rms_tracking_error_rad[0].to_degrees(),
        s.rms_tracking_error_rad[1].to_degrees(),
        s.max_patient_error_deg[0],
        s.max_patient_error_deg[1],
        s.peak_link_torque_nm[0],
        s.peak_link_torque_nm[1],
        s.peak_motor_torque_nm[0],
        s.peak_motor_torque_nm[1],
        s.peak_heel_force_n,
        s.hip_range_deg,
        s.knee_range_deg,
        s.simulated_s,
        s.wall_s
    );
    assert!(r.plant_failure.is_none(), "{label}: {:?}", r.plant_failure);
    let stops: Vec<_> = r
        .events
        .iter()
        .filter(|e| !matches!(e.kind, EventKind::SessionStart | EventKind::SessionEnd))
        .collect();
    assert!(stops.is_empty(), "{label}: {stops:?}");
    assert_eq!(r.final_mode, Mode::Finished, "{label}");
    for i in 0..2 {
        assert!(
            s.max_tracking_error_rad[i].to_degrees() <= 0.25,
            "{label}: Q{} error {}°",
            i + 1,
            s.max_tracking_error_rad[i].to_degrees()
        );
        assert!(s.peak_link_torque_nm[i] < 120.0, "{label}: {s:?}");
    }
    assert!(s.max_patient_error_deg[0] <= hip_tol, "{label}: {s:?}");
    assert!(s.max_patient_error_deg[1] <= knee_tol, "{label}: {s:?}");
    assert_eq!(s.limit_crossings, 0, "{label}");
    assert_eq!(s.non_finite_commands, 0, "{label}");
    assert!(
        s.peak_heel_force_n < 300.0,
        "{label}: {}",
        s.peak_heel_force_n
    );
    for rec in &r.records {
        assert!(
            rec.tau_motor
                .iter()
                .chain(&rec.tau_link)
                .all(|v| v.is_finite()),
            "{label}: non-finite torque at {}",
            rec.t
        );
    }
}

fn patients() -> [(f64, f64); 3] {
    // BMI 22 at both ends of the design range, and the default patient.
    [(1.40, 43.0), (1.70, 65.0), (1.90, 80.0)]
}

#[test]
fn heel_slides_complete_for_patients_of_140_170_and_190_cm() {
    for (h, m) in patients() {
        let r = run(h, m, fast(TherapySettings::heel_slide(120.0)));
        check(&format!("heel slide {h} m"), &r, 0.5, 0.5);
        assert!(r.stats.knee_range_deg[1] > 119.5 && r.stats.knee_range_deg[0] > 19.5);
    }
}

#[test]
fn straight_leg_raises_complete_for_patients_of_140_170_and_190_cm() {
    for (h, m) in patients() {
        let r = run(h, m, fast(TherapySettings::straight_leg_raise(60.0)));
        check(&format!("leg raise {h} m"), &r, 1.5, 2.5);
        assert!(
            r.stats.hip_range_deg[1] > 58.5,
            "{:?}",
            r.stats.hip_range_deg
        );
        // Knee extended within 5°, never straight.
        let [lo, hi] = r.stats.knee_range_deg;
        assert!(lo > 1.0 && hi <= 5.0 + 1e-6, "knee {lo}..{hi}");
    }
}

#[test]
fn a_session_with_warm_up_and_repetitions_at_a_moderate_speed() {
    let settings = TherapySettings {
        speed_deg_per_min: 180.0,
        warm_up_cycles: 1,
        repetitions: 2,
        pause_at_extension_s: 1.0,
        pause_at_flexion_s: 1.0,
        ..TherapySettings::heel_slide(90.0)
    };
    let r = run(1.70, 65.0, settings);
    check("heel slide with warm-up", &r, 0.5, 0.5);
}

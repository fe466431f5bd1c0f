//! A whole routine on the co-simulated hardware: the simulator's plant in lock-step with two
//! simulated EPOS4s, two CiA 406 spring encoders and two BNO055s, every value going through
//! the real CANopen and I²C driver code. The default patient, straight-leg raise to 30°, one
//! repetition at 230°/min. Checked: no protective stop, the session finishes, and tracking of
//! Q1, Q2 within 0.25° (the simulator's own tolerance), compared with the simulator's figures.

use runtime::control::Mode;
use runtime::hardware::cosim::run_cosim;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::EventKind;
use runtime::session::{SessionSpec, run_session};
use runtime::setup::{SetupTargets, place_patient};

fn spec() -> (GeneratedLeg, SessionSpec) {
    let patient = PatientSpec::new(1.75, 75.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let settings = TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.3,
        pause_at_flexion_s: 0.3,
        ..TherapySettings::straight_leg_raise(30.0)
    };
    let mut spec = SessionSpec::new(settings);
    spec.settle_s = 0.3;
    (GeneratedLeg::new(leg).unwrap(), spec)
}

#[test]
fn leg_raise_runs_through_the_real_protocol_code() {
    let (leg, spec) = spec();
    let hw = run_cosim(leg, GeneratedDevice::new(), &spec, &[]).unwrap();
    let sim = run_session(leg, GeneratedDevice::new(), &spec, &mut |_, _| {}).unwrap();
    println!(
        "co-sim: Q err max {:.4}°/{:.4}° rms {:.4}°/{:.4}°, {} cycles, {:.1} s simulated in {:.2} s",
        hw.max_tracking_error_rad[0].to_degrees(),
        hw.max_tracking_error_rad[1].to_degrees(),
        hw.rms_tracking_error_rad[0].to_degrees(),
        hw.rms_tracking_error_rad[1].to_degrees(),
        hw.control_cycles,
        hw.simulated_s,
        hw.wall_s
    );
    let s = &sim.stats;
    println!(
        "simulator: Q err max {:.4}°/{:.4}° rms {:.4}°/{:.4}°, {} cycles",
        s.max_tracking_error_rad[0].to_degrees(),
        s.max_tracking_error_rad[1].to_degrees(),
        s.rms_tracking_error_rad[0].to_degrees(),
        s.rms_tracking_error_rad[1].to_degrees(),
        s.control_cycles
    );
    assert!(hw.plant_failure.is_none(), "{:?}", hw.plant_failure);
    let stops: Vec<_> = hw
        .events
        .iter()
        .filter(|e| !matches!(e.kind, EventKind::SessionStart | EventKind::SessionEnd))
        .collect();
    assert!(stops.is_empty(), "{stops:?}");
    assert!(hw.quick_stop.is_none(), "{:?}", hw.quick_stop);
    assert_eq!(hw.final_mode, Mode::Finished);
    for i in 0..2 {
        assert!(
            hw.max_tracking_error_rad[i].to_degrees() <= 0.25,
            "Q{} {}",
            i + 1,
            hw.max_tracking_error_rad[i].to_degrees()
        );
        // Within a factor of the simulator's own tracking (quantised torque, 1 rpm velocity).
        assert!(
            hw.rms_tracking_error_rad[i]
                <= 3.0 * s.rms_tracking_error_rad[i] + 0.02f64.to_radians(),
            "Q{}: co-sim rms {}° vs simulator {}°",
            i + 1,
            hw.rms_tracking_error_rad[i].to_degrees(),
            s.rms_tracking_error_rad[i].to_degrees()
        );
    }
}

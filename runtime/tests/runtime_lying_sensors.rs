//! Sensors that lie (issue 12, item 6), each faked by the simulated devices with their frames
//! still coming: a NaN or infinite value from any sensor stops in the cycle it arrives; a motor
//! encoder stuck at a plausible value is caught by the motor–spring torque balance (drive
//! torque against motor and spring encoders, 10 N·m) and quick-stops the drives; an IMU stuck
//! is caught against the encoders' kinematics (2° per IMU, or the 15 mm foot-closure residual);
//! a spring encoder stuck hides at most the balance's 10 N·m (0.7° of link angle at 800 N·m/rad)
//! before it is caught; both IMUs failing together; a fault during the stop's deceleration; and
//! no false alarm of the cross-checks in sessions without faults.

use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::cross_check::BALANCE_BOUND_NM;
use runtime::safety::events::{Event, EventKind};
use runtime::session::{Rig, SessionRun, SessionSpec, SessionStatus, run_session};
use runtime::setup::{SetupTargets, place_patient};
use runtime::sim::{FaultKind, ScheduledFault};

fn model() -> GeneratedLeg {
    let patient = PatientSpec::new(1.70, 65.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    GeneratedLeg::new(leg).unwrap()
}

fn short(settings: TherapySettings) -> TherapySettings {
    TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.3,
        pause_at_flexion_s: 0.3,
        ..settings
    }
}

fn run(faults: &[(f64, FaultKind)], max_s: f64) -> SessionRun {
    let mut s = SessionSpec::new(short(TherapySettings::heel_slide(90.0)));
    s.faults = faults
        .iter()
        .map(|&(at_s, fault)| ScheduledFault { at_s, fault })
        .collect();
    s.hold_after_stop_s = 1.5;
    s.max_duration_s = Some(max_s);
    let r = run_session(model(), GeneratedDevice::new(), &s, &mut |_, _| {}).unwrap();
    for e in &r.events {
        println!("{:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    r
}

fn stop(r: &SessionRun) -> &Event {
    r.events
        .iter()
        .find(|e| e.kind == EventKind::ProtectiveStop)
        .expect("a protective stop")
}

/// The knee at ≈ 66° at 20 s of the short heel slide: the springs hold there with the motors
/// braked, so a drive-side stop ends at rest too.
const AT: f64 = 20.0;

fn held(r: &SessionRun) {
    assert_eq!(
        r.outcome.status,
        SessionStatus::StoppedHeld,
        "{:?}",
        r.outcome
    );
    assert!(r.stats.non_finite_commands == 0);
}

#[test]
fn a_non_finite_value_from_any_sensor_stops_in_the_cycle_it_arrives() {
    for fault in [
        FaultKind::EncoderNonFinite {
            joint: 0,
            value: f64::NAN,
        },
        FaultKind::EncoderNonFinite {
            joint: 1,
            value: f64::NEG_INFINITY,
        },
        FaultKind::DeflectionNonFinite {
            joint: 1,
            value: f64::NAN,
        },
        FaultKind::ImuNonFinite {
            imu: 0,
            value: f64::NAN,
        },
        FaultKind::ImuNonFinite {
            imu: 1,
            value: f64::INFINITY,
        },
    ] {
        let r = run(&[(AT, fault)], AT + 4.0);
        let s = stop(&r);
        // The IMU's next sample is due within its 10 ms period; the encoders every cycle.
        let bound = match fault {
            FaultKind::ImuNonFinite { .. } => 0.011,
            _ => 0.0011,
        };
        assert!(s.t - AT <= bound, "{fault:?}: {}", s.t - AT);
        assert!(s.cause.contains("non-finite"), "{fault:?}: {}", s.cause);
        held(&r);
    }
}

#[test]
fn a_stuck_motor_encoder_with_live_frames_is_caught_by_the_torque_balance() {
    for joint in [0, 1] {
        let r = run(&[(AT, FaultKind::EncoderStuck { joint })], AT + 4.0);
        let s = stop(&r);
        assert!(s.t - AT <= 0.020, "Q{}: {}", joint + 1, s.t - AT);
        assert!(s.cause.contains("disagree"), "{}", s.cause);
        let quick = r
            .events
            .iter()
            .find(|e| e.kind == EventKind::DriveQuickStop)
            .expect("the drives quick-stop: the motor loop is blind");
        assert!(quick.cause.contains("motor encoder reads the same value"));
        assert!(quick.t - AT <= 0.020, "{}", quick.t - AT);
        held(&r);
    }
}

#[test]
fn a_stuck_imu_with_live_frames_is_caught_against_the_kinematics() {
    let r = run(&[(AT, FaultKind::ImuStuck { imu: 0 })], AT + 5.0);
    let s = stop(&r);
    assert!(s.t > AT);
    assert!(s.t - AT < 1.5, "{}", s.t - AT);
    assert!(s.cause.contains("IMU"), "{}", s.cause);
    held(&r);
}

#[test]
fn a_stuck_spring_encoder_hides_at_most_the_balance_bound() {
    // From 8 s (knee ≈ 27°, the spring torques changing fastest with the arch) to the end.
    let mut s = SessionSpec::new(short(TherapySettings::heel_slide(90.0)));
    s.faults = vec![ScheduledFault {
        at_s: 8.0,
        fault: FaultKind::DeflectionStuck { joint: 1 },
    }];
    s.hold_after_stop_s = 1.0;
    let mut rig = Rig::new(model(), GeneratedDevice::new(), &s).unwrap();
    let k = s.sea.stiffness;
    let bound = BALANCE_BOUND_NM / k;
    let mut worst: f64 = 0.0;
    while rig.world.time() < rig.end_planned && !rig.controller.mode().latched() {
        let report = rig.step().unwrap();
        let x = rig.world.plant().state();
        // The link angle the controller believes minus the true one.
        let error = (report.estimate.q[1] - x.qa[1]).abs();
        worst = worst.max(error);
    }
    println!(
        "worst link-angle error {:.3}° (bound {:.3}° + quantisation)",
        worst.to_degrees(),
        bound.to_degrees()
    );
    assert!(worst <= bound * 1.2 + 1e-4, "{worst} > {bound}");
}

#[test]
fn both_imus_failing_together_stop_within_the_imu_bound_and_both_are_recorded() {
    let r = run(
        &[
            (AT, FaultKind::ImuFailure { imu: 0 }),
            (AT, FaultKind::ImuFailure { imu: 1 }),
        ],
        AT + 4.0,
    );
    let s = stop(&r);
    assert!(s.t - AT <= 0.060, "{}", s.t - AT);
    for name in ["IMU L3", "IMU L4"] {
        assert!(
            r.events
                .iter()
                .any(|e| e.kind == EventKind::SensorTimeout && e.cause.contains(name)),
            "{name}"
        );
    }
    held(&r);
}

#[test]
fn a_drive_fault_during_the_stops_deceleration_is_recorded_and_the_leg_held() {
    // An IMU dropout latches a stop at ≈ AT + 0.04 s; its deceleration lasts ≥ 0.2 s; the
    // motor fault lands in it.
    let r = run(
        &[
            (AT, FaultKind::ImuDropout { imu: 0 }),
            (AT + 0.12, FaultKind::MotorFault { joint: 1 }),
        ],
        AT + 4.0,
    );
    let s = stop(&r).t;
    let quick = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::DriveQuickStop)
        .expect("the drive fault during the stop is recorded");
    assert!(quick.t > s && quick.t - (AT + 0.12) <= 0.002, "{}", quick.t);
    assert!(
        !r.events
            .iter()
            .any(|e| e.kind == EventKind::AtRest && e.t > quick.t),
        "the controller's deceleration ended with the drive fault"
    );
    held(&r);
}

#[test]
fn the_cross_checks_raise_no_false_alarm_in_sessions_without_faults() {
    for settings in [
        TherapySettings::heel_slide(120.0),
        TherapySettings::straight_leg_raise(60.0),
    ] {
        let s = SessionSpec::new(short(settings));
        let mut rig = Rig::new(model(), GeneratedDevice::new(), &s).unwrap();
        while rig.world.time() < rig.end_planned {
            rig.step().unwrap();
        }
        let peak = rig.controller.torque_balance_peak();
        println!("torque balance peak {peak:?} N·m");
        assert!(
            peak.iter().all(|p| *p <= 0.5 * BALANCE_BOUND_NM),
            "{peak:?}"
        );
        assert!(
            !rig.controller
                .events()
                .events()
                .iter()
                .any(|e| e.kind == EventKind::Plausibility)
        );
    }
}

//! Faults: a frozen or failing IMU, a late control cycle and a lost motor encoder each end the
//! session in a latched stop (the fault kinds of `simulate --fault` are in
//! `runtime_fault_kinds.rs`), recorded with its cause; a protective stop decelerates smoothly and
//! then holds the leg where it stopped (the springs keep carrying it: never zero torque); the
//! stop cannot be undone by starting again; a spasm makes the routine reverse to the extension
//! end instead.

use runtime::control::Mode;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::EventKind;
use runtime::session::{Rig, SessionSpec, run_session};
use runtime::setup::{SetupTargets, place_patient};
use runtime::sim::{FaultKind, ScheduledFault};

fn model() -> GeneratedLeg {
    let patient = PatientSpec::new(1.70, 65.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    GeneratedLeg::new(leg).unwrap()
}

fn heel_slide() -> TherapySettings {
    TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.5,
        pause_at_flexion_s: 0.5,
        ..TherapySettings::heel_slide(90.0)
    }
}

fn spec(faults: Vec<ScheduledFault>) -> SessionSpec {
    let mut s = SessionSpec::new(heel_slide());
    s.faults = faults;
    s.hold_after_stop_s = 2.0;
    s
}

fn first(events: &[runtime::safety::events::Event], kind: EventKind) -> Option<f64> {
    events.iter().find(|e| e.kind == kind).map(|e| e.t)
}

#[test]
fn a_frozen_imu_ends_in_a_latched_protective_stop_with_the_leg_held() {
    let fault_at = 4.0;
    let run = run_session(
        model(),
        GeneratedDevice::new(),
        &spec(vec![ScheduledFault {
            at_s: fault_at,
            fault: FaultKind::ImuFreeze { imu: 0 },
        }]),
        &mut |_, _| {},
    )
    .unwrap();
    for e in &run.events {
        println!("{:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    let timeout = first(&run.events, EventKind::SensorTimeout).expect("sensor timeout");
    let stop = first(&run.events, EventKind::ProtectiveStop).expect("protective stop");
    let rest = first(&run.events, EventKind::AtRest).expect("at rest");
    // 50 ms watchdog on a 10 ms sample period: detected within 70 ms of the freeze.
    assert!(
        timeout > fault_at + 0.04 && timeout < fault_at + 0.07,
        "{timeout}"
    );
    assert_eq!(stop, timeout);
    assert!(rest > stop && rest < stop + 1.0);
    assert!(
        run.events
            .iter()
            .any(|e| e.kind == EventKind::SensorTimeout && e.cause.contains("IMU L3"))
    );
    assert_eq!(run.final_mode, Mode::Stopped);
    assert!(first(&run.events, EventKind::SessionEnd).is_none());

    let after: Vec<_> = run.records.iter().filter(|r| r.t >= rest).collect();
    let before: Vec<_> = run.records.iter().filter(|r| r.t < stop).collect();
    assert!(after.len() > 150, "the hold was recorded");
    // Smooth deceleration: never faster than before the stop, and at rest afterwards.
    let speed = |r: &runtime::session::Record| r.qd[0].abs().max(r.qd[1].abs());
    let v_before = before.iter().map(|r| speed(r)).fold(0.0, f64::max);
    let v_stop = run
        .records
        .iter()
        .filter(|r| r.t >= stop)
        .map(speed)
        .fold(0.0, f64::max);
    assert!(v_stop <= 1.2 * v_before + 1e-3, "{v_stop} vs {v_before}");
    let last = after.last().unwrap();
    assert!(speed(last) < 1e-3, "still moving: {}", speed(last));
    // Held where it stopped: the heel moves less than 2 mm over the hold, the knee stays put.
    let heel0 = after[0].foot;
    for r in &after {
        let d = (r.foot[0] - heel0[0]).hypot(r.foot[1] - heel0[1]);
        assert!(d < 2e-3, "heel drifted {d} m at {}", r.t);
        assert!((r.knee_flexion_deg - after[0].knee_flexion_deg).abs() < 0.5);
    }
    // Carried, not released: the springs hold the leg's weight throughout.
    let holding = run.records.iter().filter(|r| r.t >= stop);
    for r in holding {
        assert!(
            r.tau_link[1].abs() > 10.0,
            "released at {}: {:?}",
            r.t,
            r.tau_link
        );
        assert!(r.tau_motor.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn a_failing_imu_and_a_lost_motor_encoder_are_caught_by_their_watchdogs() {
    let run = run_session(
        model(),
        GeneratedDevice::new(),
        &spec(vec![ScheduledFault {
            at_s: 2.0,
            fault: FaultKind::ImuFailure { imu: 1 },
        }]),
        &mut |_, _| {},
    )
    .unwrap();
    let timeout = first(&run.events, EventKind::SensorTimeout).unwrap();
    assert!(timeout > 2.0 && timeout < 2.07, "{timeout}");
    assert!(run.events.iter().any(|e| e.cause.contains("IMU L4")));
    assert_eq!(run.final_mode, Mode::Stopped);

    // Without a motor encoder nothing can be held by the loop: the drives quick-stop.
    let run = run_session(
        model(),
        GeneratedDevice::new(),
        &spec(vec![ScheduledFault {
            at_s: 2.0,
            fault: FaultKind::EncoderFreeze { joint: 0 },
        }]),
        &mut |_, _| {},
    )
    .unwrap();
    for e in &run.events {
        println!("{:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    let timeout = first(&run.events, EventKind::SensorTimeout).unwrap();
    assert!(timeout > 2.0 && timeout < 2.01, "{timeout}");
    let quick_stop = first(&run.events, EventKind::DriveQuickStop).expect("drive quick stop");
    // Recorded as the session's protective stop too, at the same instant.
    assert_eq!(
        first(&run.events, EventKind::ProtectiveStop),
        Some(quick_stop)
    );
    assert_eq!(run.final_mode, Mode::DriveStopped);
}

#[test]
fn a_late_control_cycle_stops_and_the_stop_cannot_be_restarted() {
    let mut rig = Rig::new(model(), GeneratedDevice::new(), &spec(Vec::new())).unwrap();
    for _ in 0..2000 {
        rig.step().unwrap();
    }
    assert_eq!(rig.controller.mode(), Mode::Running);
    // The loop misses 5 ms (the plant goes on).
    for _ in 0..5 {
        rig.world.advance().unwrap();
    }
    let report = rig.step().unwrap();
    assert!(report.mode.latched());
    let events = rig.controller.events().events().to_vec();
    let late = events
        .iter()
        .find(|e| e.kind == EventKind::Deadline)
        .unwrap();
    assert!(late.cause.contains("6.0 ms"), "{}", late.cause);
    for _ in 0..1500 {
        rig.step().unwrap();
    }
    assert_eq!(rig.controller.mode(), Mode::Stopped);
    // No automatic restart, and no restart on request either.
    let t = rig.world.time();
    let refused = rig.controller.start(&mut rig.io, t);
    assert!(refused.is_err());
    assert_eq!(rig.controller.mode(), Mode::Stopped);
    assert!(rig.controller.events().contains(EventKind::RestartRefused));
    for _ in 0..500 {
        let r = rig.step().unwrap();
        assert_eq!(r.mode, Mode::Stopped);
        assert!(r.motor_torque.is_some(), "the leg is still held");
    }
}

#[test]
fn a_spasm_reverses_the_routine_to_the_extension_end() {
    // An extensor spasm (the knee resisting flexion) building up to 25 N·m over a second and
    // lasting three, with the knee at about 65°; reversal above 100 N of unexpected heel force.
    let mut s = spec(vec![ScheduledFault {
        at_s: 20.0,
        fault: FaultKind::Spasm {
            knee_torque: -25.0,
            rise_s: 1.0,
            duration_s: 3.0,
        },
    }]);
    s.settings.reverse_on_load_n = 100.0;
    let run = run_session(model(), GeneratedDevice::new(), &s, &mut |_, _| {}).unwrap();
    for e in &run.events {
        println!("{:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    let reversal = first(&run.events, EventKind::ReverseOnLoad).expect("reversal");
    assert!(reversal > 20.0 && reversal < 21.5, "{reversal}");
    assert!(first(&run.events, EventKind::ProtectiveStop).is_none());
    assert_eq!(run.final_mode, Mode::Finished);
    // It went back: the knee ends at the extension end, having flexed less than planned.
    let last = run.records.last().unwrap();
    assert!(
        (last.knee_flexion_deg - 20.0).abs() < 0.5,
        "{}",
        last.knee_flexion_deg
    );
    assert!(run.stats.knee_range_deg[1] < 89.0);
}

//! A stop that tells the truth (issue 12, items 2, 4 and 5): after a latched stop the leg is
//! watched, and a leg that is not held is an event with its figures and a failed session
//! (`summary.json` `outcome.status` "failed", exit status 3); a plant failure ends the session
//! with an event; every violation is recorded, also while the stop is latched, with only the
//! repeats of one violation under way collapsed, and what follows the stop says so; options
//! without a meaning (`--max-time` not a finite positive number, a fault the session never
//! reaches) are refused.

use std::process::Command;

use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::{Event, EventKind};
use runtime::safety::hold::HOLD_TOLERANCE_DEG;
use runtime::session::{SessionError, SessionRun, SessionSpec, SessionStatus, run_session};
use runtime::setup::{SetupTargets, place_patient};
use runtime::sim::{FaultKind, ScheduledFault};

fn model(height: f64, mass: f64) -> GeneratedLeg {
    let patient = PatientSpec::new(height, mass).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    GeneratedLeg::new(leg).unwrap()
}

fn short_heel_slide() -> TherapySettings {
    TherapySettings {
        speed_deg_per_min: 230.0,
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.3,
        pause_at_flexion_s: 0.3,
        ..TherapySettings::heel_slide(90.0)
    }
}

/// Which device: as built (motor and link-side brakes), or without its link-side brakes (the
/// motors' brakes alone holding through the springs: a stop that cannot always hold, to show
/// what the session then reports).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Device {
    AsBuilt,
    WithoutLinkBrakes,
}

fn run(
    device: Device,
    height: f64,
    mass: f64,
    faults: &[(f64, FaultKind)],
    max_s: f64,
) -> SessionRun {
    let mut s = SessionSpec::new(short_heel_slide());
    if device == Device::WithoutLinkBrakes {
        s.sim.sensors.link_brake_torque_limit = 0.0;
    }
    s.faults = faults
        .iter()
        .map(|&(at_s, fault)| ScheduledFault { at_s, fault })
        .collect();
    s.hold_after_stop_s = 1.5;
    s.max_duration_s = Some(max_s);
    let r = run_session(
        model(height, mass),
        GeneratedDevice::new(),
        &s,
        &mut |_, _| {},
    )
    .unwrap();
    for e in &r.events {
        println!("{:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    println!("{:?}", r.outcome);
    r
}

fn of_kind(events: &[Event], kind: EventKind) -> Vec<&Event> {
    events.iter().filter(|e| e.kind == kind).collect()
}

fn knee_rehab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
}

#[test]
fn a_heavy_patient_the_stop_cannot_hold_is_reported_dropped_and_failed() {
    // 1.90 m, 125 kg (refused at set-up; run anyway): the leg needs more than the 110 N·m
    // link-torque limit at the 20° start; the stop latches at once, and without link-side
    // brakes nothing can hold the leg, which falls to extension.
    let r = run(Device::WithoutLinkBrakes, 1.90, 125.0, &[], 3.0);
    assert_eq!(r.outcome.status, SessionStatus::Failed);
    let dropped = of_kind(&r.events, EventKind::LegNotHeld);
    // The controller sees it from its estimate, the session from the plant, with figures.
    assert!(dropped.len() >= 2, "{dropped:?}");
    assert!(
        dropped[0].cause.contains("knee 19.9° →"),
        "{}",
        dropped[0].cause
    );
    let at_rest = of_kind(&r.events, EventKind::AtRest)[0].t;
    assert!(dropped[0].t > at_rest && dropped[0].t < at_rest + 1.0);
    let plant = dropped
        .iter()
        .find(|e| e.cause.contains("(plant)"))
        .unwrap();
    assert!(plant.cause.contains("heel moved"), "{}", plant.cause);
    let h = r.outcome.hold.unwrap();
    assert!(h.max_drift_deg > 10.0, "{h:?}");
    assert!(h.final_deg[1] < 2.0, "{h:?}");
    // The plant failure is an event and a reason, not a footnote.
    assert!(r.plant_failure.is_some());
    let failure = of_kind(&r.events, EventKind::SimulationFailure);
    assert_eq!(failure.len(), 1);
    assert!(
        r.outcome
            .reasons
            .iter()
            .any(|x| x.contains("simulation failed"))
    );
    assert!(r.outcome.reasons.iter().any(|x| x.contains("leg not held")));
}

#[test]
fn a_held_stop_is_not_a_failure_and_its_hold_figures_say_so() {
    // A motor fault at a knee of ≈ 66° (the springs against the braked motors hold there).
    let r = run(
        Device::AsBuilt,
        1.70,
        65.0,
        &[(20.0, FaultKind::MotorFault { joint: 0 })],
        25.0,
    );
    assert_eq!(
        r.outcome.status,
        SessionStatus::StoppedHeld,
        "{:?}",
        r.outcome
    );
    let h = r.outcome.hold.unwrap();
    assert!(h.max_drift_deg <= HOLD_TOLERANCE_DEG, "{h:?}");
    assert!(r.outcome.final_speed_rad_s <= 0.05);
    assert!(of_kind(&r.events, EventKind::LegNotHeld).is_empty());
    // A drive that cannot be read leaves its motor on the brake: the estimate keeps the last
    // motor angle, so no phantom speed or loop failure follows the fault.
    for kind in [EventKind::SpeedLimit, EventKind::ModelError] {
        assert!(of_kind(&r.events, kind).is_empty(), "{kind:?}");
    }
}

#[test]
fn the_outcome_follows_the_plants_truth_for_drive_faults_near_extension() {
    // A motor fault and a CAN timeout at a knee of ≈ 25° (6 s into the short heel slide):
    // whatever the device does there, failed exactly when the plant's leg moved beyond the
    // tolerance after coming to rest, or was still moving at the end.
    for (device, fault) in [
        (
            Device::WithoutLinkBrakes,
            FaultKind::MotorFault { joint: 0 },
        ),
        (Device::WithoutLinkBrakes, FaultKind::CanTimeout),
        (Device::AsBuilt, FaultKind::MotorFault { joint: 0 }),
        (Device::AsBuilt, FaultKind::CanTimeout),
    ] {
        let r = run(device, 1.70, 65.0, &[(6.0, fault)], 12.0);
        let h = r.outcome.hold.unwrap();
        let moved = h.max_drift_deg > HOLD_TOLERANCE_DEG || r.outcome.final_speed_rad_s > 0.05;
        assert_eq!(r.outcome.failed(), moved, "{fault:?}: {:?}", r.outcome);
        assert_eq!(
            !of_kind(&r.events, EventKind::LegNotHeld).is_empty(),
            h.max_drift_deg > HOLD_TOLERANCE_DEG,
            "{fault:?}"
        );
    }
}

#[test]
fn a_second_fault_during_a_latched_stop_is_recorded_and_repeats_collapse() {
    // An IMU dropout latches a stop (sensor timeout of IMU L3); 0.5 s later the spring
    // encoder of Q2 freezes: another sensor timeout, of another device, during the stop.
    let r = run(
        Device::AsBuilt,
        1.70,
        65.0,
        &[
            (30.0, FaultKind::ImuDropout { imu: 0 }),
            (30.5, FaultKind::DeflectionFreeze { joint: 1 }),
        ],
        34.0,
    );
    let timeouts = of_kind(&r.events, EventKind::SensorTimeout);
    let imu: Vec<_> = timeouts
        .iter()
        .filter(|e| e.cause.contains("IMU L3"))
        .collect();
    let deflection: Vec<_> = timeouts
        .iter()
        .filter(|e| e.cause.contains("deflection encoder Q2"))
        .collect();
    // The dropout goes on for the rest of the run: one event, not one per cycle.
    assert_eq!(imu.len(), 1, "{timeouts:?}");
    assert_eq!(deflection.len(), 1, "{timeouts:?}");
    assert!(deflection[0].t > 30.5 && deflection[0].t < 30.5 + 0.02);
    // What follows the stop says that it does.
    let stop = of_kind(&r.events, EventKind::ProtectiveStop)[0].t;
    for e in &r.events {
        if e.t > stop
            && !matches!(
                e.kind,
                EventKind::AtRest | EventKind::LegNotHeld | EventKind::DriveQuickStop
            )
        {
            assert!(e.cause.contains("during the stop latched at"), "{e:?}");
        }
    }
    assert_eq!(of_kind(&r.events, EventKind::ProtectiveStop).len(), 1);
}

#[test]
fn options_without_a_meaning_are_refused() {
    let mut s = SessionSpec::new(short_heel_slide());
    for max in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
        s.max_duration_s = Some(max);
        let e = run_session(
            model(1.70, 65.0),
            GeneratedDevice::new(),
            &s,
            &mut |_, _| {},
        );
        assert!(matches!(e, Err(SessionError::Options(_))), "{max}");
    }
    s.max_duration_s = Some(10.0);
    s.faults = vec![ScheduledFault {
        at_s: 12.0,
        fault: FaultKind::CanTimeout,
    }];
    let e = run_session(
        model(1.70, 65.0),
        GeneratedDevice::new(),
        &s,
        &mut |_, _| {},
    );
    assert!(
        matches!(&e, Err(SessionError::Options(m)) if m.contains("never be injected")),
        "{:?}",
        e.err()
    );

    for args in [
        vec!["--max-time", "nan"],
        vec!["--max-time=-1"],
        vec!["--max-time", "0"],
        vec!["--fault", "motor-fault@100000"],
    ] {
        let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("refused");
        let out = knee_rehab()
            .args(["simulate", "--routine", "knee-flexion", "--quiet"])
            .args(&args)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains("--max-time") || stderr.contains("never be injected"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn the_cli_reports_a_dropped_leg_as_failed_with_exit_status_3() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dropped");
    let _ = std::fs::remove_dir_all(&dir);
    let out = knee_rehab()
        .args([
            "simulate",
            "--routine",
            "knee-flexion",
            "--height",
            "1.90",
            "--mass",
            "125",
            "--max-time",
            "3",
            "--quiet",
            "--allow-over-capacity",
            "--no-link-brakes",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{stdout}");
    assert!(stdout.contains("FAILED"), "{stdout}");
    assert!(!stdout.contains("leg held at rest"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["outcome"]["status"], "failed");
    let events = summary["events"].as_array().unwrap();
    assert!(events.iter().any(|e| e["kind"] == "leg_not_held"));
    assert!(events.iter().any(|e| e["kind"] == "simulation_failure"));
    // The contract's keys are still there.
    for key in [
        "events",
        "final_mode",
        "plant_failure",
        "rom_reached",
        "run",
    ] {
        assert!(summary.get(key).is_some(), "{key}");
    }
}

//! The fault kinds of `knee-rehab simulate --fault KIND@T` (imu-dropout, encoder-glitch,
//! motor-fault, can-timeout, spasm), each on a short heel slide (20–90°, 230°/min, one
//! repetition) of the default patient (1.70 m, 65 kg): every one ends in a latched protective
//! stop recorded with a cause naming the fault, within a measured latency; the plant stays inside
//! the session's ROM limits and below the heel-force limit throughout; no non-finite torque
//! reaches a motor; the run goes on to rest; and the leg is held afterwards — by the controller
//! (stop profile, then hold, the springs carrying the leg) where the drives still act, by the
//! drives' quick stop and the motors' holding brakes (the springs against locked motors) where
//! they do not (motor-fault, can-timeout) or the leg does not follow the stop (spasm): the
//! link-side brakes then lock the joint outputs beside the springs.
//!
//! Measured stop latencies (fault → `protective_stop`, 1 kHz loop): imu-dropout 40 ms (the 50 ms
//! IMU watchdog, less the age of the last sample), encoder-glitch 0 ms (the same cycle: the jump
//! exceeds the plausible step), motor-fault and can-timeout 0 ms (the first failed read), spasm
//! 95 / 103 / 113 ms (35 N·m within 0.2 s at a knee of 66° / 76° / 87°: the knee's speed
//! crosses 20°/s). An encoder that stays implausible is given up after the 5 ms encoder timeout
//! (drive quick stop).
//!
//! Limits found before the link-side brakes (issue 12): with the motors alone on their brakes
//! the springs held the leg only from a knee of ≈ 26° on; nearer extension the leg's negative
//! gravity stiffness beat the locked springs and the knee was forced straight within ≈ 0.5 s,
//! and at a knee of ≈ 55° the drives' 120 N·m could not resist the 35 N·m spasm through the
//! leg's arch. Locking the joint outputs holds the leg anywhere (`tests/runtime_safe_state.rs`
//! sweeps every kind over both routines). The spasm's stop cause names what the supervisor
//! measures (the knee's speed): it cannot tell a spasm from other unexpected knee motion.

use std::process::Command;

use runtime::control::Mode;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::{Event, EventKind};
use runtime::session::{Record, Rig, SessionRun, SessionSpec, run_session};
use runtime::setup::{SetupTargets, place_patient};
use runtime::sim::devices::SensorConfig;
use runtime::sim::{FaultKind, ScheduledFault};

fn model() -> GeneratedLeg {
    let patient = PatientSpec::new(1.70, 65.0).build().unwrap();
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

const HOLD_S: f64 = 1.5;

fn run(fault: FaultKind, at_s: f64) -> SessionRun {
    let mut s = SessionSpec::new(short_heel_slide());
    s.faults = vec![ScheduledFault { at_s, fault }];
    // Long enough for a spasm to be over within the hold.
    s.hold_after_stop_s = match fault {
        FaultKind::Spasm { duration_s, .. } => HOLD_S + duration_s,
        _ => HOLD_S,
    };
    s.max_duration_s = Some(at_s + 5.0);
    run_session(model(), GeneratedDevice::new(), &s, &mut |_, _| {}).unwrap()
}

fn first(events: &[Event], kind: EventKind) -> Option<&Event> {
    events.iter().find(|e| e.kind == kind)
}

fn speed(r: &Record) -> f64 {
    r.qd[0].abs().max(r.qd[1].abs())
}

/// How the leg is held after the stop.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Held {
    /// The controller decelerates and holds (the drives act).
    ByController,
    /// The drives quick-stop and the motor brakes lock (nothing the loop can command).
    ByBrakes,
}

/// The checks common to every kind; returns the stop latency, s.
fn check(
    name: &str,
    fault: FaultKind,
    at_s: f64,
    cause_names: &[&str],
    latency_bound_s: f64,
    held: Held,
) -> f64 {
    let r = run(fault, at_s);
    for e in &r.events {
        println!("{name}: {:.3} {:?} {}", e.t, e.kind, e.cause);
    }
    assert!(r.plant_failure.is_none(), "{name}: {:?}", r.plant_failure);
    let stop = first(&r.events, EventKind::ProtectiveStop)
        .unwrap_or_else(|| panic!("{name}: no protective stop"));
    let latency = stop.t - at_s;
    assert!(
        (0.0..=latency_bound_s).contains(&latency),
        "{name}: latency {latency} s"
    );
    for word in cause_names {
        assert!(
            stop.cause.contains(word),
            "{name}: cause {:?} does not name {word:?}",
            stop.cause
        );
    }
    assert!(r.final_mode.latched(), "{name}: {:?}", r.final_mode);
    assert!(first(&r.events, EventKind::SessionEnd).is_none());

    // Limits from the trajectory records: the session's ROM (as the supervisor widens it) and
    // the heel-force limit, throughout; the statistics over every control cycle agree.
    let l = r.limits;
    let mut peak_force: f64 = 0.0;
    for x in &r.records {
        let hip = std::f64::consts::PI - x.q[4];
        assert!(
            (l.hip_rom[0]..=l.hip_rom[1]).contains(&hip),
            "{name}: hip {}° at {}",
            hip.to_degrees(),
            x.t
        );
        assert!(
            (l.knee_rom[0]..=l.knee_rom[1]).contains(&x.q[5]),
            "{name}: knee {}° at {}",
            x.knee_flexion_deg,
            x.t
        );
        let force = x.heel_force[0].hypot(x.heel_force[1]);
        peak_force = peak_force.max(force);
        assert!(
            force <= l.max_heel_force,
            "{name}: heel {force} N at {}",
            x.t
        );
        // Nothing non-finite ever reached a motor (or was demanded).
        assert!(
            x.tau_motor
                .iter()
                .chain(&x.tau_demand)
                .all(|v| v.is_finite()),
            "{name}: {:?} {:?} at {}",
            x.tau_motor,
            x.tau_demand,
            x.t
        );
    }
    assert_eq!(r.stats.limit_crossings, 0, "{name}");
    assert_eq!(r.stats.non_finite_commands, 0, "{name}");
    assert!(r.events.iter().all(|e| !e.cause.contains("not finite")));

    // The run went on to rest and a hold was recorded.
    let last = r.records.last().unwrap();
    assert!(last.t >= stop.t + HOLD_S, "{name}: ends at {}", last.t);
    assert!(speed(last) < 0.02, "{name}: still moving {}", speed(last));
    // Where the leg was finally held, and how far from there it was after the stop's
    // deceleration (a spasm pushes it off while it lasts).
    let settle_from = match fault {
        FaultKind::Spasm { duration_s, .. } => at_s + duration_s + 0.1,
        _ => stop.t + 0.5,
    };
    let rest_point = r.records.last().unwrap().foot;
    let pushed = r
        .records
        .iter()
        .filter(|x| x.t >= stop.t + 0.3)
        .map(|x| (x.foot[0] - rest_point[0]).hypot(x.foot[1] - rest_point[1]))
        .fold(0.0, f64::max);
    let settled: Vec<_> = r.records.iter().filter(|x| x.t >= settle_from).collect();
    assert!(settled.len() > 90, "{name}");
    let heel0 = settled[0].foot;
    let drift = settled
        .iter()
        .map(|x| (x.foot[0] - heel0[0]).hypot(x.foot[1] - heel0[1]))
        .fold(0.0, f64::max);
    // Carried, never released: the springs hold the leg's weight throughout the stop (a
    // spasm shares the load with them while it lasts, hence the sum).
    for x in r.records.iter().filter(|x| x.t >= stop.t) {
        assert!(
            x.tau_link[0].abs() + x.tau_link[1].abs() > 10.0,
            "{name}: released at {}: {:?}",
            x.t,
            x.tau_link
        );
    }
    match held {
        Held::ByController => {
            assert_eq!(r.final_mode, Mode::Stopped, "{name}");
            let rest = first(&r.events, EventKind::AtRest).expect("at rest");
            assert!(rest.t > stop.t && rest.t < stop.t + 1.0);
            assert!(first(&r.events, EventKind::DriveQuickStop).is_none());
            assert!(drift < 2e-3, "{name}: heel drifted {drift} m");
        }
        Held::ByBrakes => {
            // The loop can neither read nor command the drives: it asks both to quick-stop
            // (recorded), commands nothing more, and the brakes hold the motors.
            assert_eq!(r.final_mode, Mode::DriveStopped, "{name}");
            let qs = first(&r.events, EventKind::DriveQuickStop).expect("drive quick stop");
            assert_eq!(qs.t, stop.t);
            assert!(first(&r.events, EventKind::AtRest).is_none());
            assert!(drift < 3e-3, "{name}: heel drifted {drift} m");
        }
    }
    println!(
        "{name}: latency {:.1} ms, peak heel force {peak_force:.0} N, heel drift in the hold \
         {:.2} mm, largest distance from the final hold {:.1} mm",
        latency * 1e3,
        drift * 1e3,
        pushed * 1e3
    );
    if matches!(fault, FaultKind::Spasm { .. }) {
        // Locked by the brakes once the leg left the stop's reference by 1.5°: the heel stays
        // within a few millimetres (the brakes' give) through the spasm.
        assert!(pushed < 5e-3, "{name}: pushed {pushed} m");
    } else {
        assert!(pushed < 3e-3, "{name}: moved {pushed} m after rest");
    }
    latency
}

/// The knee is near 37° at 12 s into this routine, near 66° at 20 s.
const MID_SLIDE_S: f64 = 12.0;

#[test]
fn an_imu_dropout_stops_on_the_imu_watchdog() {
    let latency = check(
        "imu-dropout",
        FaultKind::ImuDropout { imu: 0 },
        MID_SLIDE_S,
        &["IMU L3", "timed out"],
        0.061,
        Held::ByController,
    );
    // The 50 ms watchdog counts from the last sample (up to one 10 ms period old).
    assert!(latency > 0.039, "{latency}");
}

#[test]
fn an_encoder_glitch_is_rejected_and_stops_in_the_same_cycle() {
    check(
        "encoder-glitch",
        FaultKind::ENCODER_GLITCH,
        MID_SLIDE_S,
        &["motor encoder Q1", "jumped"],
        0.0015,
        Held::ByController,
    );
}

#[test]
fn a_motor_fault_quick_stops_the_drives_and_the_brakes_hold() {
    let latency = check(
        "motor-fault",
        FaultKind::MotorFault { joint: 0 },
        MID_SLIDE_S,
        &["drive Q1", "fault state"],
        0.0015,
        Held::ByBrakes,
    );
    assert!(latency < 0.0015);
}

#[test]
fn a_can_timeout_quick_stops_the_drives_on_their_own_and_the_brakes_hold() {
    let r = run(FaultKind::CanTimeout, MID_SLIDE_S);
    // The master's quick-stop requests cannot reach a silent link: both fail, recorded.
    let qs = first(&r.events, EventKind::DriveQuickStop).unwrap();
    assert!(qs.cause.contains("quick stop failed on Q1"), "{}", qs.cause);
    assert!(qs.cause.contains("Q2: drive 1 (CAN)"), "{}", qs.cause);
    check(
        "can-timeout",
        FaultKind::CanTimeout,
        MID_SLIDE_S,
        &["CAN", "timed out"],
        0.0015,
        Held::ByBrakes,
    );
}

#[test]
fn a_strong_spasm_ends_in_a_protective_stop_not_only_a_reversal() {
    // 35 N·m of knee extension within 0.2 s at a knee of 66°: the knee is pushed faster than
    // the patient speed limit before the reverse on load (150 N for its persistence) acts. The
    // leg then does not follow the stop's deceleration (1.5°): the drives quick-stop onto their
    // motor and link-side brakes, which hold it through the rest of the spasm.
    let latency = check(
        "spasm",
        FaultKind::STRONG_SPASM,
        20.0,
        &["knee speed"],
        0.15,
        Held::ByBrakes,
    );
    assert!(latency > 0.0);
    // The spasm is over (1.5 s) within the recorded hold: the leg was held through it.
    let r = run(FaultKind::STRONG_SPASM, 20.0);
    assert!(r.records.last().unwrap().t > 22.5);
    assert!(first(&r.events, EventKind::ReverseOnLoad).is_none());
    // Further into the flexion (knee ≈ 76° and 87°) the same spasm stops and is held too.
    for at in [23.0, 28.0] {
        check(
            &format!("spasm@{at}"),
            FaultKind::STRONG_SPASM,
            at,
            &["knee speed"],
            0.15,
            Held::ByBrakes,
        );
    }
}

fn knee_rehab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
}

#[test]
fn the_cli_writes_each_faults_stop_and_the_trajectory_to_rest() {
    for (kind, at, cause) in [
        ("imu-dropout", 12.0, "IMU L3"),
        ("encoder-glitch", 12.0, "motor encoder Q1"),
        ("motor-fault", 12.0, "fault state"),
        ("can-timeout", 12.0, "CAN"),
        ("spasm", 20.0, "knee speed"),
    ] {
        let dir =
            std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("fault_{kind}"));
        let _ = std::fs::remove_dir_all(&dir);
        let out = knee_rehab()
            .args([
                "simulate",
                "--routine",
                "knee-flexion",
                "--reps",
                "1",
                "--warm-up",
                "0",
                "--speed",
                "230",
                "--knee-max",
                "90",
                "--pause",
                "0.3",
                "--quiet",
                "--max-time",
                &format!("{}", at + 5.0),
                "--fault",
                &format!("{kind}@{at}"),
                "--out",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{kind}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let events = summary["events"].as_array().unwrap();
        let stop = events
            .iter()
            .find(|e| e["kind"] == "protective_stop")
            .unwrap_or_else(|| panic!("{kind}: {events:?}"));
        let t_stop = stop["t"].as_f64().unwrap();
        assert!(t_stop >= at && t_stop < at + 0.15, "{kind}: {t_stop}");
        assert!(
            stop["cause"].as_str().unwrap().contains(cause),
            "{kind}: {stop}"
        );
        let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
        let last = csv.lines().last().unwrap();
        let t_last: f64 = last.split(',').next().unwrap().parse().unwrap();
        assert!(t_last > t_stop + 1.0, "{kind}: csv ends at {t_last}");
    }
}

#[test]
fn unknown_fault_kinds_are_refused_with_the_list() {
    let out = knee_rehab()
        .args([
            "simulate",
            "--routine",
            "knee-flexion",
            "--fault",
            "brownout@3",
            "--out",
        ])
        .arg(std::env::temp_dir().join("knee_rehab_unknown_fault"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("brownout") && err.contains("can-timeout"),
        "{err}"
    );
}

/// A rig stepped to `at_s` with `fault` scheduled there.
fn rig_at(fault: FaultKind, at_s: f64) -> Rig<GeneratedLeg, GeneratedDevice> {
    let mut s = SessionSpec::new(short_heel_slide());
    s.faults = vec![ScheduledFault { at_s, fault }];
    let mut rig = Rig::new(model(), GeneratedDevice::new(), &s).unwrap();
    while rig.world.time() < at_s - 1e-9 {
        rig.step().unwrap();
    }
    rig
}

#[test]
fn on_a_can_timeout_each_drive_keeps_its_last_torque_until_its_own_timeout_then_brakes() {
    let at = MID_SLIDE_S;
    let mut rig = rig_at(FaultKind::CanTimeout, at);
    let before = rig.world.bus().applied_torques();
    assert!(before.iter().all(|v| v.abs() > 1.0), "{before:?}");
    let timeout = SensorConfig::default().drive_link_timeout_s;
    let mut braked_at = None;
    for _ in 0..50 {
        let report = rig.step().unwrap();
        let t = rig.world.time();
        assert!(
            report.motor_torque.is_none(),
            "nothing is commanded after the loss"
        );
        let bus = rig.world.bus();
        match braked_at {
            None if bus.braking(0) && bus.braking(1) => braked_at = Some(t),
            None => assert_eq!(bus.applied_torques(), before, "at {t}"),
            Some(_) => assert_eq!(bus.applied_torques(), [0.0; 2]),
        }
    }
    let braked_at = braked_at.expect("the drives quick-stopped on their own");
    assert!(
        (braked_at - at - timeout).abs() < 1.5e-3,
        "braked {} ms after the loss",
        (braked_at - at) * 1e3
    );
    assert_eq!(rig.controller.mode(), Mode::DriveStopped);
}

#[test]
fn on_a_motor_fault_the_faulted_drive_drops_its_torque_and_the_other_quick_stops() {
    let mut rig = rig_at(FaultKind::MotorFault { joint: 0 }, MID_SLIDE_S);
    rig.step().unwrap();
    let bus = rig.world.bus();
    assert_eq!(bus.applied_torques(), [0.0; 2]);
    // The faulted drive refused the quick stop (it is in its fault reaction); the healthy one
    // quick-stopped; both motors are on their brakes.
    assert!(!bus.quick_stopped(0) && bus.quick_stopped(1));
    assert!(bus.braking(0) && bus.braking(1));
    assert_eq!(rig.controller.mode(), Mode::DriveStopped);
    let events = rig.controller.events().events();
    let qs = first(events, EventKind::DriveQuickStop).unwrap();
    assert!(qs.cause.contains("quick stop failed on Q1"), "{}", qs.cause);
    assert!(!qs.cause.contains("Q2:"), "{}", qs.cause);
}

#[test]
fn an_encoder_that_stays_implausible_is_lost_and_the_drives_quick_stop() {
    // 5000 counts off for good: every reading is rejected; after the 5 ms encoder timeout the
    // loop no longer trusts the motor angle and the drives quick-stop (brakes hold).
    let r = run(
        FaultKind::EncoderGlitch {
            joint: 0,
            counts: 5000.0,
            readings: u32::MAX,
        },
        MID_SLIDE_S,
    );
    let stop = first(&r.events, EventKind::ProtectiveStop).unwrap();
    assert!(stop.cause.contains("motor encoder Q1"), "{}", stop.cause);
    let qs = first(&r.events, EventKind::DriveQuickStop).expect("drive quick stop");
    assert!(
        qs.cause.contains("implausible for too long"),
        "{}",
        qs.cause
    );
    let lost_after = qs.t - MID_SLIDE_S;
    assert!((0.005..0.0075).contains(&lost_after), "{lost_after}");
    assert_eq!(r.final_mode, Mode::DriveStopped);
    assert!(r.plant_failure.is_none());
    assert_eq!(r.stats.limit_crossings, 0);
}

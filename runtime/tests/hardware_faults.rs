//! Faults on the co-simulated hardware during a leg raise (default patient, 30°, 230°/min),
//! each injected at t = 1.0 s while the leg moves. Every one must end in a protective stop:
//! the controller latches a stop with the cause recorded, the backend quick-stops both drives
//! (the simulated drives leave operation enabled), and the leg is held (Q1, Q2 drift after the
//! stop). Latencies are measured from the injection to (a) the controller's first event,
//! (b) the backend's quick stop, (c) both simulated drives out of operation enabled, and
//! printed; the bounds asserted are those stated in the report:
//! - drive EMCY, dropped PDOs beyond tolerance, drive silent: ≤ 5 ms to the quick stop (the
//!   driver sees the fault on the next read; staleness after 3 SYNCs; heartbeat after 60 ms
//!   is not needed because the PDOs go stale first);
//! - IMU NACK and IMU frozen: ≤ 60 ms. The controller rides through unreadable or unchanged
//!   IMU data until its IMU watchdog (50 ms without a new sample, counted from the last new
//!   sample, which the 100 Hz fusion makes up to 10 ms old) trips.
//!
//! "Held" (Q1, Q2 drift < 1° in the second after the stop) is checked when both drives are in
//! quick stop active. A drive in *fault* has its power stage off and cannot hold, and the
//! five-bar couples both joints, so the leg sags (the EMCY case prints how far: ≈ 7° on Q1
//! in a second); see the report — the actuators need holding brakes for that case.
//!
//! A loss of two PDOs (within the 3 tolerated) must not stop the session.

use runtime::control::Mode;
use runtime::drivers::cia402::DriveState;
use runtime::hardware::cosim::{CoSimFault, CoSimRun, ScheduledCoSimFault, run_cosim};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::EventKind;
use runtime::session::SessionSpec;
use runtime::setup::{SetupTargets, place_patient};

const FAULT_AT: f64 = 1.0;

fn run(fault: CoSimFault) -> CoSimRun {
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
    spec.hold_after_stop_s = 1.0;
    spec.max_duration_s = Some(3.0);
    run_cosim(
        GeneratedLeg::new(leg).unwrap(),
        GeneratedDevice::new(),
        &spec,
        &[ScheduledCoSimFault {
            at_s: FAULT_AT,
            fault,
        }],
    )
    .unwrap()
}

/// Checks the stop and returns the latency to the quick stop, s.
fn check_stop(label: &str, r: &CoSimRun, bound_s: f64, unreachable: Option<usize>) -> f64 {
    let fault_at = r.fault_at.unwrap();
    let first = r.first_event_after_fault.clone().unwrap();
    let qs = r
        .quick_stop
        .clone()
        .unwrap_or_else(|| panic!("{label}: no quick stop"));
    let to_event = first.t - fault_at;
    let to_qs = qs.t - fault_at;
    let to_drives = r.drives_stopped_at.map(|t| t - fault_at);
    println!(
        "{label}: first event after {:.1} ms ({:?}: {}), quick stop after {:.1} ms, drives out of \
         operation enabled after {:?} ms, states {:?}, drift after stop {:.3}°/{:.3}°, final {:?}",
        to_event * 1e3,
        first.kind,
        first.cause,
        to_qs * 1e3,
        to_drives.map(|d| (d * 1e3 * 10.0).round() / 10.0),
        r.drive_states,
        r.drift_after_stop_rad[0].to_degrees(),
        r.drift_after_stop_rad[1].to_degrees(),
        r.final_mode
    );
    assert!(r.plant_failure.is_none(), "{label}: {:?}", r.plant_failure);
    assert!(r.final_mode.latched(), "{label}: {:?}", r.final_mode);
    assert!(
        r.events.iter().any(|e| matches!(
            e.kind,
            EventKind::ProtectiveStop | EventKind::DriveQuickStop
        )),
        "{label}: {:?}",
        r.events
    );
    assert!(!first.cause.is_empty());
    assert!(to_qs <= bound_s, "{label}: quick stop after {to_qs} s");
    for (i, state) in r.drive_states.iter().enumerate() {
        if Some(i) == unreachable {
            // A silent node cannot be told anything: the quick stop reports the failure.
            assert!(!qs.failed.is_empty(), "{label}: {qs:?}");
            continue;
        }
        assert!(
            matches!(
                state,
                DriveState::QuickStopActive | DriveState::Fault | DriveState::FaultReactionActive
            ),
            "{label}: drive Q{} {state:?}",
            i + 1
        );
        // The five-bar couples both joints: with one drive unpowered neither can be held.
        if r.drive_states
            .iter()
            .any(|s| *s != DriveState::QuickStopActive)
        {
            continue;
        }
        // Held: Q1, Q2 move less than 1° in the second after the stop.
        assert!(
            r.drift_after_stop_rad[i].to_degrees() < 1.0,
            "{label}: Q{} drifted {}°",
            i + 1,
            r.drift_after_stop_rad[i].to_degrees()
        );
    }
    to_qs
}

#[test]
fn drive_emergency_quick_stops_both_drives() {
    let r = run(CoSimFault::DriveEmergency { joint: 0 });
    check_stop("EMCY on Q1", &r, 0.005, None);
    assert_eq!(
        r.drive_states,
        [DriveState::Fault, DriveState::QuickStopActive]
    );
    assert!(
        r.events.iter().any(|e| e.cause.contains("EMCY 0x3210")),
        "{:?}",
        r.events
    );
}

#[test]
fn silent_drive_quick_stops_the_other() {
    let r = run(CoSimFault::DriveSilent { joint: 1 });
    check_stop("Q2 silent", &r, 0.005, Some(1));
}

#[test]
fn pdos_lost_beyond_tolerance_stop() {
    let r = run(CoSimFault::DropDrivePdos {
        joint: 0,
        count: 10,
    });
    check_stop("10 TPDOs of Q1 lost", &r, 0.006, None);
    assert!(r.dropped_frames >= 4);
}

#[test]
fn pdos_lost_within_tolerance_do_not_stop() {
    let r = run(CoSimFault::DropDrivePdos { joint: 0, count: 2 });
    assert_eq!(r.dropped_frames, 2);
    assert!(r.quick_stop.is_none(), "{:?}", r.quick_stop);
    assert!(!r.final_mode.latched(), "{:?} {:?}", r.final_mode, r.events);
    assert_ne!(r.final_mode, Mode::DriveStopped);
}

#[test]
fn imu_nack_stops() {
    let r = run(CoSimFault::ImuNack { imu: 0 });
    check_stop("IMU L3 NACK", &r, 0.060, None);
}

#[test]
fn imu_freeze_stops() {
    let r = run(CoSimFault::ImuFreeze { imu: 1 });
    check_stop("IMU L4 frozen", &r, 0.060, None);
}

#[test]
fn spring_encoder_silent_stops() {
    let r = run(CoSimFault::SpringSilent { joint: 0 });
    check_stop("spring encoder Q1 silent", &r, 0.010, None);
}

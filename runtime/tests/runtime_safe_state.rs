//! A safe state after every single fault anywhere in both routines (issue 12, item 3): each
//! fault kind (IMU dropout, encoder glitch, drive fault, bus timeout, strong spasm) injected at
//! instants spread over a whole short heel slide (20–90°) and a whole short leg raise (0–60°)
//! of the default patient. Every run must: detect the fault within its bound (drive, bus and
//! encoder ≤ 20 ms, IMU loss ≤ 60 ms, spasm ≤ 150 ms from onset); come to rest (|q̇| ≤
//! 0.05 rad/s for every coordinate) within 2 s of the stop and stay at rest to the end of the
//! record; never pass full extension (knee ≥ −1°) nor the ROM's flexion end + 2°; stay within
//! the ROM ± 2° while the drives still act; and be reported held (not failed).
//!
//! The device measure that makes this hold near extension: power-off brakes on the joint
//! outputs beside the springs, engaged with the motors' brakes whenever a drive is quick-stopped
//! or faulted (`sim::plant::LINK_BRAKE_*`), and a controller that quick-stops the drives onto
//! them when the leg does not follow its stop (`safety::hold::FOLLOW_TOLERANCE_DEG`).

use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::safety::events::EventKind;
use runtime::session::{SessionSpec, SessionStatus, run_session};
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

const KINDS: [(&str, FaultKind, f64); 5] = [
    ("imu-dropout", FaultKind::ImuDropout { imu: 0 }, 0.060),
    ("encoder-glitch", FaultKind::ENCODER_GLITCH, 0.020),
    ("motor-fault", FaultKind::MotorFault { joint: 0 }, 0.020),
    ("can-timeout", FaultKind::CanTimeout, 0.020),
    ("spasm", FaultKind::STRONG_SPASM, 0.150),
];

fn sweep(name: &str, settings: TherapySettings, instants: usize) {
    let model = model();
    let duration = {
        let s = SessionSpec::new(settings.clone());
        runtime::plan::plan_session(model, GeneratedDevice::new(), &s)
            .unwrap()
            .end_planned
            - s.settle_s
    };
    let knee_rom = settings.knee_rom_deg;
    let hip_rom = settings.hip_rom_deg;
    let mut failures = Vec::new();
    println!("{name}: kind, at s, knee at fault °, latency ms, at rest after s, final knee °");
    for k in 0..instants {
        // From just after the start to just before the end, both ends included.
        let at = 0.3 + (duration - 0.6) * k as f64 / (instants - 1) as f64;
        for (kind, fault, bound) in KINDS {
            let mut s = SessionSpec::new(settings.clone());
            s.faults = vec![ScheduledFault { at_s: at, fault }];
            s.hold_after_stop_s = match fault {
                FaultKind::Spasm { duration_s, .. } => 1.0 + duration_s,
                _ => 1.0,
            };
            let r = run_session(model, GeneratedDevice::new(), &s, &mut |_, _| {}).unwrap();
            let label = format!("{name} {kind}@{at:.2}");
            let mut problems = Vec::new();
            if r.outcome.status != SessionStatus::StoppedHeld {
                problems.push(format!("{:?}: {:?}", r.outcome.status, r.outcome.reasons));
            }
            let stop = r
                .events
                .iter()
                .find(|e| e.kind == EventKind::ProtectiveStop)
                .map(|e| e.t);
            let latency = stop.map_or(f64::NAN, |t| t - at);
            if !runtime::safety::within(latency, bound) {
                problems.push(format!(
                    "latency {:.0} ms > {:.0} ms",
                    latency * 1e3,
                    bound * 1e3
                ));
            }
            // The last stop action (a quick stop may follow the controller's stop).
            let last_stop = r
                .events
                .iter()
                .filter(|e| {
                    matches!(
                        e.kind,
                        EventKind::ProtectiveStop | EventKind::DriveQuickStop
                    )
                })
                .map(|e| e.t)
                .fold(f64::NAN, f64::max);
            let speed =
                |x: &runtime::session::Record| x.qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            // When the record is at rest for good.
            let settled = r
                .records
                .iter()
                .rposition(|x| !runtime::safety::within(speed(x), 0.05))
                .map_or(r.records.first().map_or(0.0, |x| x.t), |i| {
                    r.records.get(i + 1).map_or(f64::INFINITY, |x| x.t)
                });
            let spasm_end = match fault {
                FaultKind::Spasm { duration_s, .. } => at + duration_s,
                _ => f64::NEG_INFINITY,
            };
            // Against a spasm the leg is at rest once it is over.
            if !(runtime::safety::within(settled, last_stop + 2.0) || settled <= spasm_end + 2.0) {
                problems.push(format!(
                    "at rest only from {settled:.2} s (stop {last_stop:.2} s)"
                ));
            }
            let drives_act = !r.events.iter().any(|e| e.kind == EventKind::DriveQuickStop);
            for x in &r.records {
                let (hip, knee) = (x.hip_flexion_deg, x.knee_flexion_deg);
                if knee < -1.0 || knee > knee_rom[1] + 2.0 {
                    problems.push(format!("knee {knee:.1}° at {:.2} s", x.t));
                    break;
                }
                let in_rom = |v: f64, [lo, hi]: [f64; 2]| v >= lo - 2.0 && v <= hi + 2.0;
                // The leg raise's knee is held, not moved over its ROM: only the hip counts.
                let knee_ok = settings.exercise == runtime::routine::Exercise::StraightLegRaise
                    || in_rom(knee, knee_rom);
                if drives_act && x.t >= at && !(in_rom(hip, hip_rom) && knee_ok) {
                    problems.push(format!("hip {hip:.1}° knee {knee:.1}° at {:.2} s", x.t));
                    break;
                }
            }
            let knee_at = r
                .records
                .iter()
                .find(|x| x.t >= at)
                .map_or(f64::NAN, |x| x.knee_flexion_deg);
            let last = r.records.last().unwrap();
            println!(
                "  {kind:14} {at:6.2} {knee_at:6.1} {:6.0} {:6.2} {:6.1}{}",
                latency * 1e3,
                settled - last_stop,
                last.knee_flexion_deg,
                if problems.is_empty() { "" } else { "  <- FAIL" }
            );
            if !problems.is_empty() {
                failures.push(format!("{label}: {}", problems.join("; ")));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_fault_across_the_heel_slide_ends_held_at_rest() {
    sweep("heel slide", short(TherapySettings::heel_slide(90.0)), 7);
}

#[test]
fn every_fault_across_the_leg_raise_ends_held_at_rest() {
    sweep(
        "leg raise",
        short(TherapySettings::straight_leg_raise(60.0)),
        7,
    );
}

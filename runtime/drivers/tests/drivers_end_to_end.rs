//! End to end over the in-memory bus: two simulated EPOS4 nodes configured by SDO, enabled,
//! driven in cyclic synchronous torque mode at 1 kHz for seconds of simulated time, and
//! faults (EMCY, dropped frames, silence) detected by the driver within bounded time.

use drivers::can::{BusPort, FrameFilter, MemoryBus};
use drivers::canopen::{BusMaster, NodeId, cob, emcy::codes};
use drivers::cia402::{DriveError, DriveState, Epos4Config, Epos4Drive, JointLimits, NodeFailure};
use drivers::hal::Actuator;
use drivers::sim::{SimEpos4, SimEpos4Config, SimEpos4Handle};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);
const GEAR: f64 = 100.0;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn limits() -> JointLimits {
    JointLimits {
        min_position: -1.5,
        max_position: 1.5,
        max_velocity: 5.0,
        max_torque: 8.0,
    }
}

struct Rig {
    bus: MemoryBus,
    master: BusMaster<BusPort>,
    drives: Vec<Epos4Drive<BusPort>>,
    sims: Vec<SimEpos4Handle>,
}

fn rig(ids: &[u8]) -> Rig {
    let bus = MemoryBus::new();
    let host = node(100);
    let master = BusMaster::new(bus.port(), Some((host, Duration::from_millis(10))));
    let mut sims = Vec::new();
    let mut drives = Vec::new();
    for &id in ids {
        let sim = SimEpos4::new(SimEpos4Config::new(node(id), GEAR))
            .unwrap()
            .attach(&bus);
        sims.push(sim);
        let mut config = Epos4Config::new(node(id), 4096, GEAR, limits());
        config.host_heartbeat = Some((host, Duration::from_millis(50)));
        drives.push(Epos4Drive::new(bus.port(), config).unwrap());
    }
    // Let the nodes boot (they send their boot-up message).
    bus.advance(Duration::from_millis(1));
    Rig {
        bus,
        master,
        drives,
        sims,
    }
}

impl Rig {
    fn configure_and_enable(&mut self) {
        for d in &mut self.drives {
            let info = d.configure().unwrap();
            assert_eq!(info.device_type & 0xFFFF, 402);
            assert_eq!(info.rated_torque_mnm, 100);
            assert_eq!(info.name.as_deref(), Some("EPOS4 (simulated)"));
        }
        for d in &mut self.drives {
            d.enable().unwrap();
        }
        for s in &self.sims {
            assert_eq!(s.drive_state(), DriveState::OperationEnabled);
        }
    }

    /// One control period: read all, compute, command all, SYNC, let the period pass.
    fn cycle(
        &mut self,
        torque: impl Fn(usize, f64, f64) -> f64,
    ) -> Result<Vec<(f64, f64, u64)>, DriveError> {
        let mut states = Vec::new();
        for d in &mut self.drives {
            let s = d.read()?;
            states.push((s.position, s.velocity, s.stamp.counter));
        }
        for (i, d) in self.drives.iter_mut().enumerate() {
            d.command_torque(torque(i, states[i].0, states[i].1))?;
        }
        self.master.sync().unwrap();
        self.bus.advance(PERIOD);
        Ok(states)
    }
}

#[test]
fn two_drives_track_a_reference_at_1khz_for_three_seconds() {
    let mut rig = rig(&[1, 2]);
    rig.configure_and_enable();
    let kp = 200.0;
    let kd = 6.0;
    let mut max_error: f64 = 0.0;
    let mut max_readback_error: f64 = 0.0;
    let mut last_counter = [None::<u64>; 2];
    let cycles = 3000;
    let mut sim_positions_at_last_sync: Option<Vec<f64>> = None;
    for k in 0..cycles {
        let t = k as f64 * 1e-3;
        // Opposite phases so the two drives move differently on one bus.
        let w = std::f64::consts::TAU * 0.5;
        let sign = |i: usize| if i == 0 { 1.0 } else { -1.0 };
        let reference = |i: usize| 0.6 * (w * t).sin() * sign(i);
        let reference_rate = |i: usize| 0.6 * w * (w * t).cos() * sign(i);
        let sim_before: Vec<f64> = rig.sims.iter().map(|s| s.position()).collect();
        let states = rig
            .cycle(|i, q, qd| kp * (reference(i) - q) + kd * (reference_rate(i) - qd))
            .unwrap_or_else(|e| panic!("cycle {k}: {e}"));
        for (i, (q, _, counter)) in states.iter().enumerate() {
            if let Some(prev) = last_counter[i] {
                assert_eq!(
                    *counter,
                    prev + 1,
                    "drive {i} cycle {k}: one new sample per SYNC"
                );
            }
            last_counter[i] = Some(*counter);
            if k > 500 {
                max_error = max_error.max((reference(i) - q).abs());
            }
        }
        // The reading of this cycle is the sample the drives took on the previous cycle's
        // SYNC, i.e. their state when that cycle began: compare with the sims' state then.
        if let Some(previous) = &sim_positions_at_last_sync {
            for (i, (q, _, _)) in states.iter().enumerate() {
                let previous: &Vec<f64> = previous;
                max_readback_error = max_readback_error.max((previous[i] - q).abs());
            }
        }
        sim_positions_at_last_sync = Some(sim_before);
    }
    println!(
        "max tracking error {max_error:.4} rad, max read-back error {max_readback_error:.2e} rad"
    );
    assert!(max_error < 0.01, "tracking error {max_error}");
    // Quantisation only: half an encoder increment at the output, π/(4096·100) = 7.7e-6 rad.
    assert!(
        max_readback_error <= 7.7e-6,
        "read-back error {max_readback_error}"
    );
    for s in &rig.sims {
        let stats = s.stats();
        assert_eq!(stats.syncs, cycles as u64);
        // One RPDO per cycle plus the zero torque `enable` latches before powering up.
        assert_eq!(stats.rpdos, cycles as u64 + 1);
        assert_eq!(stats.tpdos, 2 * cycles as u64);
        assert!(
            stats.heartbeats >= 3000 / 20,
            "heartbeats {}",
            stats.heartbeats
        );
    }
    assert!(
        (rig.bus.now().as_secs_f64() - 3.0).abs() < 0.1,
        "simulated time {:?}",
        rig.bus.now()
    );
}

#[test]
fn node_fault_with_emcy_is_reported_in_the_next_cycle() {
    let mut rig = rig(&[1, 2]);
    rig.configure_and_enable();
    for _ in 0..50 {
        rig.cycle(|_, _, _| 0.5).unwrap();
    }
    rig.sims[1].inject_fault(codes::OVERCURRENT, 0x02, [1, 2, 3, 4, 5]);
    let injected_at = rig.bus.now();
    let mut detected = None;
    for k in 0..10 {
        match rig.cycle(|_, _, _| 0.5) {
            Ok(_) => {}
            Err(e) => {
                detected = Some((k, rig.bus.now() - injected_at, e));
                break;
            }
        }
    }
    let (k, latency, error) = detected.expect("fault not detected in 10 cycles");
    println!("fault detected after {k} cycles ({latency:?}): {error}");
    assert!(latency <= 3 * PERIOD, "latency {latency:?}");
    match error {
        DriveError::Node(NodeFailure::Emergency { node: n, emergency }) if n == node(2) => {
            assert_eq!(emergency.error_code, codes::OVERCURRENT);
        }
        DriveError::Node(NodeFailure::Fault {
            node: n, emergency, ..
        }) if n == node(2) => {
            assert_eq!(emergency.map(|e| e.error_code), Some(codes::OVERCURRENT));
        }
        other => panic!("unexpected error {other:?}"),
    }
    let e = rig.drives[1].last_emergency().unwrap();
    assert_eq!(e.error_code, codes::OVERCURRENT);
    assert_eq!(e.manufacturer, [1, 2, 3, 4, 5]);
    // The drive brakes during its fault reaction, then its power stage is off.
    rig.bus.advance(Duration::from_millis(2));
    assert_eq!(rig.sims[1].drive_state(), DriveState::Fault);
    assert_eq!(rig.sims[1].applied_torque(), 0.0);
    // The other drive is unaffected.
    assert!(rig.drives[0].read().is_ok());
    // Recovery is deliberate: fault reset, then enable.
    assert!(
        rig.drives[1].enable().is_err(),
        "enable must refuse while faulted"
    );
    rig.drives[1].fault_reset().unwrap();
    assert_eq!(rig.sims[1].drive_state(), DriveState::SwitchOnDisabled);
    rig.drives[1].enable().unwrap();
    rig.cycle(|_, _, _| 0.0).unwrap();
}

#[test]
fn dropped_tpdos_are_tolerated_briefly_then_reported() {
    let mut rig = rig(&[1]);
    rig.configure_and_enable();
    for _ in 0..20 {
        rig.cycle(|_, _, _| 0.0).unwrap();
    }
    // One lost TPDO1: the next reading is stale by one cycle, no error.
    rig.bus.drop_next(
        FrameFilter::id(cob::tpdo(node(1), drivers::canopen::PdoNumber::FIRST)),
        1,
    );
    let before = rig.cycle(|_, _, _| 0.0).unwrap()[0].2;
    let after = rig.cycle(|_, _, _| 0.0).unwrap()[0].2;
    assert_eq!(
        after, before,
        "a dropped TPDO leaves the previous sample (same counter)"
    );
    rig.cycle(|_, _, _| 0.0).unwrap();
    // Losing them all: an error after at most max_stale_cycles + 1 periods (+ sample waits).
    rig.bus.drop_matching(FrameFilter::id(cob::tpdo(
        node(1),
        drivers::canopen::PdoNumber::FIRST,
    )));
    let start = rig.bus.now();
    let mut failed = None;
    for k in 0..20 {
        if let Err(e) = rig.cycle(|_, _, _| 0.0) {
            failed = Some((k, rig.bus.now() - start, e));
            break;
        }
    }
    let (k, latency, e) = failed.expect("stale data not reported");
    println!("stale data reported after {k} cycles ({latency:?}): {e}");
    assert!(
        matches!(e, DriveError::Node(NodeFailure::Stale { .. })),
        "{e:?}"
    );
    assert!(k <= 4, "reported after {k} cycles");
}

#[test]
fn silent_node_is_reported_and_heartbeat_times_out() {
    let mut rig = rig(&[1, 2]);
    rig.configure_and_enable();
    for _ in 0..20 {
        rig.cycle(|_, _, _| 0.0).unwrap();
    }
    rig.sims[0].set_silent(true);
    let start = rig.bus.now();
    let mut failed = None;
    for k in 0..200 {
        if let Err(e) = rig.cycle(|_, _, _| 0.0) {
            failed = Some((k, rig.bus.now() - start, e));
            break;
        }
    }
    let (_, latency, e) = failed.expect("silence not detected");
    println!("silence detected after {latency:?}: {e}");
    assert!(
        matches!(e, DriveError::Node(NodeFailure::Stale { .. })),
        "{e:?}"
    );
    assert!(latency <= Duration::from_millis(8), "{latency:?}");

    // Without cyclic traffic only the heartbeat shows a silent node: idle the other drive's
    // link (no SYNC) and silence it; its reads must fail within the 60 ms consumer time.
    rig.sims[1].set_silent(true);
    let start = rig.bus.now();
    let mut lost = None;
    while rig.bus.now() - start < Duration::from_millis(200) {
        rig.bus.advance(PERIOD);
        if let Err(e) = rig.drives[1].read() {
            lost = Some((rig.bus.now() - start, e));
            break;
        }
    }
    let (latency, e) = lost.expect("heartbeat loss not detected");
    println!("heartbeat loss detected after {latency:?}: {e}");
    assert!(
        matches!(e, DriveError::Node(NodeFailure::HeartbeatLost(_))),
        "{e:?}"
    );
    assert!(latency <= Duration::from_millis(81), "{latency:?}");
}

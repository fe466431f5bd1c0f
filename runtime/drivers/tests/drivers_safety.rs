//! Safety behaviour of the EPOS4 driver and simulated drive: quick stop (also when the driver
//! state is broken, and as a raw broadcast), the drive stopping itself when the host's
//! heartbeat stops, the drive-side limits written from the patient's limits and enforced by
//! the drive, reboot detection, refusal of bad commands, and the external plant hook.

use drivers::can::{BusPort, FrameFilter, MemoryBus};
use drivers::canopen::{BusMaster, NodeId, emcy::codes};
use drivers::cia402::epos4::broadcast_quick_stop;
use drivers::cia402::{
    DriveError, DriveState, Epos4Config, Epos4Drive, JointLimits, NodeFailure, objects,
};
use drivers::hal::Actuator;
use drivers::sim::{MotorModel, SimEpos4, SimEpos4Config, SimEpos4Handle};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);

fn n(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn limits() -> JointLimits {
    JointLimits {
        min_position: -0.5,
        max_position: 1.0,
        max_velocity: 3.0,
        max_torque: 6.0,
    }
}

fn one_drive(
    sim_config: SimEpos4Config,
) -> (
    MemoryBus,
    BusMaster<BusPort>,
    Epos4Drive<BusPort>,
    SimEpos4Handle,
) {
    let bus = MemoryBus::new();
    let host = n(100);
    let master = BusMaster::new(bus.port(), Some((host, Duration::from_millis(10))));
    let sim = SimEpos4::new(sim_config).unwrap().attach(&bus);
    let mut config = Epos4Config::new(n(1), 4096, 100.0, limits());
    config.host_heartbeat = Some((host, Duration::from_millis(50)));
    let mut drive = Epos4Drive::new(bus.port(), config).unwrap();
    bus.advance(PERIOD);
    drive.configure().unwrap();
    drive.enable().unwrap();
    (bus, master, drive, sim)
}

fn sim_config() -> SimEpos4Config {
    SimEpos4Config::new(n(1), 100.0)
}

fn cycle(
    bus: &MemoryBus,
    master: &mut BusMaster<BusPort>,
    drive: &mut Epos4Drive<BusPort>,
    torque: f64,
) -> Result<f64, DriveError> {
    let s = drive.read()?;
    drive.command_torque(torque)?;
    master.sync().unwrap();
    bus.advance(PERIOD);
    Ok(s.position)
}

#[test]
fn drive_side_limits_come_from_the_patient_limits() {
    let (_bus, _master, drive, sim) = one_drive(sim_config());
    let units = *drive.units().unwrap();
    let od = |index, sub| sim.with(|s| s.dictionary().get(index, sub).unwrap().to_vec());
    // 6 N·m at the output = 0.06 N·m at the motor = 600 ‰ of 100 mN·m.
    assert_eq!(od(objects::MAX_TORQUE, 0), 600u16.to_le_bytes());
    // 3 rad/s · 100 · 60/2π = 2864.8 → 2864 rpm.
    assert_eq!(od(objects::MAX_MOTOR_SPEED, 0), 2864u32.to_le_bytes());
    let min = i32::from_le_bytes(od(objects::SOFTWARE_POSITION_LIMIT, 1).try_into().unwrap());
    let max = i32::from_le_bytes(od(objects::SOFTWARE_POSITION_LIMIT, 2).try_into().unwrap());
    assert!((units.position_from_increments(min) - -0.5).abs() < 2e-5);
    assert!((units.position_from_increments(max) - 1.0).abs() < 2e-5);
    assert_eq!(od(objects::MODES_OF_OPERATION, 0), [10]);
    assert_eq!(od(objects::ABORT_CONNECTION_OPTION, 0), 3i16.to_le_bytes());
    assert_eq!(od(objects::PRODUCER_HEARTBEAT_TIME, 0), 20u16.to_le_bytes());
    assert_eq!(
        od(objects::CONSUMER_HEARTBEAT_TIME, 1),
        0x0064_0032u32.to_le_bytes()
    );
    assert_eq!(
        od(objects::COMMUNICATION_CYCLE_PERIOD, 0),
        1000u32.to_le_bytes()
    );
    assert_eq!(od(objects::INTERPOLATION_TIME_PERIOD, 1), [1]);
    assert_eq!(od(objects::INTERPOLATION_TIME_PERIOD, 2), [(-3i8) as u8]);
    // PDO mapping as documented.
    assert_eq!(od(0x1600, 0), [1]);
    assert_eq!(od(0x1600, 1), 0x6071_0010u32.to_le_bytes());
    assert_eq!(od(0x1A00, 0), [3]);
    assert_eq!(od(0x1A01, 1), 0x606C_0020u32.to_le_bytes());
    assert_eq!(
        od(0x1401, 1),
        0x8000_0301u32.to_le_bytes(),
        "unused RPDO2 invalid"
    );
    assert_eq!(
        od(0x1802, 1),
        0xC000_0381u32.to_le_bytes(),
        "unused TPDO3 invalid"
    );
}

#[test]
fn commanded_torque_is_clamped_to_the_limit_and_bad_values_refused() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    cycle(&bus, &mut master, &mut drive, 100.0).unwrap();
    cycle(&bus, &mut master, &mut drive, 100.0).unwrap();
    assert!(
        (sim.applied_torque() - 6.0).abs() < 0.01,
        "clamped to 6 N·m, got {}",
        sim.applied_torque()
    );
    let s = drive.read().unwrap();
    assert!(
        (s.torque - 6.0).abs() < 0.01,
        "measured torque {}",
        s.torque
    );
    assert!(matches!(
        drive.command_torque(f64::NAN),
        Err(DriveError::InvalidTorque { .. })
    ));
    assert!(matches!(
        drive.command_torque(f64::INFINITY),
        Err(DriveError::InvalidTorque { .. })
    ));
    drive.disable().unwrap();
    assert_eq!(sim.drive_state(), DriveState::SwitchOnDisabled);
    assert!(matches!(
        drive.command_torque(1.0),
        Err(DriveError::NotEnabled { .. })
    ));
}

#[test]
fn the_drive_faults_itself_at_the_software_position_limit() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    let mut result = Ok(0.0);
    // Gentle enough to reach the position limit below the 3 rad/s speed limit.
    for _ in 0..3000 {
        result = cycle(&bus, &mut master, &mut drive, 0.15);
        if result.is_err() {
            break;
        }
    }
    let e = result.unwrap_err();
    println!("{e}");
    assert!(
        sim.position() > 1.0 && sim.position() < 1.1,
        "stopped near the limit: {}",
        sim.position()
    );
    assert!(matches!(
        sim.drive_state(),
        DriveState::Fault | DriveState::FaultReactionActive
    ));
    let emcy = drive.last_emergency().unwrap();
    assert_eq!(emcy.error_code, codes::REFERENCE_LIMIT);
    assert!(matches!(
        e,
        DriveError::Node(NodeFailure::Emergency { .. } | NodeFailure::Fault { .. })
    ));
}

#[test]
fn quick_stop_brakes_the_motion_and_needs_a_deliberate_enable() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    for _ in 0..100 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    let speed = sim.velocity();
    assert!(speed > 0.5, "moving at {speed}");
    drive.quick_stop().unwrap();
    assert!(matches!(
        sim.drive_state(),
        DriveState::QuickStopActive | DriveState::SwitchOnDisabled
    ));
    // The host loop goes on (heartbeat included) while the drive brakes.
    for _ in 0..100 {
        master.service_heartbeat().unwrap();
        bus.advance(PERIOD);
    }
    assert!(sim.velocity().abs() < 0.01, "stopped: {}", sim.velocity());
    assert_eq!(sim.drive_state(), DriveState::SwitchOnDisabled);
    assert_eq!(sim.applied_torque(), 0.0);
    assert!(
        drive.command_torque(1.0).is_err(),
        "no torque after a quick stop"
    );
    drive.enable().unwrap();
    cycle(&bus, &mut master, &mut drive, 0.0).unwrap();
    assert_eq!(sim.drive_state(), DriveState::OperationEnabled);
}

#[test]
fn quick_stop_works_when_the_driver_is_failed_and_as_a_raw_broadcast() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    for _ in 0..50 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    // The driver's cyclic view is broken (all TPDOs lost, failure latched)...
    bus.drop_matching(FrameFilter::masked(0x180, 0x780));
    while cycle(&bus, &mut master, &mut drive, 0.5).is_ok() {}
    assert!(drive.failure().is_some());
    // ...and quick stop still goes through.
    drive.quick_stop().unwrap();
    assert_eq!(sim.drive_state(), DriveState::QuickStopActive);
    bus.clear_drops();

    // A second rig: the emergency path that needs no driver object at all.
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    for _ in 0..50 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    let mut emergency_port = bus.port();
    broadcast_quick_stop(&mut emergency_port, &[n(1)]).unwrap();
    assert_eq!(sim.drive_state(), DriveState::QuickStopActive);
}

#[test]
fn the_drive_stops_itself_when_the_host_heartbeat_stops() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    for _ in 0..100 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    // The host loop dies: no SYNC, no host heartbeat, the last torque stays latched.
    let died_at = bus.now();
    while sim.drive_state() == DriveState::OperationEnabled
        && bus.now() - died_at < Duration::from_millis(500)
    {
        bus.advance(PERIOD);
    }
    let reaction = bus.now() - died_at;
    println!("drive reacted to host loss after {reaction:?}");
    assert_eq!(
        sim.drive_state(),
        DriveState::QuickStopActive,
        "0x6007 = 3: quick stop"
    );
    assert!(reaction <= Duration::from_millis(61), "{reaction:?}");
    bus.advance(Duration::from_millis(200));
    assert!(sim.velocity().abs() < 0.01);
    // When the host comes back it learns what happened.
    let e = drive.read().unwrap_err();
    println!("{e}");
    assert_eq!(drive.last_emergency().unwrap().error_code, codes::HEARTBEAT);
}

#[test]
fn a_rebooted_drive_is_reported_and_reconfigured() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    for _ in 0..20 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    master
        .nmt(
            drivers::canopen::NmtCommand::ResetNode,
            drivers::canopen::NmtTarget::Node(n(1)),
        )
        .unwrap();
    let e = drive.read().unwrap_err();
    assert!(
        matches!(e, DriveError::Node(NodeFailure::Rebooted { .. })),
        "{e:?}"
    );
    assert!(
        drive.fault_reset().is_err() || drive.read().is_err(),
        "a reboot needs configure"
    );
    drive.configure().unwrap();
    drive.enable().unwrap();
    for _ in 0..5 {
        cycle(&bus, &mut master, &mut drive, 0.5).unwrap();
    }
    assert_eq!(sim.drive_state(), DriveState::OperationEnabled);
}

#[test]
fn configuration_errors_are_clear() {
    let bus = MemoryBus::new();
    let mut bad = Epos4Config::new(n(1), 4096, 100.0, limits());
    bad.limits.max_torque = f64::NAN;
    let e = Epos4Drive::new(bus.port(), bad).err().unwrap();
    assert!(e.to_string().contains("limits.max_torque"), "{e}");
    let mut bad = Epos4Config::new(n(1), 4096, 100.0, limits());
    bad.limits.min_position = 2.0;
    assert!(Epos4Drive::new(bus.port(), bad).is_err());
    let mut bad = Epos4Config::new(n(1), 4096, 100.0, limits());
    bad.cycle_period = Duration::from_micros(1234);
    assert!(Epos4Drive::new(bus.port(), bad).is_err());
    // No node on the bus: configure times out on its first SDO.
    let mut lonely =
        Epos4Drive::new(bus.port(), Epos4Config::new(n(1), 4096, 100.0, limits())).unwrap();
    let e = lonely.configure().unwrap_err();
    assert!(
        matches!(
            e,
            DriveError::Sdo(drivers::canopen::SdoError::Timeout { .. })
        ),
        "{e:?}"
    );
    assert!(matches!(
        lonely.read(),
        Err(DriveError::NotConfigured { .. })
    ));
    // A limit the drive cannot hold (below one per mille of rated torque).
    SimEpos4::new(sim_config()).unwrap().attach(&bus);
    let mut tiny = Epos4Config::new(n(1), 4096, 100.0, limits());
    tiny.limits.max_torque = 1e-4;
    let e = Epos4Drive::new(bus.port(), tiny)
        .unwrap()
        .configure()
        .unwrap_err();
    assert!(matches!(e, DriveError::Units { .. }), "{e:?}");
}

#[test]
fn an_external_plant_drives_the_motion() {
    let mut config = sim_config();
    config.motor = MotorModel::External;
    let (bus, mut master, mut drive, sim) = one_drive(config);
    // The plant: a rigid inertia of 0.2 kg·m² integrated by the test, outside the drive.
    let (mut q, mut qd) = (0.0f64, 0.0f64);
    // The reading of a cycle is the SYNC sample of the previous cycle, which saw the state the
    // plant reported two cycles back.
    let mut reported = vec![0.0, 0.0];
    for _ in 0..500 {
        let reading = cycle(&bus, &mut master, &mut drive, 1.0).unwrap();
        let expected = reported[reported.len() - 2];
        assert!((reading - expected).abs() < 1e-5, "{reading} vs {expected}");
        let tau = sim.applied_torque();
        qd += tau / 0.2 * 1e-3;
        q += qd * 1e-3;
        sim.set_output_state(q, qd);
        reported.push(q);
    }
    // τ = 1 N·m for ~0.5 s on 0.2 kg·m²: q ≈ ½ · 5 · 0.5² = 0.62 rad.
    assert!((q - 0.62).abs() < 0.02, "{q}");
    let s = drive.read().unwrap();
    assert!(
        (s.position - reported[reported.len() - 2]).abs() < 1e-5,
        "{s:?}"
    );
    assert!((s.velocity - qd).abs() < 0.02, "{s:?} vs {qd}");
}

#[test]
fn the_drive_faults_itself_above_the_max_motor_speed() {
    let (bus, mut master, mut drive, sim) = one_drive(sim_config());
    let mut result = Ok(0.0);
    let mut top_speed: f64 = 0.0;
    for _ in 0..1000 {
        result = cycle(&bus, &mut master, &mut drive, 5.0);
        top_speed = top_speed.max(sim.velocity());
        if result.is_err() {
            break;
        }
    }
    let e = result.unwrap_err();
    println!("{e}");
    assert_eq!(
        drive.last_emergency().unwrap().error_code,
        codes::VELOCITY_CONTROLLER
    );
    // 3 rad/s limit; detected within a cycle or two of 100 rad/s² acceleration.
    assert!(top_speed > 3.0 && top_speed < 3.4, "top speed {top_speed}");
}

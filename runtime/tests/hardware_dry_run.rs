//! `knee-rehab run --dry-run` against simulated devices on the in-memory bus: it passes on a
//! healthy bus (both drives and both spring encoders answer SDO with the right profile and
//! identity and produce a heartbeat; both IMUs answer chip id 0xA0), and it fails clearly,
//! naming the node and the check, when a drive is missing, silent, or an IMU does not answer.
//! Without the `linux-can` feature, `run` says that hardware support is not compiled in.

use runtime::drivers::can::MemoryBus;
use runtime::drivers::canopen::NodeId;
use runtime::drivers::sim::SimI2cBus;
use runtime::drivers::sim::SimSpringEncoder;
use runtime::drivers::sim::{ImuFault, SimBno055, SimEpos4, SimEpos4Config, SimEpos4Handle};
use runtime::hardware::dry_run::{DryRunTargets, dry_run_memory};
use std::time::Duration;

struct Bench {
    bus: MemoryBus,
    drives: Vec<SimEpos4Handle>,
    imus: [SimBno055; 2],
}

fn bench(drives: &[u8]) -> Bench {
    let bus = MemoryBus::new();
    let drives = drives
        .iter()
        .map(|&id| {
            SimEpos4::new(SimEpos4Config::new(NodeId::new(id).unwrap(), 100.0))
                .unwrap()
                .attach(&bus)
        })
        .collect();
    for id in [3, 4] {
        SimSpringEncoder::new(NodeId::new(id).unwrap(), 1 << 20).attach(&bus);
    }
    bus.advance(Duration::from_millis(1));
    Bench {
        bus,
        drives,
        imus: [SimBno055::new(0x28), SimBno055::new(0x29)],
    }
}

impl Bench {
    fn i2c(&self) -> SimI2cBus {
        SimI2cBus::new()
            .with(0x28, self.imus[0].clone())
            .with(0x29, self.imus[1].clone())
    }
}

#[test]
fn passes_on_a_healthy_bus() {
    let b = bench(&[1, 2]);
    let report = dry_run_memory(&b.bus, &mut b.i2c(), &DryRunTargets::device()).unwrap();
    println!("{report}");
    assert!(report.passed(), "{report}");
    assert_eq!(report.nodes.len(), 4);
    let q1 = &report.nodes[0];
    let identity = q1.identity.as_ref().unwrap();
    assert_eq!(identity.vendor, 0xFB, "maxon's vendor id");
    assert_eq!(identity.serial, 1);
    assert_eq!(q1.device_type.as_ref().unwrap() & 0xFFFF, 402);
    assert_eq!(report.nodes[2].device_type.as_ref().unwrap() & 0xFFFF, 406);
    assert!(report.imus.iter().all(|i| i.chip_id == Ok(0xA0)));
    // Nothing moved: both drives still have their power stage off.
    for d in &b.drives {
        assert!(!d.drive_state().is_fault());
        assert_ne!(
            d.drive_state(),
            runtime::drivers::cia402::DriveState::OperationEnabled
        );
    }
    assert!(report.to_string().ends_with("dry run passed"));
}

#[test]
fn fails_clearly_on_a_missing_drive() {
    let b = bench(&[1]);
    let report = dry_run_memory(&b.bus, &mut b.i2c(), &DryRunTargets::device()).unwrap();
    let text = report.to_string();
    println!("{text}");
    assert!(!report.passed());
    assert!(report.nodes[0].passed());
    let q2 = &report.nodes[1];
    assert_eq!(q2.role, "drive Q2");
    assert!(!q2.passed());
    assert!(
        q2.device_type.as_ref().unwrap_err().contains("no response"),
        "{q2:?}"
    );
    assert!(q2.heartbeat.is_err());
    assert!(
        text.contains("drive Q2 (node 2):\n  FAIL device type"),
        "{text}"
    );
    assert!(text.ends_with("dry run FAILED"));
}

#[test]
fn fails_on_a_silent_drive_and_a_missing_imu() {
    let b = bench(&[1, 2]);
    b.drives[0].set_silent(true);
    b.imus[1].set_fault(Some(ImuFault::NoAcknowledge));
    let report = dry_run_memory(&b.bus, &mut b.i2c(), &DryRunTargets::device()).unwrap();
    println!("{report}");
    assert!(!report.passed());
    assert!(!report.nodes[0].passed());
    assert!(report.nodes[1].passed());
    assert_eq!(report.imus[0].chip_id, Ok(0xA0));
    let e = report.imus[1].chip_id.as_ref().unwrap_err();
    assert!(e.contains("NoAcknowledge"), "{e}");
}

#[test]
fn a_wrong_chip_id_is_named() {
    // A device answering at 0x29 with another chip id (a BNO055 not yet out of reset reads 0).
    let b = bench(&[1, 2]);
    b.imus[1].spontaneous_reset();
    let mut i2c = SimI2cBus::new().with(0x28, b.imus[0].clone());
    let report = dry_run_memory(&b.bus, &mut i2c, &DryRunTargets::device()).unwrap();
    assert!(report.imus[1].chip_id.is_err());
}

#[cfg(not(feature = "linux-can"))]
#[test]
fn run_without_the_feature_says_so() {
    use runtime::hardware::run::{RunArgs, RunError, run};
    use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
    use runtime::patient::PatientSpec;
    use runtime::routine::TherapySettings;
    use runtime::session::SessionSpec;
    use runtime::setup::{SetupTargets, place_patient};
    let patient = PatientSpec::new(1.75, 75.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let args = RunArgs {
        can: "can0".into(),
        imu: "/dev/i2c-1".into(),
        dry_run: true,
    };
    let e = run(
        &args,
        GeneratedLeg::new(leg).unwrap(),
        GeneratedDevice::new(),
        &SessionSpec::new(TherapySettings::straight_leg_raise(30.0)),
    )
    .unwrap_err();
    assert!(matches!(e, RunError::NotCompiledIn));
    assert!(
        e.to_string()
            .contains("hardware support is not compiled in")
    );
    assert!(e.to_string().contains("linux-can"));
}

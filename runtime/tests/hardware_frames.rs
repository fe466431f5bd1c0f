//! The frames the hardware backend adds to the drivers' own, byte for byte, on a traced
//! in-memory bus: the quick stop option write to each drive, the spring encoders' set-up
//! (pre-operational, device type and resolution reads, TPDO1 synchronous, start) and their
//! position TPDO, and the backend's quick stop of both drives. Also the spring encoder's
//! reading: sign and wrap-around of small negative deflections, staleness after 3 SYNCs.

use embedded_hal_bus::i2c::RcDevice;
use runtime::drivers::can::{MemoryBus, TraceEntry};
use runtime::drivers::canopen::NodeId;
use runtime::drivers::hal::{Actuator, LinkAngleSensor};
use runtime::drivers::sim::SimI2cBus;
use runtime::drivers::sim::{MotorModel, NoDelay, SimBno055, SimEpos4, SimEpos4Config};
use runtime::drivers::sim::{SimSpringEncoder, SimSpringEncoderHandle};
use runtime::hardware::HardwareConfig;
use runtime::hardware::backend::HardwareBackend;
use runtime::hardware::links::share_i2c;
use runtime::routine::TherapySettings;
use runtime::safety::SafetyLimits;
use runtime::sea::SeaParameters;
use std::time::Duration;

type Backend = HardwareBackend<
    runtime::drivers::can::BusPort,
    RcDevice<SimI2cBus>,
    NoDelay,
    runtime::drivers::clock::SimClock,
>;

fn setup() -> (MemoryBus, Backend, [SimSpringEncoderHandle; 2]) {
    let bus = MemoryBus::new();
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    for id in [1, 2] {
        let mut c = SimEpos4Config::new(NodeId::new(id).unwrap(), 100.0);
        c.increments_per_motor_turn = 16384;
        c.motor = MotorModel::External;
        SimEpos4::new(c).unwrap().attach(&bus);
    }
    let springs =
        [3, 4].map(|id| SimSpringEncoder::new(NodeId::new(id).unwrap(), 1 << 20).attach(&bus));
    let imus = [SimBno055::new(0x28), SimBno055::new(0x29)];
    bus.advance(Duration::from_millis(1));
    bus.enable_trace();
    let limits = SafetyLimits::for_session(&TherapySettings::straight_leg_raise(30.0), 0.001);
    let config = HardwareConfig::for_session(&limits, &[sea; 2], Duration::from_millis(1)).unwrap();
    let i2c = SimI2cBus::new()
        .with(0x28, imus[0].clone())
        .with(0x29, imus[1].clone());
    let backend = HardwareBackend::connect(
        config,
        || Ok(bus.port()),
        share_i2c(i2c),
        [NoDelay; 2],
        bus.clock(),
    )
    .unwrap();
    (bus, backend, springs)
}

fn frames(trace: &[TraceEntry]) -> Vec<(u16, Vec<u8>)> {
    trace
        .iter()
        .filter(|e| !e.dropped)
        .filter_map(|e| {
            Some((
                e.frame.standard_id()?,
                embedded_can::Frame::data(&e.frame).to_vec(),
            ))
        })
        .collect()
}

fn position(all: &[(u16, Vec<u8>)], id: u16, data: &[u8]) -> usize {
    all.iter()
        .position(|(i, d)| *i == id && d == data)
        .unwrap_or_else(|| panic!("{id:#05x} {data:02x?} not on the bus"))
}

#[test]
fn configuration_frames() {
    let (bus, _backend, _) = setup();
    let all = frames(&bus.take_trace());
    for node in [1u16, 2] {
        // 0x605A := 6 (quick stop, stay in quick stop active), expedited 2 bytes.
        let w = position(
            &all,
            0x600 + node,
            &[0x2B, 0x5A, 0x60, 0x00, 0x06, 0x00, 0x00, 0x00],
        );
        assert_eq!(
            all[w + 1],
            (0x580 + node, vec![0x60, 0x5A, 0x60, 0x00, 0, 0, 0, 0])
        );
    }
    for node in [3u16, 4] {
        let n = node as u8;
        let pre = position(&all, 0x000, &[0x80, n]);
        let device_type = position(&all, 0x600 + node, &[0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0]);
        assert_eq!(
            all[device_type + 1],
            (
                0x580 + node,
                vec![0x43, 0x00, 0x10, 0x00, 0x96, 0x01, 0x01, 0x00]
            )
        );
        let resolution = position(&all, 0x600 + node, &[0x40, 0x01, 0x60, 0x00, 0, 0, 0, 0]);
        assert_eq!(
            all[resolution + 1],
            (
                0x580 + node,
                vec![0x43, 0x01, 0x60, 0x00, 0x00, 0x00, 0x10, 0x00]
            )
        );
        let sync_type = position(&all, 0x600 + node, &[0x2F, 0x00, 0x18, 0x02, 0x01, 0, 0, 0]);
        assert_eq!(
            all[sync_type + 1],
            (0x580 + node, vec![0x60, 0x00, 0x18, 0x02, 0, 0, 0, 0])
        );
        let start = position(&all, 0x000, &[0x01, n]);
        assert!(pre < device_type && device_type < resolution && resolution < sync_type);
        assert!(sync_type < start);
    }
}

#[test]
fn spring_encoder_tpdo_and_reading() {
    let (bus, mut backend, springs) = setup();
    let step = std::f64::consts::TAU / f64::from(1u32 << 20);
    springs[0].set_deflection(0.01);
    springs[1].set_deflection(-0.01);
    bus.take_trace();
    backend.master.sync().unwrap();
    let all = frames(&bus.take_trace());
    assert_eq!(all[0], (0x080, vec![]), "SYNC without counter");
    let counts = |d: f64| ((d / step).round() as i64).rem_euclid(1 << 20) as u32;
    position(&all, 0x183, &counts(0.01).to_le_bytes());
    // −0.01 rad wraps to just below 2²⁰.
    assert_eq!(counts(-0.01), (1 << 20) - 1669);
    position(&all, 0x184, &counts(-0.01).to_le_bytes());
    let a = backend.io.deflection[0].read_angle().unwrap();
    let b = backend.io.deflection[1].read_angle().unwrap();
    assert!((a.angle - 0.01).abs() <= step, "{}", a.angle);
    assert!((b.angle + 0.01).abs() <= step, "{}", b.angle);
    // Three SYNCs without the encoder's TPDO are tolerated, the fourth is not.
    springs[0].set_silent(true);
    for k in 1..=4 {
        backend.master.sync().unwrap();
        let r = backend.io.deflection[0].read_angle();
        if k <= 3 {
            assert!(r.is_ok(), "SYNC {k}: {r:?}");
        } else {
            let e = r.unwrap_err().to_string();
            assert!(e.contains("4 SYNCs behind"), "{e}");
        }
    }
}

#[test]
fn backend_quick_stop_frames() {
    let (bus, mut backend, _) = setup();
    for a in backend.io.actuators.iter_mut() {
        a.enable().unwrap();
    }
    bus.take_trace();
    backend.quick_stop_all(0.5, "test".into());
    let all = frames(&bus.take_trace());
    for node in [1u16, 2] {
        let rpdo = position(&all, 0x200 + node, &[0x00, 0x00]);
        let qs = position(
            &all,
            0x600 + node,
            &[0x2B, 0x40, 0x60, 0x00, 0x02, 0x00, 0x00, 0x00],
        );
        assert!(rpdo < qs);
    }
    let record = backend.quick_stop().unwrap();
    assert!(record.failed.is_empty());
    assert_eq!(record.t, 0.5);
    // Once per session: a second request sends nothing.
    backend.quick_stop_all(0.6, "again".into());
    assert!(bus.take_trace().is_empty());
}

//! IMUs: quaternion algebra, the link angle from two orientations by both methods (with
//! mounting misalignment and heading drift), zero calibration, the BNO055 register protocol of
//! the simulated device, the `bno055` crate driving it, and faults (no acknowledge, frozen
//! fusion, spontaneous reset) reported as errors.

use drivers::clock::SimClock;
use drivers::hal::LinkAngleSensor;
use drivers::imu::quaternion::{Vector3, wrap_angle};
use drivers::imu::{
    AngleMethod, Bno055Address, Bno055Imu, FixedReference, ImuError, ImuLinkSensor, LinkAngleError,
    LinkAngleEstimator, LinkSensorError, Quaternion, QuaternionSource,
};
use drivers::sim::bno055::{DEFAULT_ADDRESS, SimBno055};
use drivers::sim::{ImuFault, NoDelay};
use embedded_hal::i2c::{ErrorKind, I2c, NoAcknowledgeSource};
use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Duration;

fn rot(axis: Vector3, angle: f64) -> Quaternion {
    Quaternion::from_axis_angle(axis, angle).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn quaternion_algebra() {
    let i = Quaternion::new(0.0, 1.0, 0.0, 0.0);
    let j = Quaternion::new(0.0, 0.0, 1.0, 0.0);
    assert_eq!(i * j, Quaternion::new(0.0, 0.0, 0.0, 1.0)); // i j = k
    assert_eq!(j * i, Quaternion::new(0.0, 0.0, 0.0, -1.0));
    let q = rot([0.0, 0.0, 1.0], FRAC_PI_2);
    let v = q.rotate([1.0, 0.0, 0.0]);
    assert!(close(v[0], 0.0, 1e-12) && close(v[1], 1.0, 1e-12) && close(v[2], 0.0, 1e-12));
    let back = q.rotate_inverse(v);
    assert!(close(back[0], 1.0, 1e-12) && close(back[1], 0.0, 1e-12));
    // (a b) rotates by b first.
    let a = rot([1.0, 0.0, 0.0], 0.3);
    let b = rot([0.0, 1.0, 0.0], -0.7);
    let x = [0.2, -0.5, 0.9];
    let ab = (a * b).rotate(x);
    let seq = a.rotate(b.rotate(x));
    for k in 0..3 {
        assert!(close(ab[k], seq[k], 1e-12));
    }
    // Twist about an axis recovers the angle of a rotation about that axis, wrapped.
    for angle in [-3.0, -1.0, 0.0, 0.5, 2.9] {
        assert!(close(
            rot([0.0, 0.0, 1.0], angle).twist_angle([0.0, 0.0, 1.0]),
            angle,
            1e-12
        ));
    }
    assert!(close(
        rot([0.0, 0.0, 1.0], 3.5).twist_angle([0.0, 0.0, 1.0]),
        3.5 - 2.0 * PI,
        1e-12
    ));
    assert!(close(wrap_angle(-PI), PI, 1e-15));
    assert!(Quaternion::from_axis_angle([0.0; 3], 1.0).is_none());
    assert!(Quaternion::new(0.0, 0.0, 0.0, 0.0).normalized().is_none());
}

/// A planar linkage in a vertical plane: plane normal along world y, gravity along −z.
/// Link frames rotate about y; each IMU is mounted on its link with a fixed misalignment.
struct Pose {
    mount_ref: Quaternion,
    mount_link: Quaternion,
}

const NORMAL_WORLD: Vector3 = [0.0, 1.0, 0.0];

impl Pose {
    fn new() -> Self {
        Pose {
            mount_ref: rot([0.3, -0.2, 1.0], 0.4),
            mount_link: rot([-1.0, 0.5, 0.2], 1.1),
        }
    }
    /// IMU orientations for reference link at `phi` and link at `phi + theta`; `heading_*`
    /// rotates an IMU's world frame about the vertical (IMU-mode heading drift).
    fn imus(
        &self,
        phi: f64,
        theta: f64,
        heading_ref: f64,
        heading_link: f64,
    ) -> (Quaternion, Quaternion) {
        let up = [0.0, 0.0, 1.0];
        let q_ref = rot(up, heading_ref) * rot(NORMAL_WORLD, phi) * self.mount_ref;
        let q_link = rot(up, heading_link) * rot(NORMAL_WORLD, phi + theta) * self.mount_link;
        (q_ref, q_link)
    }
    fn estimator(&self, method: AngleMethod) -> LinkAngleEstimator {
        LinkAngleEstimator::new(
            method,
            self.mount_ref.rotate_inverse(NORMAL_WORLD),
            self.mount_link.rotate_inverse(NORMAL_WORLD),
        )
        .unwrap()
    }
}

#[test]
fn both_methods_recover_the_joint_angle_despite_mounting_misalignment() {
    let pose = Pose::new();
    for method in [
        AngleMethod::RelativeQuaternion,
        AngleMethod::GravityInclination,
    ] {
        let mut estimator = pose.estimator(method);
        let (a, b) = pose.imus(0.2, 0.35, 0.0, 0.0);
        assert_eq!(estimator.angle(a, b), Err(LinkAngleError::NotCalibrated));
        estimator.calibrate(a, b, 0.35).unwrap();
        let mut worst: f64 = 0.0;
        for phi in [-0.8, -0.1, 0.4, 1.0] {
            for theta in [-1.2, -0.3, 0.0, 0.6, 1.9] {
                let (a, b) = pose.imus(phi, theta, 0.0, 0.0);
                let angle = estimator.angle(a, b).unwrap();
                worst = worst.max((angle - theta).abs());
            }
        }
        assert!(worst < 1e-9, "{method:?}: worst error {worst}");
    }
}

#[test]
fn heading_mismatch_spoils_the_relative_quaternion_but_not_gravity() {
    let pose = Pose::new();
    let drift = 10f64.to_radians();
    let error = |calibration_mismatch: f64, mismatch: f64| {
        let mut by_quaternion = pose.estimator(AngleMethod::RelativeQuaternion);
        let mut by_gravity = pose.estimator(AngleMethod::GravityInclination);
        let (a, b) = pose.imus(0.0, 0.0, 0.0, calibration_mismatch);
        by_quaternion.calibrate(a, b, 0.0).unwrap();
        by_gravity.calibrate(a, b, 0.0).unwrap();
        // The reference link has moved 0.7 rad, the joint is at 0.5 rad.
        let (a, b) = pose.imus(0.7, 0.5, 0.0, mismatch);
        (
            (by_quaternion.angle(a, b).unwrap() - 0.5).abs(),
            (by_gravity.angle(a, b).unwrap() - 0.5).abs(),
        )
    };
    // Drift that starts after calibration only swings the axis: the twist stays exact.
    let (q, g) = error(0.0, drift);
    assert!(q < 1e-9 && g < 1e-9, "{q} {g}");
    // A mismatch present at calibration errs the relative quaternion, not gravity.
    let (q, g) = error(drift, drift);
    println!(
        "10° heading mismatch at calibration: relative quaternion error {q:.4} rad, gravity {g:.1e} rad"
    );
    assert!((0.01..0.02).contains(&q), "relative quaternion error {q}");
    assert!(g < 1e-9, "gravity inclination is immune to heading ({g})");
}

#[test]
fn gravity_method_refuses_a_horizontal_plane_and_bad_input() {
    // Plane normal vertical: gravity lies along it, no in-plane inclination exists.
    let mut e = LinkAngleEstimator::with_z_normal(AngleMethod::GravityInclination);
    let level = Quaternion::IDENTITY;
    assert!(matches!(
        e.calibrate(level, rot([0.0, 0.0, 1.0], 0.5), 0.0),
        Err(LinkAngleError::GravityAlongNormal { .. })
    ));
    assert!(matches!(
        LinkAngleEstimator::new(AngleMethod::RelativeQuaternion, [0.0; 3], [0.0, 0.0, 1.0]),
        Err(LinkAngleError::InvalidNormal(_))
    ));
    let mut q = LinkAngleEstimator::with_z_normal(AngleMethod::RelativeQuaternion);
    assert!(matches!(
        q.calibrate(level, level, f64::NAN),
        Err(LinkAngleError::InvalidCalibrationAngle(_))
    ));
    assert!(matches!(
        q.calibrate(Quaternion::new(0.0, 0.0, 0.0, 0.0), level, 0.0),
        Err(LinkAngleError::NotUnit {
            which: "reference",
            ..
        })
    ));
    // The relative quaternion works in a horizontal plane.
    q.calibrate(level, rot([0.0, 0.0, 1.0], 0.2), 1.0).unwrap();
    let angle = q
        .angle(rot([0.0, 0.0, 1.0], 0.3), rot([0.0, 0.0, 1.0], 0.9))
        .unwrap();
    assert!(close(angle, 1.0 + 0.4, 1e-12), "{angle}");
}

fn i2c_write_read(dev: &mut SimBno055, register: u8, n: usize) -> Vec<u8> {
    let mut buf = vec![0u8; n];
    dev.write_read(DEFAULT_ADDRESS, &[register], &mut buf)
        .unwrap();
    buf
}

#[test]
fn simulated_bno055_register_protocol() {
    let mut dev = SimBno055::new(DEFAULT_ADDRESS);
    assert_eq!(i2c_write_read(&mut dev, 0x00, 1), [0xA0]);
    assert_eq!(i2c_write_read(&mut dev, 0x00, 4), [0xA0, 0xFB, 0x32, 0x0F]);
    // CONFIG mode after power-up: fusion output zero.
    assert_eq!(dev.mode(), 0x00);
    assert_eq!(i2c_write_read(&mut dev, 0x20, 8), [0; 8]);
    dev.write(DEFAULT_ADDRESS, &[0x3D, 0x08]).unwrap();
    assert_eq!(dev.mode(), 0x08);
    assert_eq!(i2c_write_read(&mut dev, 0x3D, 1), [0x08]);
    // Identity: w = 1 = 0x4000 LSB.
    assert_eq!(
        i2c_write_read(&mut dev, 0x20, 8),
        [0x00, 0x40, 0, 0, 0, 0, 0, 0]
    );
    // 90° about z: w = z = √½ = 11585 LSB (0x2D41).
    dev.set_orientation(rot([0.0, 0.0, 1.0], FRAC_PI_2));
    assert_eq!(
        i2c_write_read(&mut dev, 0x20, 8),
        [0x41, 0x2D, 0, 0, 0, 0, 0x41, 0x2D]
    );
    // Gravity, level sensor: z = 9.81 m/s² = 981 LSB.
    dev.set_orientation(Quaternion::IDENTITY);
    assert_eq!(i2c_write_read(&mut dev, 0x2E, 6), [0, 0, 0, 0, 0xD5, 0x03]);
    // The chip id register is read-only; SYS_TRIGGER bit 5 resets to CONFIG.
    dev.write(DEFAULT_ADDRESS, &[0x00, 0x55]).unwrap();
    assert_eq!(i2c_write_read(&mut dev, 0x00, 1), [0xA0]);
    dev.write(DEFAULT_ADDRESS, &[0x3F, 0x20]).unwrap();
    assert_eq!(dev.mode(), 0x00);
    // Wrong address and injected NACK.
    let mut buf = [0u8; 1];
    let e = dev.write_read(0x29, &[0x00], &mut buf).unwrap_err();
    assert_eq!(
        embedded_hal::i2c::Error::kind(&e),
        ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address)
    );
    dev.set_fault(Some(ImuFault::NoAcknowledge));
    assert!(dev.write_read(DEFAULT_ADDRESS, &[0x00], &mut buf).is_err());
}

#[test]
fn bno055_crate_drives_the_simulated_device() {
    let sim = SimBno055::new(DEFAULT_ADDRESS);
    let mut imu = Bno055Imu::new(sim.clone(), NoDelay, Bno055Address::X28);
    assert_eq!(
        imu.read_quaternion(),
        Err(ImuError::InvalidMode),
        "not initialised yet"
    );
    imu.init().unwrap();
    assert_eq!(sim.mode(), 0x08, "IMU fusion mode written to OPR_MODE");
    let truth = rot([0.2, -0.4, 1.0], 0.8);
    sim.set_orientation(truth);
    let q = imu.read_quaternion().unwrap();
    assert!(
        q.angle_to(&truth) < 2.0 / 16384.0 * 2.0,
        "quantised to 2^-14: {q:?}"
    );

    // Alternative address: the device at 0x28 does not answer 0x29.
    let mut wrong = Bno055Imu::new(sim.clone(), NoDelay, Bno055Address::X29);
    assert_eq!(
        wrong.init(),
        Err(ImuError::Bus(ErrorKind::NoAcknowledge(
            NoAcknowledgeSource::Address
        )))
    );
    // A spontaneous chip reset zeroes the fusion output: caught as implausible.
    sim.spontaneous_reset();
    assert!(matches!(imu.read_quaternion(), Err(ImuError::Implausible { norm }) if norm == 0.0));
    imu.init().unwrap();
    assert!(imu.read_quaternion().is_ok());
    sim.set_fault(Some(ImuFault::NoAcknowledge));
    assert!(matches!(imu.read_quaternion(), Err(ImuError::Bus(_))));
}

#[test]
fn link_sensor_with_two_noisy_imus_calibration_and_faults() {
    let clock = SimClock::new();
    let pose = Pose::new();
    let thigh = SimBno055::new(0x28)
        .with_clock(clock.clone())
        .with_noise(0.002, 1);
    let shank = SimBno055::new(0x29)
        .with_clock(clock.clone())
        .with_noise(0.002, 2);
    let mut a = Bno055Imu::new(thigh.clone(), NoDelay, Bno055Address::X28);
    let mut b = Bno055Imu::new(shank.clone(), NoDelay, Bno055Address::X29);
    a.init().unwrap();
    b.init().unwrap();
    let set = |phi: f64, theta: f64| {
        let (qa, qb) = pose.imus(phi, theta, 0.0, 0.0);
        thigh.set_orientation(qa);
        shank.set_orientation(qb);
    };
    let mut sensor = ImuLinkSensor::new(
        a,
        b,
        clock.clone(),
        pose.estimator(AngleMethod::GravityInclination),
        Duration::from_millis(100),
    );
    // Calibrate at a known pose (e.g. knee extended, 0 rad).
    set(0.3, 0.0);
    clock.advance(Duration::from_millis(10));
    sensor.calibrate(0.0).unwrap();
    // Sweep the knee; read at 1 kHz, fusion at 100 Hz.
    let mut worst: f64 = 0.0;
    let mut counters = Vec::new();
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        let theta = 1.2 * (t * 1.5).sin();
        set(0.3 + 0.2 * t.sin(), theta);
        clock.advance(Duration::from_millis(1));
        let sample = sensor.read_angle().unwrap();
        counters.push(sample.stamp.counter);
        // The fused value is up to one fusion period old.
        let age = (clock_now(&clock) - sample.stamp.time).as_secs_f64();
        assert!(age < 0.0105, "sample age {age}");
        if k > 20 {
            worst = worst.max((sample.angle - theta).abs());
        }
    }
    println!("IMU link angle: worst error {worst:.4} rad with 0.002 rad noise and 10 ms fusion");
    // Noise (two IMUs, 0.002 rad each) plus up to 10 ms of motion at ≤ 1.8 rad/s.
    assert!(worst < 0.03, "worst error {worst}");
    let new_samples = counters.windows(2).filter(|w| w[1] > w[0]).count();
    assert!(
        (195..=205).contains(&new_samples),
        "100 Hz fusion → ~200 new samples, got {new_samples}"
    );

    // Frozen fusion output: reported once unchanged for more than 100 ms.
    shank.set_fault(Some(ImuFault::Frozen));
    let frozen_at = clock_now(&clock);
    let error = loop {
        clock.advance(Duration::from_millis(1));
        match sensor.read_angle() {
            Ok(_) => assert!(clock_now(&clock) - frozen_at < Duration::from_millis(150)),
            Err(e) => break e,
        }
    };
    let latency = clock_now(&clock) - frozen_at;
    println!("frozen IMU detected after {latency:?}: {error}");
    assert!(
        matches!(error, LinkSensorError::Frozen { which: "link", .. }),
        "{error:?}"
    );
    assert!(latency <= Duration::from_millis(112), "{latency:?}");
    // NACK: reported at once.
    shank.set_fault(Some(ImuFault::NoAcknowledge));
    assert!(matches!(
        sensor.read_angle(),
        Err(LinkSensorError::Imu {
            which: "link",
            source: ImuError::Bus(_)
        })
    ));
}

fn clock_now(clock: &SimClock) -> Duration {
    use drivers::clock::Clock;
    clock.now()
}

#[test]
fn link_relative_to_the_ground_with_a_fixed_reference() {
    let clock = SimClock::new();
    let sim = SimBno055::new(0x28)
        .with_clock(clock.clone())
        .with_noise(0.001, 7);
    let mut imu = Bno055Imu::new(sim.clone(), NoDelay, Bno055Address::X28);
    imu.init().unwrap();
    // Ground frame = world; the plane normal is world y there, IMU mounted with z along it.
    let mount = rot([1.0, 0.0, 0.0], -FRAC_PI_2); // IMU z → world y
    let estimator = LinkAngleEstimator::new(
        AngleMethod::GravityInclination,
        NORMAL_WORLD,
        [0.0, 0.0, 1.0],
    )
    .unwrap();
    let mut sensor = ImuLinkSensor::new(
        FixedReference(Quaternion::IDENTITY),
        imu,
        clock.clone(),
        estimator,
        Duration::from_millis(100),
    );
    sim.set_orientation(rot(NORMAL_WORLD, 0.1) * mount);
    clock.advance(Duration::from_millis(10));
    sensor.calibrate(0.1).unwrap();
    for target in [-0.5, 0.0, 0.8, 1.4] {
        sim.set_orientation(rot(NORMAL_WORLD, target) * mount);
        clock.advance(Duration::from_millis(10));
        let angle = sensor.read_angle().unwrap().angle;
        assert!(
            (angle - target).abs() < 0.005,
            "target {target}, got {angle}"
        );
    }
}

//! The driver traits the controller is written against, implemented by the hardware drivers
//! (EPOS4 over CANopen, BNO055 over I²C) and by simulators alike.
//!
//! # Sides and units
//! An actuator is a motor with a gearbox of ratio N (motor turns per output turn), possibly
//! followed by a series spring before the link. Everything an [`Actuator`] reports or accepts
//! is on the **motor side of the spring, after the gearbox**: the gearbox output shaft.
//! - position θ (rad) = motor shaft angle / N, zero and sign as configured for the joint;
//! - velocity θ̇ (rad/s) = motor shaft speed / N;
//! - torque τ (N·m) = N × motor shaft torque (ideal gearbox: friction and efficiency losses are
//!   the plant model's business, not a unit conversion).
//!
//! This is θ of the series-elastic model `B θ̈ + D θ̇ + τ_s = N k_t i`, not the link angle q
//! past the spring: with a stiff spring θ ≈ q, otherwise q comes from a [`LinkAngleSensor`]
//! and the spring torque is τ_s = k (θ − q).
//!
//! # The control loop
//! Every period: `read` every actuator and sensor → compute → `command_torque` on every
//! actuator (then, for CANopen drives, a SYNC makes all drives apply the new torques at once).
//! `quick_stop` must work even when the rest of the loop is failing: implementations send it
//! without depending on the cyclic machinery.

use core::time::Duration;

/// When and in which cycle a value was sampled, so a consumer can detect stale data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleStamp {
    /// Increases by one for every new sample from the device (for a CANopen drive: the SYNC
    /// the sample belongs to). The same counter twice means the same, stale sample.
    pub counter: u64,
    /// Time of the sample on the driver's clock.
    pub time: Duration,
}

/// One reading of an actuator, on the gearbox output (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorState {
    /// θ, rad.
    pub position: f64,
    /// θ̇, rad/s.
    pub velocity: f64,
    /// Measured torque at the gearbox output, N·m.
    pub torque: f64,
    pub stamp: SampleStamp,
}

/// A torque-controlled actuator.
pub trait Actuator {
    type Error: core::error::Error + Send + Sync + 'static;

    /// The newest sample. Errors when the device is faulted, silent, or its data are older
    /// than the driver tolerates.
    fn read(&mut self) -> Result<ActuatorState, Self::Error>;

    /// Commands the torque (N·m at the gearbox output) to apply from the next cycle on.
    /// Non-finite values are rejected; values beyond the configured limit are clamped.
    fn command_torque(&mut self, torque: f64) -> Result<(), Self::Error>;

    /// Brings the power stage up with zero torque commanded.
    fn enable(&mut self) -> Result<(), Self::Error>;

    /// Stops the motion now (drive-side quick stop), whatever state the cyclic loop is in.
    fn quick_stop(&mut self) -> Result<(), Self::Error>;

    /// Removes power from the motor (no torque; the drive needs `enable` to move again).
    fn disable(&mut self) -> Result<(), Self::Error>;
}

/// One reading of a link angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkAngleSample {
    /// Angle, rad, in the convention the sensor was calibrated to.
    pub angle: f64,
    pub stamp: SampleStamp,
}

/// A sensor of a link angle (e.g. the relative angle of two links from two IMUs).
pub trait LinkAngleSensor {
    type Error: core::error::Error + Send + Sync + 'static;

    /// The newest angle. `stamp.counter` only increases when the device produced new data.
    fn read_angle(&mut self) -> Result<LinkAngleSample, Self::Error>;
}

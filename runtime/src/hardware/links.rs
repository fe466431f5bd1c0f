//! The glue between the drives, the spring encoders and the IMUs that the controller's
//! [`DeviceIo`](crate::control::io::DeviceIo) needs on hardware.
//!
//! The controller wants Q3 and Q4 *relative to* L1 and L2, but a BNO055 measures the
//! orientation of the link it sits on with respect to gravity: the IMU on L3 gives L3's
//! absolute angle Q1 + Q3. The driven link's angle Q1 = θ1 − δ1 is known from the motor
//! encoder and the spring encoder of the same cycle, so [`LinkImu`] subtracts it. The three
//! readers share a [`JointBoard`] on which [`DrivenJoint`] and [`BoardedDeflection`] leave the
//! θ and δ they read (the controller reads actuators and springs before the IMUs).
//!
//! Two BNO055s share one I²C bus at 0x28 and 0x29: [`share_i2c`] hands each driver a handle to
//! the bus (the simulated bus, routing to the device addressed, is `drivers::sim::SimI2cBus`).

use crate::drivers::clock::Clock;
use crate::drivers::hal::{Actuator, ActuatorState, LinkAngleSample, LinkAngleSensor};
use crate::drivers::imu::bno055::QuaternionSource;
use crate::drivers::imu::quaternion::wrap_angle;
use crate::drivers::imu::sensor::{ImuLinkSensor, LinkSensorError};
use crate::model::NA;
use embedded_hal::i2c::I2c;
use embedded_hal_bus::i2c::RcDevice;
use std::cell::{Cell, RefCell};
use std::rc::Rc;

/// What the cycle has read so far of each actuated joint.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointReading {
    /// θ, rad (gearbox output), of the last successful drive read.
    pub theta: Option<f64>,
    /// δ = θ − q, rad, of the last successful spring encoder read.
    pub deflection: Option<f64>,
}

/// Shared by the readers of one device (single-threaded control loop).
#[derive(Debug, Clone, Default)]
pub struct JointBoard {
    joints: Rc<Cell<[JointReading; NA]>>,
}

impl JointBoard {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn get(&self, joint: usize) -> JointReading {
        self.joints.get().get(joint).copied().unwrap_or_default()
    }
    fn update(&self, joint: usize, f: impl FnOnce(&mut JointReading)) {
        let mut all = self.joints.get();
        if let Some(j) = all.get_mut(joint) {
            f(j);
        }
        self.joints.set(all);
    }
    /// The driven link's angle q = θ − δ, when both are known.
    pub fn link_angle(&self, joint: usize) -> Option<f64> {
        let j = self.get(joint);
        Some(j.theta? - j.deflection?)
    }
}

/// A drive that leaves its θ on the board.
pub struct DrivenJoint<A> {
    pub drive: A,
    board: JointBoard,
    joint: usize,
}

impl<A: Actuator> DrivenJoint<A> {
    pub fn new(drive: A, board: JointBoard, joint: usize) -> Self {
        DrivenJoint {
            drive,
            board,
            joint,
        }
    }
}

impl<A: Actuator> Actuator for DrivenJoint<A> {
    type Error = A::Error;
    fn read(&mut self) -> Result<ActuatorState, A::Error> {
        let r = self.drive.read();
        let theta = r.as_ref().ok().map(|s| s.position);
        self.board.update(self.joint, |j| j.theta = theta);
        r
    }
    fn command_torque(&mut self, torque: f64) -> Result<(), A::Error> {
        self.drive.command_torque(torque)
    }
    fn enable(&mut self) -> Result<(), A::Error> {
        self.drive.enable()
    }
    fn quick_stop(&mut self) -> Result<(), A::Error> {
        self.drive.quick_stop()
    }
    fn disable(&mut self) -> Result<(), A::Error> {
        self.drive.disable()
    }
}

/// A spring deflection sensor that leaves its δ on the board.
pub struct BoardedDeflection<S> {
    pub sensor: S,
    board: JointBoard,
    joint: usize,
}

impl<S: LinkAngleSensor> BoardedDeflection<S> {
    pub fn new(sensor: S, board: JointBoard, joint: usize) -> Self {
        BoardedDeflection {
            sensor,
            board,
            joint,
        }
    }
}

impl<S: LinkAngleSensor> LinkAngleSensor for BoardedDeflection<S> {
    type Error = S::Error;
    fn read_angle(&mut self) -> Result<LinkAngleSample, S::Error> {
        let r = self.sensor.read_angle();
        let d = r.as_ref().ok().map(|s| s.angle);
        self.board.update(self.joint, |j| j.deflection = d);
        r
    }
}

/// Why a relative link angle could not be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkImuError {
    #[error(transparent)]
    Sensor(#[from] LinkSensorError),
    #[error("Q{}'s angle is unknown this cycle (drive or spring encoder unreadable)", .joint + 1)]
    DrivenLinkUnknown { joint: usize },
}

/// Q3 (or Q4): the IMU's absolute link angle minus the driven link's angle from the board.
pub struct LinkImu<R, L, C> {
    pub sensor: ImuLinkSensor<R, L, C>,
    board: JointBoard,
    joint: usize,
}

impl<R: QuaternionSource, L: QuaternionSource, C: Clock> LinkImu<R, L, C> {
    /// `sensor` gives the absolute angle of the distal link (reference: the device frame);
    /// `joint` is the driven joint (0 for Q3 on L3, 1 for Q4 on L4).
    pub fn new(sensor: ImuLinkSensor<R, L, C>, board: JointBoard, joint: usize) -> Self {
        LinkImu {
            sensor,
            board,
            joint,
        }
    }

    /// Zero calibration at a known pose: `relative` is Q3 (or Q4) now, `driven` Q1 (or Q2).
    pub fn calibrate(&mut self, driven: f64, relative: f64) -> Result<(), LinkSensorError> {
        self.sensor.calibrate(driven + relative)
    }
}

impl<R: QuaternionSource, L: QuaternionSource, C: Clock> LinkAngleSensor for LinkImu<R, L, C> {
    type Error = LinkImuError;
    fn read_angle(&mut self) -> Result<LinkAngleSample, LinkImuError> {
        let absolute = self.sensor.read()?;
        let driven = self
            .board
            .link_angle(self.joint)
            .ok_or(LinkImuError::DrivenLinkUnknown { joint: self.joint })?;
        Ok(LinkAngleSample {
            angle: wrap_angle(absolute.angle - driven),
            stamp: absolute.stamp,
        })
    }
}

/// One handle to the IMUs' I²C bus for each of `N` drivers: embedded-hal-bus's [`RcDevice`]
/// (single-threaded sharing, as the control loop is).
pub fn share_i2c<I: I2c, const N: usize>(bus: I) -> [RcDevice<I>; N] {
    let bus = Rc::new(RefCell::new(bus));
    std::array::from_fn(|_| RcDevice::new(Rc::clone(&bus)))
}

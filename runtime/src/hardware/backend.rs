//! The hardware backend: the controller's [`DeviceIo`] assembled from the real protocol
//! drivers, its start-up configuration and its cyclic exchange.
//!
//! - Q1 and Q2: [`Epos4Drive`]s (CANopen nodes 1 and 2) in cyclic synchronous torque mode,
//!   configured by SDO with drive-side limits derived from the session's limits
//!   ([`drive_limits`]), a 20 ms drive heartbeat watched by the host, the host's heartbeat
//!   watched by the drives (connection loss → quick stop), and quick stop option 6 (decelerate
//!   and *stay* in quick stop active, so the drive keeps holding the leg).
//! - Spring deflections: CiA 406 encoders (nodes 3 and 4, see [`crate::drivers::cia406`]).
//! - Q3 and Q4: two BNO055s (0x28 on L3, 0x29 on L4) on one I²C bus, through
//!   [`ImuLinkSensor`] with the device frame as reference and [`LinkImu`] for the relative
//!   angle; zero-calibrated at the start pose, which the encoders and the model's loop
//!   closure give ([`HardwareBackend::calibrate_imus`]).
//!
//! Every control period ([`HardwareBackend::cycle`]): the controller reads everything (the
//! TPDOs of the last SYNC) and streams its torques (RPDO); a latched protective stop or a
//! driver failure quick-stops both drives at once (by SDO, or by the broadcast path of last
//! resort if the drivers cannot be trusted); then the host heartbeat (when due) and the SYNC
//! that makes the drives apply the torques and sample again.

// Joint-indexed arrays are walked in parallel: an index reads more plainly than zips.
#![allow(clippy::needless_range_loop)]

use super::links::{BoardedDeflection, DrivenJoint, JointBoard, LinkImu};
use crate::control::io::DeviceIo;
use crate::control::{Controller, CycleReport};
use crate::drivers::can::{BusError, CanBus};
use crate::drivers::canopen::master::MasterError;
use crate::drivers::canopen::sdo_client::{SdoClient, SdoError};
use crate::drivers::canopen::{BusMaster, NodeId};
use crate::drivers::cia402::epos4::broadcast_quick_stop;
use crate::drivers::cia402::objects as obj;
use crate::drivers::cia402::{DriveError, Epos4Config, Epos4Drive, JointLimits};
use crate::drivers::cia406::{SpringEncoder, SpringEncoderConfig, SpringEncoderError};
use crate::drivers::clock::Clock;
use crate::drivers::hal::Actuator;
use crate::drivers::imu::link_angle::AngleMethod;
use crate::drivers::imu::{
    Bno055Address, Bno055Imu, FixedReference, ImuError, ImuLinkSensor, LinkAngleEstimator,
    LinkSensorError, Quaternion,
};
use crate::model::{DeviceModel, LegModel, NA};
use crate::safety::SafetyLimits;
use crate::sea::SeaParameters;
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use std::time::Duration;

/// Host node id on the bus (heartbeat producer).
pub const HOST_NODE: u8 = 100;
/// Default node ids: drives Q1, Q2; spring encoders Q1, Q2.
pub const DRIVE_NODES: [u8; NA] = [1, 2];
pub const SPRING_NODES: [u8; NA] = [3, 4];
/// Quick stop option code written to 0x605A: quick stop ramp, then stay in quick stop active
/// (the drive keeps holding instead of dropping to switch on disabled with no torque).
pub const QUICK_STOP_HOLD: i16 = 6;
/// Encoder increments per motor turn of the EC 90 flat's encoder (1024 lines × 4).
pub const MOTOR_INCREMENTS_PER_TURN: u32 = 4096 * 4;
/// The BNO055 addresses: L3's, L4's.
pub const IMU_ADDRESSES: [Bno055Address; NA] = [Bno055Address::X28, Bno055Address::X29];

/// Everything the backend needs to know about the hardware.
#[derive(Debug, Clone, PartialEq)]
pub struct HardwareConfig {
    pub period: Duration,
    pub host: NodeId,
    pub host_heartbeat_period: Duration,
    pub drives: [Epos4Config; NA],
    pub springs: [SpringEncoderConfig; NA],
    pub imu_addresses: [Bno055Address; NA],
    /// Unchanged IMU data tolerated (BNO055: 10 fusion periods).
    pub imu_freeze_timeout: Duration,
    pub quick_stop_option: i16,
}

/// Drive-side limits of joint `joint` (a second line of defence behind the controller's,
/// wider than it so that it never trips first in a sound session): motor-side position range
/// = the joint's range widened by the largest spring deflection plus 0.1 rad; speed twice the
/// supervisor's joint speed limit; torque the actuator's limit.
pub fn drive_limits(limits: &SafetyLimits, sea: &SeaParameters, joint: usize) -> JointLimits {
    let (lo, hi) = limits.joint_limits[joint.min(NA - 1)];
    let deflection = limits.max_spring_torque / sea.stiffness + 0.1;
    JointLimits {
        min_position: lo - deflection,
        max_position: hi + deflection,
        max_velocity: 2.0 * limits.max_joint_speed,
        max_torque: sea.max_torque,
    }
}

/// Why the hardware could not be brought up.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    #[error("invalid node id {0}")]
    NodeId(u8),
    #[error("drive Q{}: {source}", .joint + 1)]
    Drive {
        joint: usize,
        #[source]
        source: DriveError,
    },
    #[error("drive Q{}: quick stop option 0x605A: {source}", .joint + 1)]
    QuickStopOption {
        joint: usize,
        #[source]
        source: SdoError,
    },
    #[error("spring encoder Q{}: {source}", .joint + 1)]
    Spring {
        joint: usize,
        #[source]
        source: SpringEncoderError,
    },
    #[error("IMU {which}: {source}")]
    Imu {
        which: &'static str,
        #[source]
        source: ImuError,
    },
    #[error("IMU {which}: calibration: {source}")]
    ImuCalibration {
        which: &'static str,
        #[source]
        source: LinkSensorError,
    },
    #[error("start pose: {0}")]
    StartPose(String),
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    #[error("bus master: {0}")]
    Master(#[from] MasterError),
}

const IMU_NAMES: [&str; NA] = ["L3 (Q3)", "L4 (Q4)"];

impl HardwareConfig {
    /// The configuration for a session with `limits` at `period` on actuators `sea`.
    pub fn for_session(
        limits: &SafetyLimits,
        sea: &[SeaParameters; NA],
        period: Duration,
    ) -> Result<Self, HardwareError> {
        let node = |id: u8| NodeId::new(id).map_err(|_| HardwareError::NodeId(id));
        let host = node(HOST_NODE)?;
        let mut drives = Vec::with_capacity(NA);
        let mut springs = Vec::with_capacity(NA);
        for joint in 0..NA {
            let mut c = Epos4Config::new(
                node(DRIVE_NODES[joint])?,
                MOTOR_INCREMENTS_PER_TURN,
                sea[joint].gear_ratio,
                drive_limits(limits, &sea[joint], joint),
            );
            c.cycle_period = period;
            // The drive stops on its own when the host has been silent for 50 ms.
            c.host_heartbeat = Some((host, Duration::from_millis(50)));
            drives.push(c);
            springs.push(SpringEncoderConfig::new(node(SPRING_NODES[joint])?));
        }
        let (Ok(drives), Ok(springs)) = (drives.try_into(), springs.try_into()) else {
            return Err(HardwareError::NodeId(0));
        };
        Ok(HardwareConfig {
            period,
            host,
            host_heartbeat_period: Duration::from_millis(10),
            drives,
            springs,
            imu_addresses: IMU_ADDRESSES,
            imu_freeze_timeout: Duration::from_millis(100),
            quick_stop_option: QUICK_STOP_HOLD,
        })
    }
}

pub type HwActuator<B> = DrivenJoint<Epos4Drive<B>>;
pub type HwDeflection<B> = BoardedDeflection<SpringEncoder<B>>;
pub type HwImu<I, D, C> = LinkImu<FixedReference, Bno055Imu<I, D>, C>;
pub type HardwareIo<B, I, D, C> = DeviceIo<HwActuator<B>, HwDeflection<B>, HwImu<I, D, C>>;

/// When and why the backend quick-stopped the drives.
#[derive(Debug, Clone, PartialEq)]
pub struct QuickStopRecord {
    /// Controller time, s.
    pub t: f64,
    pub cause: String,
    /// Drives whose SDO quick stop failed (the broadcast frame was sent to all then).
    pub failed: Vec<String>,
}

/// The assembled hardware: the controller's devices and the bus master.
pub struct HardwareBackend<B: CanBus, I: I2c, D: DelayNs, C: Clock> {
    pub io: HardwareIo<B, I, D, C>,
    pub master: BusMaster<B>,
    pub board: JointBoard,
    config: HardwareConfig,
    quick_stop: Option<QuickStopRecord>,
}

impl<B, I, D, C> HardwareBackend<B, I, D, C>
where
    B: CanBus,
    I: I2c,
    D: DelayNs,
    C: Clock + Clone,
{
    /// Opens and configures everything: both drives (SDO configuration, NMT operational,
    /// power stage off), the spring encoders, the IMUs (chip id, reset, IMU fusion mode).
    /// `open_bus` is called once per participant (2 drives, 2 encoders, the master).
    pub fn connect(
        config: HardwareConfig,
        mut open_bus: impl FnMut() -> Result<B, BusError>,
        i2c: [I; NA],
        delays: [D; NA],
        clock: C,
    ) -> Result<Self, HardwareError> {
        let board = JointBoard::new();
        let mut master = BusMaster::new(
            open_bus()?,
            Some((config.host, config.host_heartbeat_period)),
        );
        master.service_heartbeat()?;
        let mut actuators = Vec::with_capacity(NA);
        let mut deflection = Vec::with_capacity(NA);
        for joint in 0..NA {
            let mut drive = Epos4Drive::new(open_bus()?, config.drives[joint].clone())
                .map_err(|source| HardwareError::Drive { joint, source })?;
            drive
                .configure()
                .map_err(|source| HardwareError::Drive { joint, source })?;
            let sdo = SdoClient::new(drive.node_id(), config.drives[joint].sdo_timeout);
            sdo.download(
                drive.bus_mut(),
                obj::QUICK_STOP_OPTION,
                0,
                &config.quick_stop_option.to_le_bytes(),
                &mut |_, _| {},
            )
            .map_err(|source| HardwareError::QuickStopOption { joint, source })?;
            master.service_heartbeat()?;
            let mut spring = SpringEncoder::new(open_bus()?, config.springs[joint]);
            spring
                .configure()
                .map_err(|source| HardwareError::Spring { joint, source })?;
            actuators.push(DrivenJoint::new(drive, board.clone(), joint));
            deflection.push(BoardedDeflection::new(spring, board.clone(), joint));
        }
        let mut imus = Vec::with_capacity(NA);
        for (joint, (bus, delay)) in i2c.into_iter().zip(delays).enumerate() {
            let which = IMU_NAMES[joint];
            let mut imu = Bno055Imu::new(bus, delay, config.imu_addresses[joint]);
            imu.init()
                .map_err(|source| HardwareError::Imu { which, source })?;
            let sensor = ImuLinkSensor::new(
                FixedReference(Quaternion::IDENTITY),
                imu,
                clock.clone(),
                LinkAngleEstimator::with_z_normal(AngleMethod::RelativeQuaternion),
                config.imu_freeze_timeout,
            );
            imus.push(LinkImu::new(sensor, board.clone(), joint));
        }
        let (Ok(actuators), Ok(deflection), Ok(imus)) = (
            <[_; NA]>::try_from(actuators),
            <[_; NA]>::try_from(deflection),
            <[_; NA]>::try_from(imus),
        ) else {
            return Err(HardwareError::StartPose("device count".into()));
        };
        Ok(HardwareBackend {
            io: DeviceIo {
                actuators,
                deflection,
                imus,
            },
            master,
            board,
            config,
            quick_stop: None,
        })
    }

    pub fn config(&self) -> &HardwareConfig {
        &self.config
    }

    /// Zero calibration of both IMUs at the present (resting) pose: Q1, Q2 from the motor
    /// and spring encoders, Q3, Q4 from the model's loop closure at them (`passive`).
    /// Returns [Q1, Q2] and [Q3, Q4].
    pub fn calibrate_imus(
        &mut self,
        passive: impl FnOnce([f64; NA]) -> Result<[f64; NA], String>,
    ) -> Result<([f64; NA], [f64; NA]), HardwareError> {
        let mut qa = [0.0; NA];
        for joint in 0..NA {
            let theta = self.io.actuators[joint]
                .read()
                .map_err(|source| HardwareError::Drive { joint, source })?
                .position;
            let delta = self.io.deflection[joint]
                .sensor
                .read()
                .map_err(|source| HardwareError::Spring { joint, source })?
                .angle;
            qa[joint] = theta - delta;
        }
        let relative = passive(qa).map_err(HardwareError::StartPose)?;
        for joint in 0..NA {
            self.io.imus[joint]
                .calibrate(qa[joint], relative[joint])
                .map_err(|source| HardwareError::ImuCalibration {
                    which: IMU_NAMES[joint],
                    source,
                })?;
        }
        Ok((qa, relative))
    }

    /// The quick stop the backend issued, if any.
    pub fn quick_stop(&self) -> Option<&QuickStopRecord> {
        self.quick_stop.as_ref()
    }

    /// Quick-stops both drives now (once per session): by SDO through each driver, and by
    /// the broadcast frames of last resort for any driver that failed to.
    pub fn quick_stop_all(&mut self, t: f64, cause: String) {
        if self.quick_stop.is_some() {
            return;
        }
        let mut failed = Vec::new();
        let mut nodes = Vec::new();
        for (i, a) in self.io.actuators.iter_mut().enumerate() {
            if let Err(e) = a.quick_stop() {
                failed.push(format!("Q{}: {e}", i + 1));
                nodes.push(a.drive.node_id());
            }
        }
        if !nodes.is_empty() {
            let _ = broadcast_quick_stop(self.master.bus_mut(), &nodes);
        }
        self.quick_stop = Some(QuickStopRecord { t, cause, failed });
    }

    /// One control period at controller time `t`: the controller's cycle, a quick stop of
    /// both drives if a stop is latched, then host heartbeat and SYNC.
    pub fn cycle<M: LegModel, Dm: DeviceModel>(
        &mut self,
        controller: &mut Controller<M, Dm>,
        t: f64,
    ) -> CycleReport {
        let report = controller.step(&mut self.io, t);
        if report.mode.latched() && self.quick_stop.is_none() {
            let cause = controller
                .events()
                .events()
                .iter()
                .rev()
                .find(|e| {
                    !matches!(
                        e.kind,
                        crate::safety::events::EventKind::SessionStart
                            | crate::safety::events::EventKind::AtRest
                    )
                })
                .map(|e| format!("{:?}: {}", e.kind, e.cause))
                .unwrap_or_else(|| format!("{:?}", report.mode));
            self.quick_stop_all(t, cause);
        }
        if let Err(e) = self.master.sync() {
            // The cyclic exchange itself is broken: stop the drives by every means left.
            self.quick_stop_all(t, format!("SYNC could not be sent: {e}"));
        }
        report
    }
}

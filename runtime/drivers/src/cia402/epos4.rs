//! The Maxon EPOS4 driver: one CiA 402 drive in cyclic synchronous torque mode, as an
//! [`Actuator`]. `configure` sets the node up by SDO (mode 10, drive-side limits from the
//! patient's limits, PDO mapping, heartbeats, connection-loss reaction) and starts it; from
//! then on every control period the host reads the drive's transmit PDOs (statusword,
//! position, torque; velocity) that it sent on the last SYNC, and streams the target torque by
//! receive PDO, which the drive applies on the next SYNC.
//!
//! PDO layout (all synchronous, transmission type 1):
//! - RPDO1 (0x200 + n): 0x6071 target torque, INTEGER16.
//! - TPDO1 (0x180 + n): 0x6041 statusword UNSIGNED16, 0x6064 position INTEGER32,
//!   0x6077 torque INTEGER16.
//! - TPDO2 (0x280 + n): 0x606C velocity INTEGER32.
//!
//! At 1 Mbit/s one cycle with two drives (SYNC, 2 RPDO, 4 TPDO) is about 0.65 ms of bus time,
//! which fits a 1 kHz loop; more drives need a slower loop or fewer PDOs.
//!
//! Failures the driver detects and latches (reported by `read`/`command_torque` until
//! cleared): the drive in fault (statusword, usually with an EMCY), an EMCY error, the drive
//! leaving "operation enabled" on its own, its heartbeat lost, its PDOs stale for more than
//! `max_stale_cycles` SYNCs (dropped frames, silent node), an unexpected boot-up. A lost
//! RPDO cannot be seen by the host (CANopen does not acknowledge PDOs): the drive keeps the
//! previous torque for that cycle.

use super::objects as obj;
use super::state::{Command, DriveState, next_command_to_enable, transition};
use super::units::{DriveUnits, Polarity, UnitError};
use crate::can::{BusError, CanBus, CanFrame};
use crate::canopen::cob::{self, NodeId, PdoNumber};
use crate::canopen::emcy::Emergency;
use crate::canopen::heartbeat::{self, HeartbeatConsumer, HeartbeatLost};
use crate::canopen::nmt::{self, NmtCommand, NmtState, NmtTarget};
use crate::canopen::pdo::{self, MappedObject, PdoConfig, PdoDirection, PdoMapping, SdoWrite};
use crate::canopen::sdo::SdoAbortCode;
use crate::canopen::sdo_client::{SdoClient, SdoError};
use crate::hal::{Actuator, ActuatorState, SampleStamp};
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::time::Duration;
use embedded_can::Frame;

/// The patient's (or the device's) limits for one joint, at the gearbox output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// rad.
    pub min_position: f64,
    /// rad.
    pub max_position: f64,
    /// rad/s, magnitude.
    pub max_velocity: f64,
    /// N·m, magnitude.
    pub max_torque: f64,
}

/// Everything the driver needs to know about one drive and its joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Epos4Config {
    pub node_id: NodeId,
    /// Encoder increments per motor turn (4 × lines for a quadrature encoder).
    pub increments_per_motor_turn: u32,
    /// Motor turns per output turn.
    pub gear_ratio: f64,
    pub polarity: Polarity,
    /// Encoder reading at θ = 0.
    pub zero_offset_increments: i32,
    /// Mirrored into the drive (0x607D, 0x6080, 0x6072) and enforced on commands.
    pub limits: JointLimits,
    /// The SYNC period (written to 0x1006 and 0x60C2).
    pub cycle_period: Duration,
    /// The drive's heartbeat period (0x1017).
    pub heartbeat_period: Duration,
    /// How long the host tolerates silence from the drive.
    pub heartbeat_timeout: Duration,
    /// Host node id and the time the drive tolerates silence from the host (0x1016); `None`
    /// leaves the drive without a host watchdog.
    pub host_heartbeat: Option<(NodeId, Duration)>,
    pub sdo_timeout: Duration,
    /// SYNCs the newest sample may lag behind before `read` fails.
    pub max_stale_cycles: u32,
    /// How long `read` waits for the sample of the latest SYNC when it has not arrived yet.
    pub sample_wait: Duration,
    /// How long a state machine transition may take.
    pub state_change_timeout: Duration,
}

impl Epos4Config {
    /// A configuration with the usual timing: 1 ms cycle, 20 ms drive heartbeat (60 ms
    /// timeout), 50 ms SDO timeout, 3 stale cycles tolerated, no host watchdog.
    pub fn new(
        node_id: NodeId,
        increments_per_motor_turn: u32,
        gear_ratio: f64,
        limits: JointLimits,
    ) -> Self {
        Epos4Config {
            node_id,
            increments_per_motor_turn,
            gear_ratio,
            polarity: Polarity::Normal,
            zero_offset_increments: 0,
            limits,
            cycle_period: Duration::from_millis(1),
            heartbeat_period: Duration::from_millis(20),
            heartbeat_timeout: Duration::from_millis(60),
            host_heartbeat: None,
            sdo_timeout: Duration::from_millis(50),
            max_stale_cycles: 3,
            sample_wait: Duration::from_micros(500),
            state_change_timeout: Duration::from_millis(100),
        }
    }

    fn validate(&self) -> Result<(), DriveError> {
        let node = self.node_id;
        let bad = |field: &'static str, why: String| Err(DriveError::Config { node, field, why });
        let l = &self.limits;
        for (field, v) in [
            ("limits.min_position", l.min_position),
            ("limits.max_position", l.max_position),
            ("limits.max_velocity", l.max_velocity),
            ("limits.max_torque", l.max_torque),
            ("gear_ratio", self.gear_ratio),
        ] {
            if !v.is_finite() {
                return bad(field, format!("must be finite, got {v}"));
            }
        }
        if l.min_position >= l.max_position {
            return bad(
                "limits",
                format!(
                    "min_position {} must be below max_position {}",
                    l.min_position, l.max_position
                ),
            );
        }
        if l.max_velocity <= 0.0 {
            return bad(
                "limits.max_velocity",
                format!("must be positive, got {}", l.max_velocity),
            );
        }
        if l.max_torque <= 0.0 {
            return bad(
                "limits.max_torque",
                format!("must be positive, got {}", l.max_torque),
            );
        }
        if self.gear_ratio <= 0.0 {
            return bad(
                "gear_ratio",
                format!("must be positive, got {}", self.gear_ratio),
            );
        }
        if self.increments_per_motor_turn == 0 {
            return bad("increments_per_motor_turn", "must be positive".into());
        }
        let cycle_us = self.cycle_period.as_micros();
        if cycle_us == 0 || cycle_us > u128::from(u32::MAX) {
            return bad(
                "cycle_period",
                format!(
                    "{:?} is not a 0x1006 period (1 µs .. 71 min)",
                    self.cycle_period
                ),
            );
        }
        if interpolation_period(self.cycle_period).is_none() {
            return bad(
                "cycle_period",
                format!(
                    "{:?} has no 0x60C2 representation (value 1..=255 × 10^-6..-3 s)",
                    self.cycle_period
                ),
            );
        }
        let ms = |d: Duration| d.as_millis();
        if ms(self.heartbeat_period) == 0 || ms(self.heartbeat_period) > u128::from(u16::MAX) {
            return bad(
                "heartbeat_period",
                format!("{:?} is not 1..=65535 ms", self.heartbeat_period),
            );
        }
        if self.heartbeat_timeout <= self.heartbeat_period {
            return bad(
                "heartbeat_timeout",
                format!(
                    "{:?} must exceed the heartbeat period {:?}",
                    self.heartbeat_timeout, self.heartbeat_period
                ),
            );
        }
        if let Some((_, timeout)) = self.host_heartbeat
            && (ms(timeout) == 0 || ms(timeout) > u128::from(u16::MAX))
        {
            return bad(
                "host_heartbeat",
                format!("timeout {timeout:?} is not 1..=65535 ms"),
            );
        }
        if self.sdo_timeout.is_zero() {
            return bad("sdo_timeout", "must be positive".into());
        }
        Ok(())
    }
}

/// 0x60C2 (value, index) for a period: value × 10^index s, value 1..=255, index −6..=−3.
pub fn interpolation_period(period: Duration) -> Option<(u8, i8)> {
    let us = period.as_micros();
    if Duration::from_micros(us as u64) != period {
        return None;
    }
    [(-3i8, 1000u128), (-4, 100), (-5, 10), (-6, 1)]
        .into_iter()
        .find(|(_, unit)| us.is_multiple_of(*unit) && (1..=255).contains(&(us / unit)))
        .map(|(index, unit)| ((us / unit) as u8, index))
}

/// What `configure` learnt about the drive.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DriveInfo {
    /// 0x1000.
    pub device_type: u32,
    /// 0x1008, if the device has one.
    pub name: Option<String>,
    /// 0x6076, mN·m.
    pub rated_torque_mnm: u32,
}

/// A failure of the drive or of the link to it, latched until cleared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NodeFailure {
    #[error("{node} is in {state} (statusword {statusword:#06x}){}", emergency_suffix(.emergency))]
    Fault {
        node: NodeId,
        state: DriveState,
        statusword: u16,
        emergency: Option<Emergency>,
    },
    #[error("{node} reported {emergency}")]
    Emergency { node: NodeId, emergency: Emergency },
    #[error(transparent)]
    HeartbeatLost(HeartbeatLost),
    #[error("{node}: newest sample is from SYNC {sample_sync}, {} SYNCs behind SYNC {current_sync} (at most {max} tolerated)", current_sync - sample_sync)]
    Stale {
        node: NodeId,
        sample_sync: u64,
        current_sync: u64,
        max: u32,
    },
    #[error("{node} left operation enabled on its own: now {state:?}")]
    LeftOperationEnabled {
        node: NodeId,
        state: Option<DriveState>,
    },
    #[error("{node} sent a boot-up message: it was reset and must be configured again")]
    Rebooted { node: NodeId },
}

fn emergency_suffix(emergency: &Option<Emergency>) -> String {
    emergency.map(|e| format!(", last {e}")).unwrap_or_default()
}

/// An operation of the driver that failed.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    #[error("configuration of {node}: {field}: {why}")]
    Config {
        node: NodeId,
        field: &'static str,
        why: String,
    },
    #[error(transparent)]
    Sdo(#[from] SdoError),
    #[error("{node}: bus error: {source}")]
    Bus {
        node: NodeId,
        #[source]
        source: BusError,
    },
    #[error(transparent)]
    Node(NodeFailure),
    #[error("{node} is not configured: call configure first")]
    NotConfigured { node: NodeId },
    #[error("{node} is not enabled (last state {state:?}): torque not sent")]
    NotEnabled {
        node: NodeId,
        state: Option<DriveState>,
    },
    #[error("{node}: torque command {value} is not finite")]
    InvalidTorque { node: NodeId, value: f64 },
    #[error("{node}: {index:#06x}:{subindex:02x} holds {got} bytes where {expected} were expected")]
    ObjectLength {
        node: NodeId,
        index: u16,
        subindex: u8,
        expected: usize,
        got: usize,
    },
    #[error("{node} is not a CiA 402 drive: device type {device_type:#010x}")]
    WrongDevice { node: NodeId, device_type: u32 },
    #[error("{node} did not accept cyclic synchronous torque mode: mode display {displayed}")]
    ModeNotAccepted { node: NodeId, displayed: i8 },
    #[error("{node}: {quantity}: {source}")]
    Units {
        node: NodeId,
        quantity: &'static str,
        #[source]
        source: UnitError,
    },
    #[error("{node} did not reach {target} within {timeout:?} (last {last:?})")]
    StateTimeout {
        node: NodeId,
        target: DriveState,
        last: Option<DriveState>,
        timeout: Duration,
    },
    #[error("{node} cannot be enabled from {state}: {}", if state.is_fault() { "reset the fault first" } else { "wait for the drive" })]
    CannotEnable { node: NodeId, state: DriveState },
}

/// The RPDO1 mapping: target torque.
pub fn rpdo1_mapping() -> PdoMapping {
    PdoMapping::new(vec![MappedObject::new(obj::TARGET_TORQUE, 0, 16)]).unwrap_or_default()
}

/// The TPDO1 mapping: statusword, position, torque.
pub fn tpdo1_mapping() -> PdoMapping {
    PdoMapping::new(vec![
        MappedObject::new(obj::STATUSWORD, 0, 16),
        MappedObject::new(obj::POSITION_ACTUAL, 0, 32),
        MappedObject::new(obj::TORQUE_ACTUAL, 0, 16),
    ])
    .unwrap_or_default()
}

/// The TPDO2 mapping: velocity.
pub fn tpdo2_mapping() -> PdoMapping {
    PdoMapping::new(vec![MappedObject::new(obj::VELOCITY_ACTUAL, 0, 32)]).unwrap_or_default()
}

/// The SDO request that quick-stops a drive: controlword 0x6040 := 0x0002, expedited
/// (`2B 40 60 00 02 00 00 00` on 0x600 + node).
pub fn quick_stop_frame(node: NodeId) -> CanFrame {
    let [lo, hi] = Command::QuickStop.controlword().to_le_bytes();
    let [index_lo, index_hi] = obj::CONTROLWORD.to_le_bytes();
    CanFrame::sdo(
        cob::sdo_rx(node),
        [0x2B, index_lo, index_hi, 0x00, lo, hi, 0x00, 0x00],
    )
}

/// Sends a quick stop to every listed drive without waiting for anything: the path of last
/// resort when the control loop (or the driver objects) cannot be trusted. Returns the first
/// bus error, after trying every node.
pub fn broadcast_quick_stop<B: CanBus>(bus: &mut B, nodes: &[NodeId]) -> Result<(), BusError> {
    let mut first_error = None;
    for &node in nodes {
        if let Err(e) = bus.send(&quick_stop_frame(node))
            && first_error.is_none()
        {
            first_error = Some(e);
        }
    }
    first_error.map_or(Ok(()), Err)
}

#[derive(Debug, Clone, Copy)]
struct RawSample {
    statusword: u16,
    position: i32,
    torque: i16,
    sync: u64,
    time: Duration,
}

#[derive(Debug, Clone, Copy)]
struct RawVelocity {
    rpm: i32,
    sync: u64,
}

/// Everything learnt from frames of (or for) this node, whoever is waiting for what.
struct Monitor {
    node: NodeId,
    heartbeat: HeartbeatConsumer,
    syncs_seen: u64,
    emergency: Option<Emergency>,
    last_emergency: Option<Emergency>,
    sample: Option<RawSample>,
    velocity: Option<RawVelocity>,
    rebooted: bool,
    expect_boot: bool,
    tpdo1: PdoMapping,
    tpdo2: PdoMapping,
}

fn le_i32(b: &[u8]) -> i32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    i32::from_le_bytes(a)
}
fn le_i16(b: &[u8]) -> i16 {
    i16::from_le_bytes([b[0], b[1]])
}
fn le_u16(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}

impl Monitor {
    fn handle(&mut self, frame: &CanFrame, now: Duration) {
        let Some(id) = frame.standard_id() else {
            return;
        };
        let data = frame.data();
        let node = self.node;
        if id == cob::SYNC {
            self.syncs_seen += 1;
        } else if id == cob::emcy(node) {
            if let Some(e) = Emergency::from_bytes(data) {
                self.last_emergency = Some(e);
                self.emergency = if e.is_reset() { None } else { Some(e) };
            }
        } else if id == cob::heartbeat(node) {
            if let Some(state) = heartbeat::decode(data) {
                if state == NmtState::BootUp && !self.expect_boot {
                    self.rebooted = true;
                }
                self.heartbeat.on_heartbeat(now, state);
            }
        } else if id == cob::tpdo(node, PdoNumber::FIRST) {
            let (Some(sw), Some(pos), Some(tq)) = (
                self.tpdo1.locate(obj::STATUSWORD, 0),
                self.tpdo1.locate(obj::POSITION_ACTUAL, 0),
                self.tpdo1.locate(obj::TORQUE_ACTUAL, 0),
            ) else {
                return;
            };
            if data.len() == self.tpdo1.byte_len() {
                self.sample = Some(RawSample {
                    statusword: le_u16(&data[sw.0..]),
                    position: le_i32(&data[pos.0..]),
                    torque: le_i16(&data[tq.0..]),
                    sync: self.syncs_seen,
                    time: now,
                });
            }
        } else if id == cob::tpdo(node, PdoNumber::SECOND)
            && let Some((offset, _)) = self.tpdo2.locate(obj::VELOCITY_ACTUAL, 0)
            && data.len() == self.tpdo2.byte_len()
        {
            self.velocity = Some(RawVelocity {
                rpm: le_i32(&data[offset..]),
                sync: self.syncs_seen,
            });
        }
    }

    fn state(&self) -> Option<DriveState> {
        self.sample
            .and_then(|s| DriveState::from_statusword(s.statusword))
    }

    /// The SYNC count of the older of the two transmit PDOs.
    fn sample_sync(&self) -> Option<u64> {
        Some(self.sample?.sync.min(self.velocity?.sync))
    }
}

/// One EPOS4 (or any CiA 402 drive with the same objects) on a CAN bus.
pub struct Epos4Drive<B: CanBus> {
    bus: B,
    config: Epos4Config,
    sdo: SdoClient,
    monitor: Monitor,
    units: Option<DriveUnits>,
    info: Option<DriveInfo>,
    enabled: bool,
    latched: Option<NodeFailure>,
}

impl<B: CanBus> Epos4Drive<B> {
    /// Checks the configuration; talks to nothing (call `configure`).
    pub fn new(bus: B, config: Epos4Config) -> Result<Self, DriveError> {
        config.validate()?;
        let node = config.node_id;
        Ok(Epos4Drive {
            bus,
            sdo: SdoClient::new(node, config.sdo_timeout),
            monitor: Monitor {
                node,
                heartbeat: HeartbeatConsumer::new(node, config.heartbeat_timeout),
                syncs_seen: 0,
                emergency: None,
                last_emergency: None,
                sample: None,
                velocity: None,
                rebooted: false,
                expect_boot: true,
                tpdo1: tpdo1_mapping(),
                tpdo2: tpdo2_mapping(),
            },
            config,
            units: None,
            info: None,
            enabled: false,
            latched: None,
        })
    }

    pub fn node_id(&self) -> NodeId {
        self.config.node_id
    }
    pub fn config(&self) -> &Epos4Config {
        &self.config
    }
    /// Unit conversions, once `configure` has read the rated torque.
    pub fn units(&self) -> Option<&DriveUnits> {
        self.units.as_ref()
    }
    pub fn info(&self) -> Option<&DriveInfo> {
        self.info.as_ref()
    }
    /// The drive state from the newest statusword received.
    pub fn state(&self) -> Option<DriveState> {
        self.monitor.state()
    }
    /// The newest EMCY this node sent (also error resets).
    pub fn last_emergency(&self) -> Option<Emergency> {
        self.monitor.last_emergency
    }
    /// The latched failure, if any.
    pub fn failure(&self) -> Option<&NodeFailure> {
        self.latched.as_ref()
    }
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }
    pub fn bus(&self) -> &B {
        &self.bus
    }
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    fn node(&self) -> NodeId {
        self.config.node_id
    }

    fn bus_error(&self, source: BusError) -> DriveError {
        DriveError::Bus {
            node: self.node(),
            source,
        }
    }

    fn send(&mut self, frame: &CanFrame) -> Result<(), DriveError> {
        self.bus.send(frame).map_err(|e| self.bus_error(e))
    }

    fn sdo_read(&mut self, index: u16, subindex: u8) -> Result<Vec<u8>, DriveError> {
        let monitor = &mut self.monitor;
        Ok(self
            .sdo
            .upload(&mut self.bus, index, subindex, &mut |f, t| {
                monitor.handle(f, t)
            })?)
    }

    fn sdo_write(&mut self, write: &SdoWrite) -> Result<(), DriveError> {
        let monitor = &mut self.monitor;
        Ok(self.sdo.download(
            &mut self.bus,
            write.index,
            write.subindex,
            &write.data,
            &mut |f, t| monitor.handle(f, t),
        )?)
    }

    fn read_fixed<const N: usize>(
        &mut self,
        index: u16,
        subindex: u8,
    ) -> Result<[u8; N], DriveError> {
        let bytes = self.sdo_read(index, subindex)?;
        bytes
            .as_slice()
            .try_into()
            .map_err(|_| DriveError::ObjectLength {
                node: self.node(),
                index,
                subindex,
                expected: N,
                got: bytes.len(),
            })
    }

    /// Reads the statusword by SDO; being the freshest word known, it also replaces the one
    /// of the newest sample.
    fn read_statusword(&mut self) -> Result<u16, DriveError> {
        let statusword = u16::from_le_bytes(self.read_fixed(obj::STATUSWORD, 0)?);
        if let Some(sample) = self.monitor.sample.as_mut() {
            sample.statusword = statusword;
        }
        Ok(statusword)
    }

    fn write_controlword(&mut self, command: Command) -> Result<(), DriveError> {
        self.sdo_write(&SdoWrite::u16(obj::CONTROLWORD, 0, command.controlword()))
    }

    fn units_error(&self, quantity: &'static str) -> impl Fn(UnitError) -> DriveError + use<B> {
        let node = self.node();
        move |source| DriveError::Units {
            node,
            quantity,
            source,
        }
    }

    /// Sets the node up and starts it (NMT operational, PDOs streaming on SYNC), leaving the
    /// power stage off: switch on disabled, or fault if it was faulted. Clears every latched
    /// failure. Safe to call again after a reboot or a lost link.
    pub fn configure(&mut self) -> Result<DriveInfo, DriveError> {
        let node = self.node();
        self.enabled = false;
        self.latched = None;
        self.units = None;
        self.monitor.heartbeat.disarm();
        self.monitor.rebooted = false;
        self.monitor.expect_boot = true;
        self.monitor.sample = None;
        self.monitor.velocity = None;
        self.monitor.emergency = None;

        // PDOs stop while the node is reconfigured.
        let frame = nmt::command_frame(NmtCommand::EnterPreOperational, NmtTarget::Node(node))
            .map_err(|e| DriveError::Config {
                node,
                field: "node_id",
                why: e.to_string(),
            })?;
        self.send(&frame)?;

        let device_type = u32::from_le_bytes(self.read_fixed(obj::DEVICE_TYPE, 0)?);
        if device_type & 0xFFFF != obj::PROFILE_CIA402 {
            return Err(DriveError::WrongDevice { node, device_type });
        }
        let name = match self.sdo_read(obj::MANUFACTURER_DEVICE_NAME, 0) {
            Ok(bytes) => Some(
                String::from_utf8_lossy(&bytes)
                    .trim_end_matches('\0')
                    .to_string(),
            ),
            Err(DriveError::Sdo(e)) if e.abort_code() == Some(SdoAbortCode::NO_OBJECT) => None,
            Err(e) => return Err(e),
        };

        // Whatever the drive did before, its power stage is off from here until `enable`.
        self.write_controlword(Command::DisableVoltage)?;
        self.sdo_write(&SdoWrite::u16(obj::TARGET_TORQUE, 0, 0))?;

        let rated_torque_mnm = u32::from_le_bytes(self.read_fixed(obj::MOTOR_RATED_TORQUE, 0)?);
        let c = &self.config;
        let units = DriveUnits::new(
            c.increments_per_motor_turn,
            c.gear_ratio,
            c.polarity,
            c.zero_offset_increments,
            rated_torque_mnm,
        )
        .map_err(self.units_error("drive units"))?;

        self.sdo_write(&SdoWrite::i8(obj::MODES_OF_OPERATION, 0, obj::MODE_CST))?;
        let displayed = i8::from_le_bytes(self.read_fixed(obj::MODES_OF_OPERATION_DISPLAY, 0)?);
        if displayed != obj::MODE_CST {
            return Err(DriveError::ModeNotAccepted { node, displayed });
        }

        // Drive-side limits: a second, independent line of defence behind the host's.
        let l = self.config.limits;
        let max_torque = units
            .max_torque_permille(l.max_torque)
            .map_err(self.units_error("limits.max_torque"))?;
        let max_speed = units
            .max_motor_speed_rpm(l.max_velocity)
            .map_err(self.units_error("limits.max_velocity"))?;
        let (min_inc, max_inc) = units
            .position_limits_increments(l.min_position, l.max_position)
            .map_err(self.units_error("limits.position"))?;
        self.sdo_write(&SdoWrite::u16(obj::MAX_TORQUE, 0, max_torque))?;
        self.sdo_write(&SdoWrite::u32(obj::MAX_MOTOR_SPEED, 0, max_speed))?;
        self.sdo_write(&SdoWrite::i32(obj::SOFTWARE_POSITION_LIMIT, 1, min_inc))?;
        self.sdo_write(&SdoWrite::i32(obj::SOFTWARE_POSITION_LIMIT, 2, max_inc))?;
        self.sdo_write(&SdoWrite {
            index: obj::ABORT_CONNECTION_OPTION,
            subindex: 0,
            data: obj::ABORT_CONNECTION_QUICK_STOP.to_le_bytes().to_vec(),
        })?;

        let period = self.config.cycle_period;
        let (value, index) = interpolation_period(period).ok_or(DriveError::Config {
            node,
            field: "cycle_period",
            why: "no 0x60C2 representation".into(),
        })?;
        self.sdo_write(&SdoWrite::u32(
            obj::COMMUNICATION_CYCLE_PERIOD,
            0,
            period.as_micros() as u32,
        ))?;
        self.sdo_write(&SdoWrite::u8(obj::INTERPOLATION_TIME_PERIOD, 1, value))?;
        self.sdo_write(&SdoWrite::i8(obj::INTERPOLATION_TIME_PERIOD, 2, index))?;

        for number in [PdoNumber::SECOND, PdoNumber::THIRD, PdoNumber::FOURTH] {
            self.sdo_write(&pdo::disable_write(PdoDirection::Receive, number, node))?;
        }
        for number in [PdoNumber::THIRD, PdoNumber::FOURTH] {
            self.sdo_write(&pdo::disable_write(PdoDirection::Transmit, number, node))?;
        }
        let pdos = [
            PdoConfig::synchronous(
                PdoDirection::Receive,
                PdoNumber::FIRST,
                node,
                rpdo1_mapping(),
            ),
            PdoConfig::synchronous(
                PdoDirection::Transmit,
                PdoNumber::FIRST,
                node,
                tpdo1_mapping(),
            ),
            PdoConfig::synchronous(
                PdoDirection::Transmit,
                PdoNumber::SECOND,
                node,
                tpdo2_mapping(),
            ),
        ];
        for pdo in &pdos {
            for write in pdo.sdo_writes() {
                self.sdo_write(&write)?;
            }
        }

        let hb_ms = self.config.heartbeat_period.as_millis() as u16;
        self.sdo_write(&SdoWrite::u16(obj::PRODUCER_HEARTBEAT_TIME, 0, hb_ms))?;
        let consumer = match self.config.host_heartbeat {
            Some((host, timeout)) => heartbeat::consumer_entry(host, timeout.as_millis() as u16),
            None => 0,
        };
        self.sdo_write(&SdoWrite::u32(obj::CONSUMER_HEARTBEAT_TIME, 1, consumer))?;

        // A first sample by SDO, so `read` has data before the first SYNC.
        let statusword = self.read_statusword()?;
        let position = i32::from_le_bytes(self.read_fixed(obj::POSITION_ACTUAL, 0)?);
        let rpm = i32::from_le_bytes(self.read_fixed(obj::VELOCITY_ACTUAL, 0)?);
        let torque = i16::from_le_bytes(self.read_fixed(obj::TORQUE_ACTUAL, 0)?);
        let sync = self.monitor.syncs_seen;
        self.monitor.sample = Some(RawSample {
            statusword,
            position,
            torque,
            sync,
            time: self.bus.now(),
        });
        self.monitor.velocity = Some(RawVelocity { rpm, sync });

        let frame = nmt::command_frame(NmtCommand::Start, NmtTarget::Node(node)).map_err(|e| {
            DriveError::Config {
                node,
                field: "node_id",
                why: e.to_string(),
            }
        })?;
        self.send(&frame)?;
        let now = self.bus.now();
        self.monitor.heartbeat.arm(now);
        self.monitor.expect_boot = false;

        let info = DriveInfo {
            device_type,
            name,
            rated_torque_mnm,
        };
        self.units = Some(units);
        self.info = Some(info.clone());
        Ok(info)
    }

    /// Handles every frame already received, without waiting.
    fn drain(&mut self) -> Result<(), DriveError> {
        loop {
            match self.bus.receive(Duration::ZERO) {
                Ok(Some(frame)) => {
                    let now = self.bus.now();
                    self.monitor.handle(&frame, now);
                }
                Ok(None) => return Ok(()),
                Err(e) => return Err(self.bus_error(e)),
            }
        }
    }

    /// Waits (at most `sample_wait`) for the transmit PDOs of the latest SYNC seen.
    fn await_fresh_sample(&mut self) -> Result<(), DriveError> {
        let deadline = self.bus.now() + self.config.sample_wait;
        while self.monitor.sample_sync().unwrap_or(0) < self.monitor.syncs_seen {
            let now = self.bus.now();
            if now >= deadline {
                break;
            }
            match self.bus.receive(deadline - now) {
                Ok(Some(frame)) => {
                    let now = self.bus.now();
                    self.monitor.handle(&frame, now);
                }
                Ok(None) => break,
                Err(e) => return Err(self.bus_error(e)),
            }
        }
        Ok(())
    }

    /// The first failure visible in what has been received, if any.
    fn detect_failure(&self) -> Option<NodeFailure> {
        let node = self.node();
        let m = &self.monitor;
        if m.rebooted {
            return Some(NodeFailure::Rebooted { node });
        }
        if let Some(sample) = m.sample
            && let Some(state) = DriveState::from_statusword(sample.statusword)
            && state.is_fault()
        {
            return Some(NodeFailure::Fault {
                node,
                state,
                statusword: sample.statusword,
                emergency: m.emergency.or(m.last_emergency),
            });
        }
        if let Some(emergency) = m.emergency {
            return Some(NodeFailure::Emergency { node, emergency });
        }
        if let Err(lost) = m.heartbeat.check(self.bus.now()) {
            return Some(NodeFailure::HeartbeatLost(lost));
        }
        if let Some(sample_sync) = m.sample_sync()
            && m.syncs_seen - sample_sync > u64::from(self.config.max_stale_cycles)
        {
            return Some(NodeFailure::Stale {
                node,
                sample_sync,
                current_sync: m.syncs_seen,
                max: self.config.max_stale_cycles,
            });
        }
        if self.enabled && m.state() != Some(DriveState::OperationEnabled) {
            return Some(NodeFailure::LeftOperationEnabled {
                node,
                state: m.state(),
            });
        }
        None
    }

    /// Handles what has been received, then latches and returns the current failure.
    fn check(&mut self) -> Result<(), DriveError> {
        self.drain()?;
        if self.latched.is_none() {
            self.latched = self.detect_failure();
        }
        match &self.latched {
            Some(failure) => {
                self.enabled = false;
                Err(DriveError::Node(failure.clone()))
            }
            None => Ok(()),
        }
    }

    fn require_units(&self) -> Result<DriveUnits, DriveError> {
        self.units
            .ok_or(DriveError::NotConfigured { node: self.node() })
    }

    /// The newest sample, after handling all received frames. See [`Actuator::read`].
    pub fn read_state(&mut self) -> Result<ActuatorState, DriveError> {
        let units = self.require_units()?;
        self.drain()?;
        self.await_fresh_sample()?;
        self.check()?;
        let (Some(sample), Some(velocity)) = (self.monitor.sample, self.monitor.velocity) else {
            return Err(DriveError::NotConfigured { node: self.node() });
        };
        Ok(ActuatorState {
            position: units.position_from_increments(sample.position),
            velocity: units.velocity_from_rpm(velocity.rpm),
            torque: units.torque_from_permille(sample.torque),
            stamp: SampleStamp {
                counter: sample.sync.min(velocity.sync),
                time: sample.time,
            },
        })
    }

    fn send_target_torque(&mut self, permille: i16) -> Result<(), DriveError> {
        let frame = CanFrame::standard(
            cob::rpdo(self.node(), PdoNumber::FIRST),
            &permille.to_le_bytes(),
        )
        .map_err(|e| DriveError::Config {
            node: self.node(),
            field: "node_id",
            why: e.to_string(),
        })?;
        self.send(&frame)
    }

    /// Streams a torque set-point (N·m at the output), clamped to the configured limit; the
    /// drive applies it on the next SYNC.
    pub fn set_torque(&mut self, torque: f64) -> Result<(), DriveError> {
        let node = self.node();
        let units = self.require_units()?;
        if !torque.is_finite() {
            return Err(DriveError::InvalidTorque {
                node,
                value: torque,
            });
        }
        self.check()?;
        if !self.enabled {
            return Err(DriveError::NotEnabled {
                node,
                state: self.monitor.state(),
            });
        }
        let limit = self.config.limits.max_torque;
        let permille = units
            .permille_from_torque(torque.clamp(-limit, limit))
            .map_err(self.units_error("torque command"))?;
        self.send_target_torque(permille)
    }

    /// Polls the statusword until the drive is in `target` (or faults).
    fn await_state(&mut self, target: DriveState) -> Result<(), DriveError> {
        let node = self.node();
        let timeout = self.config.state_change_timeout;
        let deadline = self.bus.now() + timeout;
        let mut last = None;
        loop {
            let statusword = self.read_statusword()?;
            last = DriveState::from_statusword(statusword).or(last);
            if last == Some(target) {
                return Ok(());
            }
            if let Some(state) = last
                && state.is_fault()
                && !target.is_fault()
            {
                let failure = NodeFailure::Fault {
                    node,
                    state,
                    statusword,
                    emergency: self.monitor.emergency.or(self.monitor.last_emergency),
                };
                self.latched = Some(failure.clone());
                return Err(DriveError::Node(failure));
            }
            if self.bus.now() >= deadline {
                return Err(DriveError::StateTimeout {
                    node,
                    target,
                    last,
                    timeout,
                });
            }
            // Give the drive a moment (on a simulated bus: let simulated time pass).
            match self.bus.receive(Duration::from_micros(200)) {
                Ok(Some(frame)) => {
                    let now = self.bus.now();
                    self.monitor.handle(&frame, now);
                }
                Ok(None) => {}
                Err(e) => return Err(self.bus_error(e)),
            }
        }
    }

    /// Runs the state machine to operation enabled with zero torque commanded. Refuses from a
    /// fault (call `fault_reset` first: no automatic motion after a fault).
    pub fn enable_operation(&mut self) -> Result<(), DriveError> {
        let node = self.node();
        self.require_units()?;
        self.drain()?;
        self.check()?;
        // Zero torque both in the object and in the latched RPDO, before any power flows.
        self.send_target_torque(0)?;
        self.sdo_write(&SdoWrite::u16(obj::TARGET_TORQUE, 0, 0))?;
        for _ in 0..6 {
            let statusword = self.read_statusword()?;
            let Some(state) = DriveState::from_statusword(statusword) else {
                return Err(DriveError::StateTimeout {
                    node,
                    target: DriveState::OperationEnabled,
                    last: None,
                    timeout: self.config.state_change_timeout,
                });
            };
            match next_command_to_enable(state) {
                Ok(None) => {
                    self.enabled = true;
                    return Ok(());
                }
                Ok(Some(command)) => {
                    let target =
                        transition(state, command, 2).unwrap_or(DriveState::OperationEnabled);
                    self.write_controlword(command)?;
                    self.await_state(target)?;
                }
                Err(state) => return Err(DriveError::CannotEnable { node, state }),
            }
        }
        Err(DriveError::StateTimeout {
            node,
            target: DriveState::OperationEnabled,
            last: self.monitor.state(),
            timeout: self.config.state_change_timeout,
        })
    }

    /// Quick stop: zero torque by PDO, then controlword 0x0002 by SDO, waiting only for the
    /// SDO acknowledgement. Works whatever the driver's state (unconfigured, failed): it
    /// needs nothing but the node id and the bus.
    pub fn quick_stop_now(&mut self) -> Result<(), DriveError> {
        self.enabled = false;
        // Best effort; the SDO below is what stops the drive.
        let _ = self.send_target_torque(0);
        self.write_controlword(Command::QuickStop)
    }

    /// Disable voltage (power stage off, switch on disabled), verified by the statusword.
    pub fn disable_voltage(&mut self) -> Result<(), DriveError> {
        self.enabled = false;
        let _ = self.send_target_torque(0);
        self.write_controlword(Command::DisableVoltage)?;
        let statusword = self.read_statusword()?;
        match DriveState::from_statusword(statusword) {
            Some(
                DriveState::SwitchOnDisabled | DriveState::Fault | DriveState::NotReadyToSwitchOn,
            ) => Ok(()),
            _ => self.await_state(DriveState::SwitchOnDisabled),
        }
    }

    /// Resets a drive fault (rising edge on controlword bit 7), waits for switch on disabled
    /// and clears the latched failure (a reboot still needs `configure`). Does not enable.
    pub fn fault_reset(&mut self) -> Result<(), DriveError> {
        let node = self.node();
        self.enabled = false;
        self.drain()?;
        self.write_controlword(Command::DisableVoltage)?;
        self.write_controlword(Command::FaultReset)?;
        self.await_state(DriveState::SwitchOnDisabled)?;
        self.monitor.emergency = None;
        if self.monitor.rebooted {
            self.latched = Some(NodeFailure::Rebooted { node });
        } else {
            self.latched = None;
            // The drive answers again; silence is measured afresh.
            let now = self.bus.now();
            self.monitor.heartbeat.arm(now);
            // Data from before the reset are not evidence of staleness now.
            let sync = self.monitor.syncs_seen;
            if let Some(s) = self.monitor.sample.as_mut() {
                s.sync = sync;
                s.statusword = DriveState::SwitchOnDisabled.statusword_bits();
            }
            if let Some(v) = self.monitor.velocity.as_mut() {
                v.sync = sync;
            }
        }
        Ok(())
    }
}

impl<B: CanBus> Actuator for Epos4Drive<B> {
    type Error = DriveError;

    fn read(&mut self) -> Result<ActuatorState, DriveError> {
        self.read_state()
    }
    fn command_torque(&mut self, torque: f64) -> Result<(), DriveError> {
        self.set_torque(torque)
    }
    fn enable(&mut self) -> Result<(), DriveError> {
        self.enable_operation()
    }
    fn quick_stop(&mut self) -> Result<(), DriveError> {
        self.quick_stop_now()
    }
    fn disable(&mut self) -> Result<(), DriveError> {
        self.disable_voltage()
    }
}

//! A simulated EPOS4 on the in-memory bus: its object dictionary answers SDOs (expedited and
//! segmented, with CiA 301 aborts), it follows NMT and the CiA 402 state machine, applies the
//! RPDO target torque on SYNC and streams its TPDOs on SYNC, produces its heartbeat, watches the
//! host's, and enforces its drive-side limits (max torque clamps; leaving the software position
//! limits or exceeding the max motor speed faults it).
//!
//! The motor is either the built-in model `B θ̈ = τ − D θ̇ − τ_load` at the gearbox output, or
//! an external plant: the plant reads [`SimEpos4::applied_torque`] and reports the motion back
//! with [`SimEpos4::set_output_state`]. Positions, velocities and torques on this interface are
//! at the gearbox output, as in `hal`.
//!
//! Only cyclic synchronous torque mode (0x6060 = 10) is simulated; other modes are refused
//! with an SDO abort rather than pretended. Event-driven PDOs (types 0xFE/0xFF) are not sent.
//!
//! Fault injection: [`SimEpos4::inject_fault`] (EMCY, fault reaction, fault),
//! [`SimEpos4::set_silent`] (no frame in or out: no heartbeat, no PDO, no SDO answer). Frame
//! loss is the bus's business ([`crate::can::MemoryBus::drop_next`]).

use super::object_dictionary::{Access, Entry, ObjectDictionary};
use super::sdo_server::{ObjectAccess, SdoServer};
use crate::can::{CanFrame, MemoryBus, SimulatedNode};
use crate::canopen::cob::{self, NodeId, PdoNumber, Service};
use crate::canopen::emcy::{Emergency, ErrorRegister, codes};
use crate::canopen::heartbeat::{self, HeartbeatConsumer, HeartbeatProducer};
use crate::canopen::nmt::{self, NmtCommand, NmtState};
use crate::canopen::pdo::{
    COB_ID_INVALID, MappedObject, PdoDirection, communication_index, mapping_index,
};
use crate::canopen::sdo::SdoAbortCode;
use crate::cia402::objects as obj;
use crate::cia402::state::{Command, DriveState, transition};
use embedded_can::Frame;
use std::f64::consts::TAU;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// How the motor moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotorModel {
    /// The built-in rigid model at the gearbox output: inertia B (kg·m², N² J_rotor plus any
    /// rigidly attached load) and viscous damping D (N·m·s/rad).
    Internal { inertia: f64, damping: f64 },
    /// An external plant integrates the motion and reports it with `set_output_state`.
    External,
}

/// The simulated drive's fixed properties.
#[derive(Debug, Clone, PartialEq)]
pub struct SimEpos4Config {
    pub node_id: NodeId,
    pub increments_per_motor_turn: u32,
    pub gear_ratio: f64,
    /// 0x6076, mN·m.
    pub rated_torque_mnm: u32,
    pub motor: MotorModel,
    /// θ at start, rad at the output (the encoder counts from 0 there).
    pub initial_position: f64,
    /// Damping (N·m·s/rad at the output) of the quick stop and fault reaction brake.
    pub brake_damping: f64,
    /// Below this speed (rad/s at the output) a quick stop is complete.
    pub standstill_speed: f64,
    /// 0x1008.
    pub name: String,
}

impl SimEpos4Config {
    /// An EPOS4 with a 4096-increment encoder, the given gear, 100 mN·m rated torque and a
    /// light internal motor model.
    pub fn new(node_id: NodeId, gear_ratio: f64) -> Self {
        SimEpos4Config {
            node_id,
            increments_per_motor_turn: 4096,
            gear_ratio,
            rated_torque_mnm: 100,
            motor: MotorModel::Internal {
                inertia: 0.05,
                damping: 0.1,
            },
            initial_position: 0.0,
            brake_damping: 5.0,
            standstill_speed: 0.01,
            name: "EPOS4 (simulated)".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulated EPOS4 configuration: {0}")]
pub struct SimConfigError(String);

/// Traffic counters, for tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    pub syncs: u64,
    pub rpdos: u64,
    pub tpdos: u64,
    pub sdo_requests: u64,
    pub heartbeats: u64,
    pub emergencies: u64,
}

/// The simulated drive.
pub struct SimEpos4 {
    config: SimEpos4Config,
    od: ObjectDictionary,
    sdo: SdoServer,
    nmt: NmtState,
    state: DriveState,
    controlword: u16,
    position: f64,
    velocity: f64,
    load_torque: f64,
    applied_torque: f64,
    torque_limited: bool,
    latched_rpdo: [Option<Vec<u8>>; 4],
    tpdo_sync_count: [u32; 4],
    heartbeat: HeartbeatProducer,
    host: Option<HeartbeatConsumer>,
    host_lost_reported: bool,
    now: Duration,
    booted: bool,
    silent: bool,
    pending_fault: Option<Emergency>,
    fault_reaction_since: Option<Duration>,
    fault_reaction_time: Duration,
    stats: SimStats,
    outbox: Vec<CanFrame>,
}

fn lock<T: ?Sized>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

const FAULT_REACTION_TIME: Duration = Duration::from_millis(1);

impl SimEpos4 {
    pub fn new(config: SimEpos4Config) -> Result<Self, SimConfigError> {
        if !(config.gear_ratio.is_finite() && config.gear_ratio > 0.0) {
            return Err(SimConfigError(format!(
                "gear ratio {} must be positive",
                config.gear_ratio
            )));
        }
        if config.increments_per_motor_turn == 0 || config.rated_torque_mnm == 0 {
            return Err(SimConfigError(
                "encoder increments and rated torque must be positive".into(),
            ));
        }
        if let MotorModel::Internal { inertia, damping } = config.motor
            && !(inertia.is_finite() && inertia > 0.0 && damping.is_finite() && damping >= 0.0)
        {
            return Err(SimConfigError(format!(
                "motor inertia {inertia} must be positive and damping {damping} non-negative"
            )));
        }
        if !config.initial_position.is_finite()
            || !config.brake_damping.is_finite()
            || config.brake_damping <= 0.0
        {
            return Err(SimConfigError(
                "initial position must be finite and brake damping positive".into(),
            ));
        }
        let node = config.node_id;
        let mut sim = SimEpos4 {
            od: ObjectDictionary::new(),
            sdo: SdoServer::new(),
            nmt: NmtState::PreOperational,
            state: DriveState::SwitchOnDisabled,
            controlword: 0,
            position: config.initial_position,
            velocity: 0.0,
            load_torque: 0.0,
            applied_torque: 0.0,
            torque_limited: false,
            latched_rpdo: Default::default(),
            tpdo_sync_count: [0; 4],
            heartbeat: HeartbeatProducer::new(node, Duration::ZERO),
            host: None,
            host_lost_reported: false,
            now: Duration::ZERO,
            booted: false,
            silent: false,
            pending_fault: None,
            fault_reaction_since: None,
            fault_reaction_time: FAULT_REACTION_TIME,
            stats: SimStats::default(),
            outbox: Vec::new(),
            config,
        };
        sim.reset_dictionary();
        Ok(sim)
    }

    /// Puts the node on a bus; the returned handle inspects and faults it.
    pub fn attach(self, bus: &MemoryBus) -> SimEpos4Handle {
        let shared = Arc::new(Mutex::new(self));
        bus.attach(shared.clone());
        SimEpos4Handle { inner: shared }
    }

    fn reset_dictionary(&mut self) {
        use Access::*;
        let node = self.config.node_id;
        let od = &mut self.od;
        *od = ObjectDictionary::new();
        let u8e = |a, v: u8| Entry::fixed(a, vec![v]);
        let u16e = |a, v: u16| Entry::fixed(a, v.to_le_bytes().to_vec());
        let i16e = |a, v: i16| Entry::fixed(a, v.to_le_bytes().to_vec());
        let u32e = |a, v: u32| Entry::fixed(a, v.to_le_bytes().to_vec());
        let i32e = |a, v: i32| Entry::fixed(a, v.to_le_bytes().to_vec());
        let i8e = |a, v: i8| Entry::fixed(a, v.to_le_bytes().to_vec());

        // EPOS4 device type: CiA 402 profile, servo drive.
        od.insert(
            obj::DEVICE_TYPE,
            0,
            u32e(ReadOnly, 0x0002_0000 | obj::PROFILE_CIA402),
        );
        od.insert(obj::ERROR_REGISTER, 0, u8e(ReadOnly, 0));
        od.insert(obj::COMMUNICATION_CYCLE_PERIOD, 0, u32e(ReadWrite, 0));
        od.insert(
            obj::MANUFACTURER_DEVICE_NAME,
            0,
            Entry::variable(ReadOnly, 64, self.config.name.as_bytes().to_vec()),
        );
        od.insert(obj::CONSUMER_HEARTBEAT_TIME, 0, u8e(ReadOnly, 1));
        od.insert(obj::CONSUMER_HEARTBEAT_TIME, 1, u32e(ReadWrite, 0));
        od.insert(obj::PRODUCER_HEARTBEAT_TIME, 0, u16e(ReadWrite, 0));
        od.insert(obj::IDENTITY, 0, u8e(ReadOnly, 4));
        od.insert(obj::IDENTITY, 1, u32e(ReadOnly, 0x0000_00FB)); // maxon motor ag vendor id
        od.insert(obj::IDENTITY, 2, u32e(ReadOnly, 0x6150_0000));
        od.insert(obj::IDENTITY, 3, u32e(ReadOnly, 0x0170_0000));
        od.insert(obj::IDENTITY, 4, u32e(ReadOnly, u32::from(node.raw())));
        od.insert(obj::PROGRAM_DATA, 0, u8e(ReadOnly, 1));
        od.insert(
            obj::PROGRAM_DATA,
            1,
            Entry::variable(ReadWrite, 1024, Vec::new()),
        );

        for number in PdoNumber::ALL {
            let comm = communication_index(PdoDirection::Receive, number);
            od.insert(comm, 0, u8e(ReadOnly, 2));
            od.insert(comm, 1, u32e(ReadWrite, u32::from(cob::rpdo(node, number))));
            od.insert(comm, 2, u8e(ReadWrite, 0xFF));
            let comm = communication_index(PdoDirection::Transmit, number);
            od.insert(comm, 0, u8e(ReadOnly, 2));
            od.insert(
                comm,
                1,
                u32e(ReadWrite, u32::from(cob::tpdo(node, number)) | 1 << 30),
            );
            od.insert(comm, 2, u8e(ReadWrite, 0xFF));
            for direction in [PdoDirection::Receive, PdoDirection::Transmit] {
                let map = mapping_index(direction, number);
                od.insert(map, 0, u8e(ReadWrite, 0));
                for sub in 1..=8 {
                    od.insert(map, sub, u32e(ReadWrite, 0));
                }
            }
        }

        od.insert(obj::ABORT_CONNECTION_OPTION, 0, i16e(ReadWrite, 1));
        od.insert(obj::CONTROLWORD, 0, u16e(ReadWrite, 0).mappable());
        od.insert(obj::STATUSWORD, 0, u16e(ReadOnly, 0).mappable());
        od.insert(obj::QUICK_STOP_OPTION, 0, i16e(ReadWrite, 2));
        od.insert(obj::MODES_OF_OPERATION, 0, i8e(ReadWrite, 0).mappable());
        od.insert(
            obj::MODES_OF_OPERATION_DISPLAY,
            0,
            i8e(ReadOnly, 0).mappable(),
        );
        od.insert(obj::POSITION_ACTUAL, 0, i32e(ReadOnly, 0).mappable());
        od.insert(obj::FOLLOWING_ERROR_WINDOW, 0, u32e(ReadWrite, 2000));
        od.insert(obj::VELOCITY_ACTUAL, 0, i32e(ReadOnly, 0).mappable());
        od.insert(obj::TARGET_TORQUE, 0, i16e(ReadWrite, 0).mappable());
        od.insert(obj::MAX_TORQUE, 0, u16e(ReadWrite, 1000).mappable());
        od.insert(
            obj::MOTOR_RATED_TORQUE,
            0,
            u32e(ReadOnly, self.config.rated_torque_mnm),
        );
        od.insert(obj::TORQUE_ACTUAL, 0, i16e(ReadOnly, 0).mappable());
        od.insert(obj::CURRENT_ACTUAL, 0, i16e(ReadOnly, 0).mappable());
        od.insert(obj::SOFTWARE_POSITION_LIMIT, 0, u8e(ReadOnly, 2));
        od.insert(obj::SOFTWARE_POSITION_LIMIT, 1, i32e(ReadWrite, i32::MIN));
        od.insert(obj::SOFTWARE_POSITION_LIMIT, 2, i32e(ReadWrite, i32::MAX));
        od.insert(obj::MAX_MOTOR_SPEED, 0, u32e(ReadWrite, 10_000));
        od.insert(obj::TORQUE_OFFSET, 0, i16e(ReadWrite, 0).mappable());
        od.insert(obj::INTERPOLATION_TIME_PERIOD, 0, u8e(ReadOnly, 2));
        od.insert(obj::INTERPOLATION_TIME_PERIOD, 1, u8e(ReadWrite, 1));
        od.insert(obj::INTERPOLATION_TIME_PERIOD, 2, i8e(ReadWrite, -3));
        self.heartbeat = HeartbeatProducer::new(node, Duration::ZERO);
        self.host = None;
        self.latched_rpdo = Default::default();
        self.tpdo_sync_count = [0; 4];
    }

    pub fn node_id(&self) -> NodeId {
        self.config.node_id
    }
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }
    pub fn drive_state(&self) -> DriveState {
        self.state
    }
    /// θ, rad at the output.
    pub fn position(&self) -> f64 {
        self.position
    }
    /// θ̇, rad/s at the output.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }
    /// The torque the drive applies now (N·m at the output), after its limits and state.
    pub fn applied_torque(&self) -> f64 {
        self.applied_torque
    }
    /// The external plant reports the motion (rad, rad/s at the output).
    pub fn set_output_state(&mut self, position: f64, velocity: f64) {
        if position.is_finite() && velocity.is_finite() {
            self.position = position;
            self.velocity = velocity;
        }
    }
    /// A load torque opposing the motor in the built-in model (N·m at the output).
    pub fn set_load_torque(&mut self, torque: f64) {
        if torque.is_finite() {
            self.load_torque = torque;
        }
    }
    pub fn stats(&self) -> SimStats {
        self.stats
    }
    /// Raw access to the dictionary, for tests.
    pub fn dictionary(&self) -> &ObjectDictionary {
        &self.od
    }

    /// Raises a device fault now: EMCY with this code, fault reaction, then fault.
    pub fn inject_fault(&mut self, error_code: u16, error_register: u8, manufacturer: [u8; 5]) {
        self.pending_fault = Some(Emergency::new(error_code, error_register, manufacturer));
    }

    /// A silent node sends nothing and hears nothing (cable cut, node crashed).
    pub fn set_silent(&mut self, silent: bool) {
        self.silent = silent;
    }

    fn send(&mut self, frame: Result<CanFrame, crate::can::FrameError>) {
        if let Ok(frame) = frame {
            self.outbox.push(frame);
        }
    }

    fn emit_emergency(&mut self, emergency: Emergency) {
        self.stats.emergencies += 1;
        let frame = emergency.frame(self.config.node_id);
        self.send(frame);
    }

    /// Fault: EMCY, fault reaction active (power stage braking), fault after the reaction.
    fn raise_fault(&mut self, emergency: Emergency) {
        let register = emergency.error_register.0 | ErrorRegister::GENERIC;
        self.od.set(obj::ERROR_REGISTER, 0, &[register]);
        self.emit_emergency(Emergency {
            error_register: ErrorRegister(register),
            ..emergency
        });
        if !self.state.is_fault() {
            self.state = DriveState::FaultReactionActive;
            self.fault_reaction_since = Some(self.now);
        }
    }

    fn on_controlword(&mut self, controlword: u16) {
        let previous = std::mem::replace(&mut self.controlword, controlword);
        let Some(command) = Command::decode(previous, controlword) else {
            return;
        };
        let option = self.od.i16(obj::QUICK_STOP_OPTION, 0);
        if let Some(next) = transition(self.state, command, option) {
            if self.state == DriveState::Fault && next == DriveState::SwitchOnDisabled {
                // Fault reset: errors cleared, announced with an error-reset EMCY.
                self.od.set(obj::ERROR_REGISTER, 0, &[0]);
                self.emit_emergency(Emergency::new(codes::NO_ERROR, 0, [0; 5]));
            }
            if next == DriveState::OperationEnabled {
                // No motion from a stale set-point: the drive starts from the target it has now.
                self.torque_limited = false;
            }
            self.state = next;
        }
    }

    fn on_connection_lost(&mut self) {
        if !matches!(self.state, DriveState::OperationEnabled) {
            return;
        }
        match self.od.i16(obj::ABORT_CONNECTION_OPTION, 0) {
            1 => self.raise_fault(Emergency::new(
                codes::HEARTBEAT,
                ErrorRegister::COMMUNICATION,
                [0; 5],
            )),
            2 => self.state = DriveState::SwitchOnDisabled,
            3 => self.state = DriveState::QuickStopActive,
            _ => {}
        }
    }

    fn on_nmt(&mut self, command: NmtCommand) {
        let before = self.nmt;
        match command {
            NmtCommand::Start => self.nmt = NmtState::Operational,
            NmtCommand::Stop => self.nmt = NmtState::Stopped,
            NmtCommand::EnterPreOperational => self.nmt = NmtState::PreOperational,
            NmtCommand::ResetNode | NmtCommand::ResetCommunication => {
                if command == NmtCommand::ResetNode {
                    self.state = DriveState::SwitchOnDisabled;
                    self.controlword = 0;
                }
                self.reset_dictionary();
                self.nmt = NmtState::PreOperational;
                self.sdo = SdoServer::new();
                let frame = heartbeat::frame(self.config.node_id, NmtState::BootUp);
                self.send(frame);
            }
        }
        if before == NmtState::Operational && self.nmt != NmtState::Operational {
            self.on_connection_lost();
        }
    }

    fn rpdo_number(&self, cob_id: u16) -> Option<PdoNumber> {
        PdoNumber::ALL.into_iter().find(|&n| {
            let entry = self
                .od
                .u32(communication_index(PdoDirection::Receive, n), 1);
            entry & COB_ID_INVALID == 0 && (entry & 0x7FF) as u16 == cob_id
        })
    }

    fn mapping(&self, direction: PdoDirection, number: PdoNumber) -> Vec<MappedObject> {
        let map = mapping_index(direction, number);
        (1..=self.od.u8(map, 0))
            .map(|sub| MappedObject::from_entry(self.od.u32(map, sub)))
            .collect()
    }

    fn apply_rpdo(&mut self, number: PdoNumber, data: &[u8]) {
        let mapping = self.mapping(PdoDirection::Receive, number);
        let needed: usize = mapping.iter().map(|o| usize::from(o.bits / 8)).sum();
        if data.len() < needed {
            self.emit_emergency(Emergency::new(
                codes::PDO_LENGTH,
                ErrorRegister::COMMUNICATION,
                [0; 5],
            ));
            return;
        }
        let mut offset = 0;
        for o in mapping {
            let len = usize::from(o.bits / 8);
            let bytes = data[offset..offset + len].to_vec();
            offset += len;
            if (o.index, o.subindex) == (obj::CONTROLWORD, 0) {
                self.od.set(o.index, o.subindex, &bytes);
                self.on_controlword(u16::from_le_bytes([
                    bytes[0],
                    bytes.get(1).copied().unwrap_or(0),
                ]));
            } else {
                self.od.set(o.index, o.subindex, &bytes);
            }
        }
    }

    fn increments(&self) -> i32 {
        let inc = self.position
            * self.config.gear_ratio
            * f64::from(self.config.increments_per_motor_turn)
            / TAU;
        inc.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }

    fn rpm(&self) -> i32 {
        let rpm = self.velocity * self.config.gear_ratio * 60.0 / TAU;
        rpm.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }

    fn output_nm_per_permille(&self) -> f64 {
        f64::from(self.config.rated_torque_mnm) / 1e6 * self.config.gear_ratio
    }

    /// Refreshes the actual-value objects from the motion state.
    fn update_actuals(&mut self) {
        let mut statusword = self.state.statusword_bits() | 0x0200; // remote
        if matches!(
            self.state,
            DriveState::ReadyToSwitchOn
                | DriveState::SwitchedOn
                | DriveState::OperationEnabled
                | DriveState::QuickStopActive
        ) {
            statusword |= 0x0010; // voltage enabled
        }
        if self.torque_limited {
            statusword |= 0x0800; // internal limit active
        }
        self.od.set(obj::STATUSWORD, 0, &statusword.to_le_bytes());
        self.od
            .set(obj::POSITION_ACTUAL, 0, &self.increments().to_le_bytes());
        self.od
            .set(obj::VELOCITY_ACTUAL, 0, &self.rpm().to_le_bytes());
        let permille = (self.applied_torque / self.output_nm_per_permille())
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        self.od.set(obj::TORQUE_ACTUAL, 0, &permille.to_le_bytes());
        self.od.set(obj::CURRENT_ACTUAL, 0, &permille.to_le_bytes());
        let mode = self.od.i8(obj::MODES_OF_OPERATION, 0);
        self.od
            .set(obj::MODES_OF_OPERATION_DISPLAY, 0, &mode.to_le_bytes());
    }

    fn on_sync(&mut self) {
        self.stats.syncs += 1;
        for number in PdoNumber::ALL {
            let i = usize::from(number.offset());
            if let Some(data) = self.latched_rpdo[i].take() {
                self.apply_rpdo(number, &data);
            }
        }
        self.update_torque();
        self.update_actuals();
        for number in PdoNumber::ALL {
            let comm = communication_index(PdoDirection::Transmit, number);
            let entry = self.od.u32(comm, 1);
            let kind = self.od.u8(comm, 2);
            if entry & COB_ID_INVALID != 0 || !(1..=240).contains(&kind) {
                continue;
            }
            let i = usize::from(number.offset());
            self.tpdo_sync_count[i] += 1;
            if self.tpdo_sync_count[i] < u32::from(kind) {
                continue;
            }
            self.tpdo_sync_count[i] = 0;
            let mut payload = Vec::new();
            for o in self.mapping(PdoDirection::Transmit, number) {
                let mut bytes = self
                    .od
                    .get(o.index, o.subindex)
                    .map(<[u8]>::to_vec)
                    .unwrap_or_default();
                bytes.resize(usize::from(o.bits / 8), 0);
                payload.extend_from_slice(&bytes);
            }
            self.stats.tpdos += 1;
            let frame = CanFrame::standard((entry & 0x7FF) as u16, &payload);
            self.send(frame);
        }
    }

    /// The torque the power stage produces in the present state.
    fn update_torque(&mut self) {
        let max_permille = f64::from(self.od.u16(obj::MAX_TORQUE, 0));
        let max = max_permille * self.output_nm_per_permille();
        self.applied_torque = match self.state {
            DriveState::OperationEnabled
                if self.od.i8(obj::MODES_OF_OPERATION, 0) == obj::MODE_CST =>
            {
                let target = f64::from(self.od.i16(obj::TARGET_TORQUE, 0))
                    + f64::from(self.od.i16(obj::TORQUE_OFFSET, 0));
                self.torque_limited = target.abs() > max_permille;
                target.clamp(-max_permille, max_permille) * self.output_nm_per_permille()
            }
            DriveState::QuickStopActive | DriveState::FaultReactionActive => {
                (-self.config.brake_damping * self.velocity).clamp(-max, max)
            }
            _ => 0.0,
        };
    }

    fn integrate(&mut self, dt: f64) {
        if let MotorModel::Internal { inertia, damping } = self.config.motor {
            let acceleration =
                (self.applied_torque - damping * self.velocity - self.load_torque) / inertia;
            self.velocity += acceleration * dt;
            self.position += self.velocity * dt;
        }
    }

    /// Drive-side supervision: limits, fault reaction, quick stop completion, host watchdog.
    fn supervise(&mut self) {
        if self.state == DriveState::OperationEnabled {
            let inc = self.increments();
            let (min, max) = (
                self.od.i32(obj::SOFTWARE_POSITION_LIMIT, 1),
                self.od.i32(obj::SOFTWARE_POSITION_LIMIT, 2),
            );
            if inc < min || inc > max {
                self.raise_fault(Emergency::new(
                    codes::REFERENCE_LIMIT,
                    ErrorRegister::DEVICE_PROFILE,
                    inc.to_le_bytes()
                        .into_iter()
                        .chain([0])
                        .collect::<Vec<_>>()
                        .try_into()
                        .unwrap_or([0; 5]),
                ));
            } else if self.rpm().unsigned_abs() > self.od.u32(obj::MAX_MOTOR_SPEED, 0) {
                self.raise_fault(Emergency::new(
                    codes::VELOCITY_CONTROLLER,
                    ErrorRegister::DEVICE_PROFILE,
                    [0; 5],
                ));
            }
        }
        if self.state == DriveState::FaultReactionActive
            && let Some(since) = self.fault_reaction_since
            && self.now >= since + self.fault_reaction_time
        {
            self.state = DriveState::Fault;
            self.fault_reaction_since = None;
        }
        if self.state == DriveState::QuickStopActive
            && self.velocity.abs() < self.config.standstill_speed
            && (1..=4).contains(&self.od.i16(obj::QUICK_STOP_OPTION, 0))
        {
            self.state = DriveState::SwitchOnDisabled;
        }
        if let Some(host) = &self.host
            && host.check(self.now).is_err()
            && !self.host_lost_reported
        {
            self.host_lost_reported = true;
            self.emit_emergency(Emergency::new(
                codes::HEARTBEAT,
                ErrorRegister::COMMUNICATION,
                [0; 5],
            ));
            self.on_connection_lost();
        }
    }

    fn step_to(&mut self, now: Duration) {
        const MAX_STEP: f64 = 1e-4;
        let mut remaining = now.saturating_sub(self.now).as_secs_f64();
        while remaining > 0.0 {
            let dt = remaining.min(MAX_STEP);
            self.update_torque();
            self.integrate(dt);
            remaining -= dt;
        }
        self.now = now;
    }
}

impl ObjectAccess for SimEpos4 {
    fn read(&mut self, index: u16, subindex: u8) -> Result<Vec<u8>, SdoAbortCode> {
        self.update_actuals();
        self.od.read(index, subindex)
    }

    fn check_write(
        &mut self,
        index: u16,
        subindex: u8,
        len: Option<usize>,
    ) -> Result<(), SdoAbortCode> {
        self.od.check_write(index, subindex, len)
    }

    fn write(&mut self, index: u16, subindex: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        self.od.check_write(index, subindex, Some(data.len()))?;
        let is_rpdo_map = (0x1600..=0x1603).contains(&index);
        let is_tpdo_map = (0x1A00..=0x1A03).contains(&index);
        let is_comm = (0x1400..=0x1403).contains(&index) || (0x1800..=0x1803).contains(&index);
        if (is_rpdo_map || is_tpdo_map || is_comm) && self.nmt == NmtState::Operational {
            // PDO reconfiguration only in pre-operational, as on the EPOS4.
            return Err(SdoAbortCode::DEVICE_STATE);
        }
        if is_rpdo_map || is_tpdo_map {
            let direction = if is_rpdo_map {
                PdoDirection::Receive
            } else {
                PdoDirection::Transmit
            };
            let number =
                PdoNumber::new((index & 0x3) as u8 + 1).map_err(|_| SdoAbortCode::NO_OBJECT)?;
            if self.od.u32(communication_index(direction, number), 1) & COB_ID_INVALID == 0 {
                return Err(SdoAbortCode::DEVICE_STATE); // mapping changes need the PDO invalid
            }
            if subindex == 0 {
                let count = data[0];
                if count > 8 {
                    return Err(SdoAbortCode::VALUE_TOO_HIGH);
                }
                let mut bits = 0u32;
                for sub in 1..=count {
                    let o = MappedObject::from_entry(self.od.u32(index, sub));
                    let target = self
                        .od
                        .entry(o.index, o.subindex)
                        .map_err(|_| SdoAbortCode::NOT_MAPPABLE)?;
                    let allowed = match direction {
                        PdoDirection::Receive => target.access != Access::ReadOnly,
                        PdoDirection::Transmit => target.access != Access::WriteOnly,
                    };
                    if !target.mappable || !allowed || !o.bits.is_multiple_of(8) || o.bits == 0 {
                        return Err(SdoAbortCode::NOT_MAPPABLE);
                    }
                    bits += u32::from(o.bits);
                }
                if bits > 64 {
                    return Err(SdoAbortCode::PDO_TOO_LONG);
                }
            } else {
                let entry = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
                let o = MappedObject::from_entry(entry);
                if entry != 0 {
                    let target = self
                        .od
                        .entry(o.index, o.subindex)
                        .map_err(|_| SdoAbortCode::NO_OBJECT)?;
                    if !target.mappable {
                        return Err(SdoAbortCode::NOT_MAPPABLE);
                    }
                }
            }
        }
        if is_comm && subindex == 1 {
            let old = self.od.u32(index, 1);
            let new = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
            if old & COB_ID_INVALID == 0
                && new & COB_ID_INVALID == 0
                && (old & 0x7FF) != (new & 0x7FF)
            {
                return Err(SdoAbortCode::INVALID_VALUE); // COB-ID changes need the PDO invalid
            }
        }
        if is_comm && subindex == 2 && !(1..=240).contains(&data[0]) && data[0] < 0xFE {
            return Err(SdoAbortCode::INVALID_VALUE);
        }
        match (index, subindex) {
            // Only cyclic synchronous torque is simulated.
            (obj::MODES_OF_OPERATION, 0) if data[0] as i8 != obj::MODE_CST => {
                return Err(SdoAbortCode::INVALID_VALUE);
            }
            (obj::SOFTWARE_POSITION_LIMIT, 1) => {
                let min = i32::from_le_bytes([data[0], data[1], data[2], data[3]]);
                if min > self.od.i32(obj::SOFTWARE_POSITION_LIMIT, 2) {
                    return Err(SdoAbortCode::MAX_BELOW_MIN);
                }
            }
            (obj::SOFTWARE_POSITION_LIMIT, 2) => {
                let max = i32::from_le_bytes([data[0], data[1], data[2], data[3]]);
                if max < self.od.i32(obj::SOFTWARE_POSITION_LIMIT, 1) {
                    return Err(SdoAbortCode::MAX_BELOW_MIN);
                }
            }
            _ => {}
        }
        self.od.set(index, subindex, data);
        match (index, subindex) {
            (obj::CONTROLWORD, 0) => self.on_controlword(u16::from_le_bytes([data[0], data[1]])),
            (obj::PRODUCER_HEARTBEAT_TIME, 0) => {
                let ms = u16::from_le_bytes([data[0], data[1]]);
                self.heartbeat
                    .set_period(Duration::from_millis(ms.into()), self.now);
            }
            (obj::CONSUMER_HEARTBEAT_TIME, 1) => {
                let (node, ms) = heartbeat::decode_consumer_entry(u32::from_le_bytes([
                    data[0], data[1], data[2], data[3],
                ]));
                self.host = match NodeId::new(node) {
                    Ok(node) if ms > 0 => Some(HeartbeatConsumer::new(
                        node,
                        Duration::from_millis(ms.into()),
                    )),
                    _ => None,
                };
                self.host_lost_reported = false;
            }
            _ => {}
        }
        Ok(())
    }
}

impl SimulatedNode for SimEpos4 {
    fn on_frame(&mut self, frame: &CanFrame, now: Duration, out: &mut Vec<CanFrame>) {
        if self.silent {
            return;
        }
        self.step_to(now);
        let Some(id) = frame.standard_id() else {
            return;
        };
        let me = self.config.node_id;
        match cob::classify(id) {
            Service::Nmt => {
                if let Some((command, target)) = nmt::decode_command(frame.data())
                    && target.includes(me)
                {
                    self.on_nmt(command);
                }
            }
            Service::Sync if self.nmt == NmtState::Operational => self.on_sync(),
            Service::SdoRx(node) if node == me && self.nmt != NmtState::Stopped => {
                self.stats.sdo_requests += 1;
                let mut server = std::mem::take(&mut self.sdo);
                let response = server.handle(frame.data(), self);
                self.sdo = server;
                if let Some(response) = response
                    && let Ok(bytes) = response.encode()
                {
                    let frame = CanFrame::standard(cob::sdo_tx(me), &bytes);
                    self.send(frame);
                }
            }
            Service::Heartbeat(node) => {
                if let Some(host) = self.host.as_mut()
                    && host.node() == node
                    && let Some(state) = heartbeat::decode(frame.data())
                {
                    host.on_heartbeat(now, state);
                    self.host_lost_reported = false;
                }
            }
            _ => {
                if self.nmt == NmtState::Operational
                    && let Some(number) = self.rpdo_number(id)
                {
                    self.stats.rpdos += 1;
                    let kind = self
                        .od
                        .u8(communication_index(PdoDirection::Receive, number), 2);
                    if (1..=240).contains(&kind) || kind == 0 {
                        self.latched_rpdo[usize::from(number.offset())] =
                            Some(frame.data().to_vec());
                    } else {
                        let data = frame.data().to_vec();
                        self.apply_rpdo(number, &data);
                    }
                }
            }
        }
        self.update_torque();
        out.append(&mut self.outbox);
    }

    fn advance_to(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        self.step_to(now);
        if self.silent {
            self.outbox.clear();
            return;
        }
        if !self.booted {
            self.booted = true;
            let frame = heartbeat::frame(self.config.node_id, NmtState::BootUp);
            self.send(frame);
        }
        if let Some(fault) = self.pending_fault.take() {
            self.raise_fault(fault);
        }
        self.supervise();
        if let Some(frame) = self.heartbeat.poll(now, self.nmt) {
            self.stats.heartbeats += 1;
            self.outbox.push(frame);
        }
        // State changes above act on the power stage at once.
        self.update_torque();
        out.append(&mut self.outbox);
    }
}

/// A shared handle to a simulated drive on a bus.
#[derive(Clone)]
pub struct SimEpos4Handle {
    inner: Arc<Mutex<SimEpos4>>,
}

impl SimEpos4Handle {
    /// Runs `f` on the node (do not call the bus from inside).
    pub fn with<R>(&self, f: impl FnOnce(&mut SimEpos4) -> R) -> R {
        f(&mut lock(&self.inner))
    }
    pub fn drive_state(&self) -> DriveState {
        self.with(|n| n.drive_state())
    }
    pub fn nmt_state(&self) -> NmtState {
        self.with(|n| n.nmt_state())
    }
    pub fn position(&self) -> f64 {
        self.with(|n| n.position())
    }
    pub fn velocity(&self) -> f64 {
        self.with(|n| n.velocity())
    }
    pub fn applied_torque(&self) -> f64 {
        self.with(|n| n.applied_torque())
    }
    pub fn set_output_state(&self, position: f64, velocity: f64) {
        self.with(|n| n.set_output_state(position, velocity))
    }
    pub fn set_load_torque(&self, torque: f64) {
        self.with(|n| n.set_load_torque(torque))
    }
    pub fn inject_fault(&self, error_code: u16, error_register: u8, manufacturer: [u8; 5]) {
        self.with(|n| n.inject_fault(error_code, error_register, manufacturer))
    }
    pub fn set_silent(&self, silent: bool) {
        self.with(|n| n.set_silent(silent))
    }
    pub fn stats(&self) -> SimStats {
        self.with(|n| n.stats())
    }
}

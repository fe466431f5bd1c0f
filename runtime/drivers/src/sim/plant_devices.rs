//! Simulated sensors and drives behind the driver traits ([`Actuator`], [`LinkAngleSensor`]):
//! what the control loop sees of the simulated plant, with the imperfections of the real parts.
//!
//! - motor encoders: 4096 counts per turn × 4 (quadrature) × gear 100 on the gearbox output;
//!   the velocity is the drive's: the difference of quantised positions over one cycle;
//! - spring deflection encoders (one per SEA, across the spring): 20-bit absolute, 2²⁰ counts
//!   per turn (6 µrad, 0.005 N·m at k = 800 N·m/rad);
//! - IMUs on L3 and L4 reporting Q3 and Q4 (relative to L1, L2): a new sample every 10 ms
//!   (BNO055 fusion rate), 10 ms old, with 0.2° of Gaussian noise;
//! - drives: torque commands clamped to the drive limit, applied from the next plant step;
//!   a quick-stopped or faulted drive applies no motor torque and engages the motor's fail-safe
//!   holding brake instead ([`SimBus::braking`]; the world applies it to the plant), so the
//!   springs keep carrying the leg against a locked motor; a disabled drive applies nothing;
//! - the CAN link: when it goes silent (fault injection) every read, command and quick-stop
//!   request times out; each drive keeps its last torque until its own RPDO timeout
//!   ([`SensorConfig::drive_link_timeout_s`]) and then quick-stops on its own, as an EPOS4 does.
//!
//! These are the simulator's devices at the level of the driver traits (no protocol): the
//! protocol-level simulations of the same parts are [`super::SimEpos4`], [`super::SimBno055`] and
//! [`super::SimSpringEncoder`].
//!
//! All devices share one [`SimBus`] (single-threaded, `Rc<RefCell<…>>`), which the simulation
//! world updates after every control period; fault injection freezes or fails a device there.

// Joint-indexed arrays are walked in parallel (both actuators, or x and y): an index reads
// more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::Duration;

use super::rng::SimRng;
use crate::hal::{Actuator, ActuatorState, LinkAngleSample, LinkAngleSensor, SampleStamp};

/// The actuated joints of the five-bar (Q1, Q2): one drive, one spring and one IMU each.
pub const NA: usize = 2;

/// The link-side brake's slip torque (N·m at the joint output), the simulated device's default.
pub const LINK_BRAKE_SLIP_NM: f64 = 500.0;

/// Resolution and timing of the simulated sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SensorConfig {
    /// Motor encoder counts per turn of the gearbox output (cpr × 4 × gear ratio).
    pub motor_counts_per_turn: f64,
    /// Spring deflection encoder counts per turn.
    pub deflection_counts_per_turn: f64,
    /// IMU angle noise (1 σ), rad.
    pub imu_noise_rad: f64,
    /// IMU latency, s.
    pub imu_latency_s: f64,
    /// IMU sample period, s.
    pub imu_period_s: f64,
    /// The drives' torque limit (gearbox output), N·m.
    pub drive_torque_limit: f64,
    /// The holding brake's slip torque (gearbox output), N·m.
    pub brake_torque_limit: f64,
    /// The link-side (joint output) brake's slip torque, N·m; 0: the device without link-side
    /// brakes (the motors' brakes alone, holding through the springs).
    pub link_brake_torque_limit: f64,
    /// How long a drive keeps its last command without hearing from the master, s.
    pub drive_link_timeout_s: f64,
    pub seed: u64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            motor_counts_per_turn: 4096.0 * 4.0 * 100.0,
            deflection_counts_per_turn: f64::from(1u32 << 20),
            imu_noise_rad: 0.2f64.to_radians(),
            imu_latency_s: 0.010,
            imu_period_s: 0.010,
            drive_torque_limit: 120.0,
            brake_torque_limit: 150.0,
            link_brake_torque_limit: LINK_BRAKE_SLIP_NM,
            drive_link_timeout_s: 0.010,
            seed: 0x5EED_2024,
        }
    }
}

/// Why a simulated device refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimDeviceError {
    #[error("drive {joint}: torque command {value} is not finite")]
    NonFinite { joint: usize, value: f64 },
    #[error("drive {joint} is not enabled")]
    NotEnabled { joint: usize },
    #[error("{device} has failed (injected fault)")]
    Failed { device: String },
    #[error("{device} has no sample yet")]
    NoSample { device: String },
    #[error("{device}: no response (timed out)")]
    Timeout { device: String },
    #[error("drive {joint} is in its fault state (power stage off)")]
    DriveFault { joint: usize },
}

/// How a sensor that still answers lies (fault injection): frames keep coming, the value is
/// wrong.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(
    feature = "serde",
    serde(rename_all = "snake_case", tag = "lie", content = "value")
)]
pub enum Lie {
    /// Tells the truth.
    #[default]
    None,
    /// Repeats the value it had when it stuck, with fresh stamps.
    Stuck,
    /// Reads this non-finite value (NaN, ±inf), with fresh stamps.
    NonFinite(f64),
}

#[derive(Debug, Clone, Default)]
struct ImuChannel {
    /// (time, true angle), oldest first, covering at least the latency.
    history: VecDeque<(f64, f64)>,
    next_sample_t: f64,
    sample: Option<LinkAngleSample>,
    counter: u64,
    frozen: bool,
    failed: bool,
    /// Dropped out: no new samples and every read times out.
    dropped: bool,
    lie: Lie,
}

impl ImuChannel {
    /// The true angle at time `t` (linear interpolation in the history).
    fn angle_at(&self, t: f64) -> Option<f64> {
        let mut previous: Option<(f64, f64)> = None;
        for &(ti, ai) in &self.history {
            if ti >= t {
                return Some(match previous {
                    Some((t0, a0)) if ti > t0 => a0 + (ai - a0) * (t - t0) / (ti - t0),
                    _ => ai,
                });
            }
            previous = Some((ti, ai));
        }
        previous.map(|p| p.1)
    }
}

#[derive(Debug)]
struct BusState {
    config: SensorConfig,
    noise: SimRng,
    t: f64,
    cycle: u64,
    position: [f64; NA],
    velocity: [f64; NA],
    deflection: [f64; NA],
    deflection_frozen: [bool; NA],
    encoder_frozen: [bool; NA],
    encoder_lie: [Lie; NA],
    deflection_lie: [Lie; NA],
    /// An encoder glitch under way: (offset in counts, readings left).
    encoder_glitch: [(f64, u32); NA],
    /// The drive is in its fault state.
    faulted: [bool; NA],
    /// Since when the CAN link has been silent, s.
    link_silent_since: Option<f64>,
    commands: [f64; NA],
    enabled: [bool; NA],
    quick_stopped: [bool; NA],
    imu: [ImuChannel; NA],
    started: bool,
}

impl BusState {
    fn applied(&self, i: usize) -> f64 {
        if self.enabled[i] && !self.quick_stopped[i] && !self.faulted[i] {
            self.commands[i]
        } else {
            0.0
        }
    }

    /// The error of a drive that cannot be reached or is faulted.
    fn unreachable(&self, joint: usize) -> Option<SimDeviceError> {
        if self.link_silent_since.is_some() {
            Some(SimDeviceError::Timeout {
                device: format!("drive {joint} (CAN)"),
            })
        } else if self.faulted[joint] {
            Some(SimDeviceError::DriveFault { joint })
        } else {
            None
        }
    }
}

/// The shared state of all simulated devices.
#[derive(Debug, Clone)]
pub struct SimBus {
    inner: Rc<RefCell<BusState>>,
}

fn quantise(value: f64, counts_per_turn: f64) -> f64 {
    let step = std::f64::consts::TAU / counts_per_turn;
    (value / step).round() * step
}

fn stamp(counter: u64, t: f64) -> SampleStamp {
    SampleStamp {
        counter,
        time: Duration::from_secs_f64(t.max(0.0)),
    }
}

impl SimBus {
    pub fn new(config: SensorConfig) -> Self {
        Self {
            inner: Rc::new(RefCell::new(BusState {
                noise: SimRng::new(config.seed),
                config,
                t: 0.0,
                cycle: 0,
                position: [0.0; NA],
                velocity: [0.0; NA],
                deflection: [0.0; NA],
                deflection_frozen: [false; NA],
                encoder_frozen: [false; NA],
                encoder_lie: [Lie::None; NA],
                deflection_lie: [Lie::None; NA],
                encoder_glitch: [(0.0, 0); NA],
                faulted: [false; NA],
                link_silent_since: None,
                commands: [0.0; NA],
                enabled: [false; NA],
                quick_stopped: [false; NA],
                imu: [ImuChannel::default(), ImuChannel::default()],
                started: false,
            })),
        }
    }

    /// New readings at time `t` from the true motor angles θ, spring deflections θ − q_a and
    /// the passive angles Q3, Q4.
    pub fn update(&self, t: f64, theta: [f64; NA], deflection: [f64; NA], passive: [f64; NA]) {
        let mut b = self.inner.borrow_mut();
        let dt = t - b.t;
        let config = b.config;
        for i in 0..NA {
            if b.encoder_frozen[i] {
                continue;
            }
            match b.deflection_lie[i] {
                Lie::None => {}
                // Stuck: the value is simply not updated below.
                Lie::Stuck => {}
                Lie::NonFinite(v) => b.deflection[i] = v,
            }
            match b.encoder_lie[i] {
                Lie::None => {}
                // A stuck encoder: the drive's velocity (a difference of its counts) is 0.
                Lie::Stuck => {
                    b.velocity[i] = 0.0;
                    if b.deflection_lie[i] == Lie::None && !b.deflection_frozen[i] {
                        b.deflection[i] =
                            quantise(deflection[i], config.deflection_counts_per_turn);
                    }
                    continue;
                }
                Lie::NonFinite(v) => {
                    b.position[i] = v;
                    b.velocity[i] = v;
                    if b.deflection_lie[i] == Lie::None && !b.deflection_frozen[i] {
                        b.deflection[i] =
                            quantise(deflection[i], config.deflection_counts_per_turn);
                    }
                    continue;
                }
            }
            let mut p = quantise(theta[i], config.motor_counts_per_turn);
            let (offset, left) = b.encoder_glitch[i];
            if left > 0 {
                p += offset * std::f64::consts::TAU / config.motor_counts_per_turn;
                b.encoder_glitch[i].1 = left - 1;
            }
            b.velocity[i] = if b.started && dt > 0.0 {
                (p - b.position[i]) / dt
            } else {
                0.0
            };
            b.position[i] = p;
            if !b.deflection_frozen[i] && b.deflection_lie[i] == Lie::None {
                b.deflection[i] = quantise(deflection[i], config.deflection_counts_per_turn);
            }
        }
        for i in 0..NA {
            let horizon = t - 4.0 * config.imu_latency_s.max(config.imu_period_s);
            let channel = &mut b.imu[i];
            channel.history.push_back((t, passive[i]));
            while channel.history.len() > 2 && channel.history[1].0 < horizon {
                channel.history.pop_front();
            }
        }
        // IMU samples due by now (their fusion clock runs on its own period).
        for i in 0..NA {
            loop {
                let due = b.imu[i].next_sample_t;
                if due > t + 1e-12 {
                    break;
                }
                let seen = b.imu[i].angle_at(due - config.imu_latency_s);
                let noise = b.noise.normal() * config.imu_noise_rad;
                let channel = &mut b.imu[i];
                channel.next_sample_t = due + config.imu_period_s;
                if channel.frozen || channel.failed || channel.dropped {
                    continue;
                }
                let angle = match (channel.lie, channel.sample) {
                    (Lie::None, _) => seen.map(|a| a + noise),
                    (Lie::Stuck, Some(last)) => Some(last.angle),
                    (Lie::Stuck, None) => seen.map(|a| a + noise),
                    (Lie::NonFinite(v), _) => Some(v),
                };
                if let Some(angle) = angle {
                    channel.counter += 1;
                    channel.sample = Some(LinkAngleSample {
                        angle,
                        stamp: stamp(channel.counter, due),
                    });
                }
            }
        }
        // The drives' own RPDO timeout: without the master, each quick-stops by itself.
        if let Some(since) = b.link_silent_since
            && t - since >= config.drive_link_timeout_s - 1e-12
        {
            for i in 0..NA {
                if b.enabled[i] {
                    b.quick_stopped[i] = true;
                }
            }
        }
        b.t = t;
        b.cycle += 1;
        b.started = true;
    }

    /// What the encoders read now, as the drives and the spring encoders report it (quantised,
    /// faults included): the motor angles on the gearbox output and the spring deflections,
    /// rad. For the record a session keeps (identification reads them, as it would on the
    /// hardware, rather than the plant's truth).
    pub fn readings(&self) -> ([f64; NA], [f64; NA]) {
        let b = self.inner.borrow();
        (b.position, b.deflection)
    }

    /// The torques the drives apply now (0 when disabled, quick-stopped or faulted).
    pub fn applied_torques(&self) -> [f64; NA] {
        let b = self.inner.borrow();
        std::array::from_fn(|i| b.applied(i))
    }

    /// Whether the holding brake of `joint`'s motor is engaged (quick-stopped or faulted).
    pub fn braking(&self, joint: usize) -> bool {
        let b = self.inner.borrow();
        joint < NA && (b.quick_stopped[joint] || b.faulted[joint])
    }

    /// The brake's slip torque, N·m.
    pub fn brake_torque_limit(&self) -> f64 {
        self.inner.borrow().config.brake_torque_limit
    }

    /// Fault injection: the motor encoder of `joint` reads `counts` counts off for the next
    /// `readings` readings (an implausible jump and back).
    pub fn glitch_encoder(&self, joint: usize, counts: f64, readings: u32) {
        if let Some(g) = self.inner.borrow_mut().encoder_glitch.get_mut(joint) {
            *g = (counts, readings);
        }
    }

    /// Fault injection: drive `joint` goes to its fault state (no torque, reads report it).
    pub fn fault_drive(&self, joint: usize) {
        if let Some(f) = self.inner.borrow_mut().faulted.get_mut(joint) {
            *f = true;
        }
    }

    /// Fault injection: the CAN link to both drives goes silent from now on.
    pub fn silence_link(&self) {
        let mut b = self.inner.borrow_mut();
        if b.link_silent_since.is_none() {
            b.link_silent_since = Some(b.t);
        }
    }

    /// Fault injection: IMU `index` drops out (no new samples, reads time out).
    pub fn drop_imu(&self, index: usize) {
        if let Some(c) = self.inner.borrow_mut().imu.get_mut(index) {
            c.dropped = true;
        }
    }

    /// Whether drive `joint` was quick-stopped.
    pub fn quick_stopped(&self, joint: usize) -> bool {
        self.inner
            .borrow()
            .quick_stopped
            .get(joint)
            .copied()
            .unwrap_or(false)
    }

    /// Fault injection: IMU `index` keeps its last sample (the counter stops).
    pub fn freeze_imu(&self, index: usize) {
        if let Some(c) = self.inner.borrow_mut().imu.get_mut(index) {
            c.frozen = true;
        }
    }

    /// Fault injection: IMU `index` fails every read.
    pub fn fail_imu(&self, index: usize) {
        if let Some(c) = self.inner.borrow_mut().imu.get_mut(index) {
            c.failed = true;
        }
    }

    /// Fault injection: the deflection encoder of `joint` keeps its last reading.
    pub fn freeze_deflection(&self, joint: usize) {
        if let Some(f) = self.inner.borrow_mut().deflection_frozen.get_mut(joint) {
            *f = true;
        }
    }

    /// Fault injection: the motor encoder of `joint` lies (its frames keep coming).
    pub fn lie_encoder(&self, joint: usize, lie: Lie) {
        if let Some(l) = self.inner.borrow_mut().encoder_lie.get_mut(joint) {
            *l = lie;
        }
    }

    /// Fault injection: the spring deflection encoder of `joint` lies.
    pub fn lie_deflection(&self, joint: usize, lie: Lie) {
        if let Some(l) = self.inner.borrow_mut().deflection_lie.get_mut(joint) {
            *l = lie;
        }
    }

    /// Fault injection: IMU `index` lies.
    pub fn lie_imu(&self, index: usize, lie: Lie) {
        if let Some(c) = self.inner.borrow_mut().imu.get_mut(index) {
            c.lie = lie;
        }
    }

    /// Fault injection: the motor encoder of `joint` stops updating (and its stamp with it).
    pub fn freeze_encoder(&self, joint: usize) {
        if let Some(f) = self.inner.borrow_mut().encoder_frozen.get_mut(joint) {
            *f = true;
        }
    }

    pub fn actuator(&self, joint: usize) -> SimActuator {
        SimActuator {
            bus: self.clone(),
            joint,
            stamp: 0,
        }
    }

    pub fn deflection_sensor(&self, joint: usize) -> SimDeflectionSensor {
        SimDeflectionSensor {
            bus: self.clone(),
            joint,
            stamp: 0,
        }
    }

    pub fn imu(&self, index: usize) -> SimImu {
        SimImu {
            bus: self.clone(),
            index,
        }
    }
}

/// A simulated EPOS4 + motor + gearbox in cyclic synchronous torque mode.
#[derive(Debug, Clone)]
pub struct SimActuator {
    bus: SimBus,
    joint: usize,
    stamp: u64,
}

impl Actuator for SimActuator {
    type Error = SimDeviceError;

    fn read(&mut self) -> Result<ActuatorState, SimDeviceError> {
        let b = self.bus.inner.borrow();
        let j = self.joint.min(NA - 1);
        if let Some(e) = b.unreachable(j) {
            return Err(e);
        }
        if !b.encoder_frozen[j] {
            self.stamp = b.cycle;
        }
        let applied = b.applied(j);
        Ok(ActuatorState {
            position: b.position[j],
            velocity: b.velocity[j],
            torque: applied,
            stamp: stamp(self.stamp, b.t),
        })
    }

    fn command_torque(&mut self, torque: f64) -> Result<(), SimDeviceError> {
        let joint = self.joint.min(NA - 1);
        if !torque.is_finite() {
            return Err(SimDeviceError::NonFinite {
                joint,
                value: torque,
            });
        }
        let mut b = self.bus.inner.borrow_mut();
        if let Some(e) = b.unreachable(joint) {
            return Err(e);
        }
        if !b.enabled[joint] || b.quick_stopped[joint] {
            return Err(SimDeviceError::NotEnabled { joint });
        }
        let limit = b.config.drive_torque_limit;
        b.commands[joint] = torque.clamp(-limit, limit);
        Ok(())
    }

    fn enable(&mut self) -> Result<(), SimDeviceError> {
        let joint = self.joint.min(NA - 1);
        let mut b = self.bus.inner.borrow_mut();
        if let Some(e) = b.unreachable(joint) {
            return Err(e);
        }
        b.enabled[joint] = true;
        b.quick_stopped[joint] = false;
        b.commands[joint] = 0.0;
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), SimDeviceError> {
        let joint = self.joint.min(NA - 1);
        let mut b = self.bus.inner.borrow_mut();
        // A silent node cannot be told; a faulted drive is already in its fault reaction.
        if let Some(e) = b.unreachable(joint) {
            return Err(e);
        }
        b.quick_stopped[joint] = true;
        b.commands[joint] = 0.0;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), SimDeviceError> {
        let joint = self.joint.min(NA - 1);
        let mut b = self.bus.inner.borrow_mut();
        b.enabled[joint] = false;
        b.commands[joint] = 0.0;
        Ok(())
    }
}

/// A simulated spring deflection encoder: θ − q_a of one SEA, quantised.
#[derive(Debug, Clone)]
pub struct SimDeflectionSensor {
    bus: SimBus,
    joint: usize,
    stamp: u64,
}

impl LinkAngleSensor for SimDeflectionSensor {
    type Error = SimDeviceError;

    fn read_angle(&mut self) -> Result<LinkAngleSample, SimDeviceError> {
        let b = self.bus.inner.borrow();
        let j = self.joint.min(NA - 1);
        if !b.deflection_frozen[j] {
            self.stamp = b.cycle;
        }
        Ok(LinkAngleSample {
            angle: b.deflection[j],
            stamp: stamp(self.stamp, b.t),
        })
    }
}

/// A simulated IMU pair giving Q3 (index 0, L3 relative to L1) or Q4 (index 1).
#[derive(Debug, Clone)]
pub struct SimImu {
    bus: SimBus,
    index: usize,
}

impl LinkAngleSensor for SimImu {
    type Error = SimDeviceError;

    fn read_angle(&mut self) -> Result<LinkAngleSample, SimDeviceError> {
        let b = self.bus.inner.borrow();
        let channel = &b.imu[self.index.min(NA - 1)];
        // Named only when failing: a read allocates nothing.
        let device = || format!("IMU of L{}", self.index + 3);
        if channel.failed {
            return Err(SimDeviceError::Failed { device: device() });
        }
        if channel.dropped {
            return Err(SimDeviceError::Timeout { device: device() });
        }
        channel
            .sample
            .ok_or_else(|| SimDeviceError::NoSample { device: device() })
    }
}

//! A simulated BNO055 on I²C (`embedded_hal::i2c::I2c`), register-accurate for what the drivers
//! use: chip and sub-chip ids (0x00–0x06), page id (0x07), quaternion (0x20–0x27, 1 = 2¹⁴ LSB,
//! little-endian w x y z), gravity vector (0x2E–0x33, 1 m/s² = 100 LSB), calibration and system
//! status (0x35, 0x39, 0x3A), OPR_MODE (0x3D), PWR_MODE (0x3E) and SYS_TRIGGER (0x3F, bit 5
//! resets). Register pointer set by the first written byte, auto-increment on reads and writes.
//! Euler angles, raw sensor data and page 1 are not modelled (they read as zero).
//!
//! In a fusion mode the device produces a new orientation sample every 10 ms of the clock (or
//! on every read without a clock): the set orientation, rotated by Gaussian noise. Faults: no
//! acknowledge (the chip is gone), frozen fusion output, and a spontaneous reset (back to
//! CONFIG mode with zeroed outputs, as after a brown-out).
//!
//! Cloning the handle shares the device, so a test keeps one clone while the driver owns
//! the other.

use super::rng::SimRng;
use crate::clock::{Clock, SimClock};
use crate::imu::quaternion::Quaternion;
use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

pub const CHIP_ID: u8 = 0xA0;
pub const REG_CHIP_ID: u8 = 0x00;
pub const REG_PAGE_ID: u8 = 0x07;
pub const REG_QUATERNION: u8 = 0x20;
pub const REG_GRAVITY: u8 = 0x2E;
pub const REG_CALIB_STAT: u8 = 0x35;
pub const REG_SYS_STATUS: u8 = 0x39;
pub const REG_SYS_ERR: u8 = 0x3A;
pub const REG_OPR_MODE: u8 = 0x3D;
pub const REG_PWR_MODE: u8 = 0x3E;
pub const REG_SYS_TRIGGER: u8 = 0x3F;
pub const MODE_CONFIG: u8 = 0x00;
pub const MODE_IMU: u8 = 0x08;
pub const MODE_NDOF: u8 = 0x0C;
/// Default I²C address (COM3 low); 0x29 is the alternative.
pub const DEFAULT_ADDRESS: u8 = 0x28;
pub const FUSION_PERIOD: Duration = Duration::from_millis(10);

/// An injected device fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuFault {
    /// Every transaction fails: address not acknowledged.
    NoAcknowledge,
    /// The fusion output stops changing.
    Frozen,
}

/// The I²C error of the simulated bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimI2cError(pub ErrorKind);

impl embedded_hal::i2c::Error for SimI2cError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

impl std::fmt::Display for SimI2cError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "simulated I²C: {:?}", self.0)
    }
}

impl std::error::Error for SimI2cError {}

#[derive(Debug)]
struct Device {
    address: u8,
    registers: [u8; 0x80],
    pointer: u8,
    orientation: Quaternion,
    noise_std: f64,
    rng: SimRng,
    clock: Option<SimClock>,
    last_fusion: Option<Duration>,
    fault: Option<ImuFault>,
    transactions: u64,
}

fn is_fusion(mode: u8) -> bool {
    (0x08..=0x0C).contains(&mode)
}

impl Device {
    fn reset(&mut self) {
        let mut r = [0u8; 0x80];
        r[0x00] = CHIP_ID;
        r[0x01] = 0xFB; // accelerometer id
        r[0x02] = 0x32; // magnetometer id
        r[0x03] = 0x0F; // gyroscope id
        r[0x04] = 0x11; // software revision, LSB
        r[0x05] = 0x03; // software revision, MSB
        r[0x06] = 0x15; // bootloader revision
        self.registers = r;
        self.pointer = 0;
        self.last_fusion = None;
    }

    fn mode(&self) -> u8 {
        self.registers[usize::from(REG_OPR_MODE)] & 0x0F
    }

    /// Produces a new fused sample if one is due.
    fn fuse(&mut self) {
        let mode = self.mode();
        if !is_fusion(mode) || self.fault == Some(ImuFault::Frozen) {
            return;
        }
        if let Some(clock) = &self.clock {
            let now = clock.now();
            if let Some(last) = self.last_fusion
                && now < last + FUSION_PERIOD
            {
                return;
            }
            self.last_fusion = Some(now);
        }
        let noise =
            [self.rng.normal(), self.rng.normal(), self.rng.normal()].map(|n| n * self.noise_std);
        let angle = (noise[0] * noise[0] + noise[1] * noise[1] + noise[2] * noise[2]).sqrt();
        let q = match Quaternion::from_axis_angle(noise, angle) {
            Some(n) => self.orientation * n,
            None => self.orientation,
        };
        let q = q.normalized().unwrap_or(Quaternion::IDENTITY);
        let lsb = |v: f64| (v * 16384.0).round().clamp(-32768.0, 32767.0) as i16;
        let base = usize::from(REG_QUATERNION);
        for (i, v) in [q.w, q.x, q.y, q.z].into_iter().enumerate() {
            self.registers[base + 2 * i..base + 2 * i + 2].copy_from_slice(&lsb(v).to_le_bytes());
        }
        let g = q.rotate_inverse([0.0, 0.0, 9.80665]);
        let base = usize::from(REG_GRAVITY);
        for (i, v) in g.into_iter().enumerate() {
            let raw = (v * 100.0).round().clamp(-32768.0, 32767.0) as i16;
            self.registers[base + 2 * i..base + 2 * i + 2].copy_from_slice(&raw.to_le_bytes());
        }
        // Gyroscope and accelerometer calibrated; magnetometer unused in IMU mode.
        self.registers[usize::from(REG_CALIB_STAT)] = if mode == MODE_IMU { 0xFC } else { 0xFF };
        self.registers[usize::from(REG_SYS_STATUS)] = 5; // running with fusion
    }

    fn write_register(&mut self, register: u8, value: u8) {
        let r = usize::from(register & 0x7F);
        match register {
            0x00..=0x06 => {} // read-only ids
            REG_SYS_TRIGGER if value & 0x20 != 0 => self.reset(),
            REG_OPR_MODE => {
                self.registers[r] = value & 0x0F;
                self.registers[usize::from(REG_SYS_STATUS)] =
                    if is_fusion(value & 0x0F) { 5 } else { 0 };
                self.last_fusion = None;
            }
            _ => self.registers[r] = value,
        }
    }
}

/// A handle to a simulated BNO055.
#[derive(Debug, Clone)]
pub struct SimBno055 {
    device: Arc<Mutex<Device>>,
}

fn lock(m: &Mutex<Device>) -> MutexGuard<'_, Device> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl SimBno055 {
    /// A device at `address`, level (identity orientation), noiseless, new sample per read.
    pub fn new(address: u8) -> Self {
        let mut device = Device {
            address,
            registers: [0; 0x80],
            pointer: 0,
            orientation: Quaternion::IDENTITY,
            noise_std: 0.0,
            rng: SimRng::new(u64::from(address)),
            clock: None,
            last_fusion: None,
            fault: None,
            transactions: 0,
        };
        device.reset();
        SimBno055 {
            device: Arc::new(Mutex::new(device)),
        }
    }

    /// Fuses at 100 Hz of this clock instead of on every read.
    pub fn with_clock(self, clock: SimClock) -> Self {
        lock(&self.device).clock = Some(clock);
        self
    }

    /// Gaussian orientation noise (rad, per axis) with a seed.
    pub fn with_noise(self, std_rad: f64, seed: u64) -> Self {
        {
            let mut d = lock(&self.device);
            d.noise_std = if std_rad.is_finite() {
                std_rad.abs()
            } else {
                0.0
            };
            d.rng = SimRng::new(seed);
        }
        self
    }

    /// Sets the true orientation (sensor → world); normalised, ignored if degenerate.
    pub fn set_orientation(&self, q: Quaternion) {
        if let Some(q) = q.normalized() {
            lock(&self.device).orientation = q;
        }
    }

    pub fn orientation(&self) -> Quaternion {
        lock(&self.device).orientation
    }

    pub fn set_fault(&self, fault: Option<ImuFault>) {
        lock(&self.device).fault = fault;
    }

    /// The chip resets on its own (brown-out): CONFIG mode, zeroed outputs.
    pub fn spontaneous_reset(&self) {
        lock(&self.device).reset();
    }

    /// OPR_MODE as the chip has it.
    pub fn mode(&self) -> u8 {
        lock(&self.device).mode()
    }

    /// Raw register (page 0), for tests.
    pub fn register(&self, register: u8) -> u8 {
        let mut d = lock(&self.device);
        d.fuse();
        d.registers[usize::from(register & 0x7F)]
    }

    pub fn transactions(&self) -> u64 {
        lock(&self.device).transactions
    }
}

impl ErrorType for SimBno055 {
    type Error = SimI2cError;
}

impl I2c for SimBno055 {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), SimI2cError> {
        let mut d = lock(&self.device);
        d.transactions += 1;
        if address != d.address || d.fault == Some(ImuFault::NoAcknowledge) {
            return Err(SimI2cError(ErrorKind::NoAcknowledge(
                NoAcknowledgeSource::Address,
            )));
        }
        let mut pointer_set = false;
        for op in operations.iter_mut() {
            match op {
                Operation::Write(bytes) => {
                    let mut bytes = bytes.iter();
                    if !pointer_set {
                        let Some(&register) = bytes.next() else {
                            continue;
                        };
                        d.pointer = register;
                        pointer_set = true;
                    }
                    for &value in bytes {
                        let register = d.pointer;
                        d.write_register(register, value);
                        d.pointer = d.pointer.wrapping_add(1) & 0x7F;
                    }
                }
                Operation::Read(buffer) => {
                    d.fuse();
                    for byte in buffer.iter_mut() {
                        *byte = d.registers[usize::from(d.pointer & 0x7F)];
                        d.pointer = d.pointer.wrapping_add(1) & 0x7F;
                    }
                }
            }
        }
        Ok(())
    }
}

/// A delay that does nothing, for driving the BNO055 crate against the simulator (its
/// 650 ms reset wait would otherwise sleep the test).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoDelay;

impl embedded_hal::delay::DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

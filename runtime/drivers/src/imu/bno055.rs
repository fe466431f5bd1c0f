//! The BNO055 over `embedded-hal` 1.0 I²C, through the `bno055` crate: chip id check and reset
//! at `init`, IMU fusion mode (OPR_MODE 0x08: accelerometer + gyroscope, no magnetometer, so
//! motors nearby do not disturb it), quaternion reads (0x20.., 1 = 2¹⁴ LSB). A quaternion
//! whose norm is far from 1 (e.g. all zeros after an unnoticed chip reset) is rejected here.

use super::quaternion::Quaternion;
use alloc::format;
use alloc::string::String;
use bno055::{BNO055OperationMode, Bno055};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::{ErrorKind, I2c};

/// What went wrong with an IMU.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImuError {
    #[error("I²C error talking to the IMU: {0:?}")]
    Bus(ErrorKind),
    #[error("IMU chip id is {0:#04x}, a BNO055 answers 0xa0")]
    InvalidChipId(u8),
    #[error("IMU is not in a fusion mode (quaternions need one)")]
    InvalidMode,
    #[error("IMU configuration rejected: {0}")]
    Config(String),
    #[error("IMU quaternion has norm {norm:.3}, not 1: fusion output invalid (chip reset?)")]
    Implausible { norm: f64 },
}

impl<E: embedded_hal::i2c::Error> From<bno055::Error<E>> for ImuError {
    fn from(e: bno055::Error<E>) -> Self {
        match e {
            bno055::Error::I2c(e) => ImuError::Bus(e.kind()),
            bno055::Error::InvalidChipId(id) => ImuError::InvalidChipId(id),
            bno055::Error::InvalidMode => ImuError::InvalidMode,
            bno055::Error::AccConfig(e) => ImuError::Config(format!("{e:?}")),
        }
    }
}

/// A source of orientation quaternions (an IMU, or a fixed reference).
pub trait QuaternionSource {
    fn read_quaternion(&mut self) -> Result<Quaternion, ImuError>;
    /// Whether the value never changes by design (a fixed reference): exempt from the
    /// frozen-data check.
    fn is_constant(&self) -> bool {
        false
    }
}

/// The ground (or any fixed body) as a reference with a constant orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedReference(pub Quaternion);

impl QuaternionSource for FixedReference {
    fn read_quaternion(&mut self) -> Result<Quaternion, ImuError> {
        Ok(self.0)
    }
    fn is_constant(&self) -> bool {
        true
    }
}

/// The BNO055's two I²C addresses (pin COM3 low / high). Note the `bno055` crate calls 0x29
/// its "default" and 0x28 its "alternative"; the names here say the address itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bno055Address {
    /// 0x28 (COM3 low; the usual breakout default and the domain notes' address).
    X28,
    /// 0x29 (COM3 high).
    X29,
}

/// One BNO055 on an I²C bus.
pub struct Bno055Imu<I, D> {
    device: Bno055<I>,
    delay: D,
}

impl<I, E, D> Bno055Imu<I, D>
where
    I: I2c<Error = E>,
    E: embedded_hal::i2c::Error,
    D: DelayNs,
{
    /// Talks to nothing until `init`.
    pub fn new(i2c: I, delay: D, address: Bno055Address) -> Self {
        let device = Bno055::new(i2c);
        let device = match address {
            Bno055Address::X28 => device.with_alternative_address(),
            Bno055Address::X29 => device,
        };
        Bno055Imu { device, delay }
    }

    /// Checks the chip id, resets the chip and starts IMU fusion (OPR_MODE 0x08).
    pub fn init(&mut self) -> Result<(), ImuError> {
        self.device.init(&mut self.delay)?;
        self.device
            .set_mode(BNO055OperationMode::IMU, &mut self.delay)?;
        Ok(())
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.device.destroy()
    }
}

impl<I, E, D> QuaternionSource for Bno055Imu<I, D>
where
    I: I2c<Error = E>,
    E: embedded_hal::i2c::Error,
    D: DelayNs,
{
    fn read_quaternion(&mut self) -> Result<Quaternion, ImuError> {
        let q = Quaternion::from(self.device.quaternion()?);
        let norm = q.norm();
        // The fused quaternion is unit to within the 2⁻¹⁴ quantisation; anything far off is
        // not an orientation.
        if !(0.95..=1.05).contains(&norm) {
            return Err(ImuError::Implausible { norm });
        }
        Ok(q)
    }
}

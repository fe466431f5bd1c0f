//! A simulated I²C bus carrying several simulated BNO055s, each answering its own address, as
//! the two IMUs of the device share one bus at 0x28 and 0x29.

use super::bno055::{SimBno055, SimI2cError};
use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};

/// A simulated I²C bus carrying several simulated BNO055s (each answers its own address).
#[derive(Clone, Default)]
pub struct SimI2cBus {
    devices: Vec<(u8, SimBno055)>,
}

impl SimI2cBus {
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds a device answering at `address` (its own address must be the same).
    pub fn with(mut self, address: u8, device: SimBno055) -> Self {
        self.devices.push((address, device));
        self
    }
}

impl ErrorType for SimI2cBus {
    type Error = SimI2cError;
}

impl I2c for SimI2cBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        match self.devices.iter_mut().find(|(a, _)| *a == address) {
            Some((_, device)) => device.transaction(address, operations),
            None => Err(SimI2cError(ErrorKind::NoAcknowledge(
                NoAcknowledgeSource::Address,
            ))),
        }
    }
}

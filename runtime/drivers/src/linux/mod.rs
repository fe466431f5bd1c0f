//! The Linux backends (feature `linux`): a SocketCAN interface as a [`CanBus`](crate::can::CanBus)
//! and an i2c-dev bus (`/dev/i2c-N`) as an `embedded-hal` I²C bus, linux-embedded-hal's
//! [`I2cdev`]: each `transaction` is one `I2C_RDWR` message sequence with repeated starts, which
//! the BNO055's register reads (write the pointer, then read) need. Their errors carry the OS
//! error (`std::io::Error`), which the protocol layers above never see.

mod socketcan;

pub use linux_embedded_hal::I2cdev;
pub use socketcan::{SocketCanBus, SocketCanError};

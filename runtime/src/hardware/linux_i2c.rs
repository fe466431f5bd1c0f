//! A Linux I²C bus (`/dev/i2c-N`) as an `embedded-hal` 1.0 [`I2c`], through the i2c-dev
//! `I2C_RDWR` ioctl: every `transaction` is one combined message sequence with repeated starts,
//! which the BNO055's register reads (write pointer, then read) need. Feature `linux-can`.

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;

const I2C_RDWR: libc::c_ulong = 0x0707;
const I2C_M_RD: u16 = 0x0001;

#[repr(C)]
struct I2cMsg {
    addr: u16,
    flags: u16,
    len: u16,
    buf: *mut u8,
}

#[repr(C)]
struct I2cRdwrIoctlData {
    msgs: *mut I2cMsg,
    nmsgs: u32,
}

/// The error of one transaction, with the OS error behind it.
#[derive(Debug)]
pub struct LinuxI2cError {
    pub kind: ErrorKind,
    pub os: std::io::Error,
}

impl std::fmt::Display for LinuxI2cError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}: {}", self.kind, self.os)
    }
}

impl embedded_hal::i2c::Error for LinuxI2cError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// An open i2c-dev device.
pub struct LinuxI2c {
    file: File,
}

impl LinuxI2c {
    pub fn open(path: &str) -> std::io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).open(path)?;
        Ok(LinuxI2c { file })
    }
}

impl ErrorType for LinuxI2c {
    type Error = LinuxI2cError;
}

impl I2c for LinuxI2c {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), LinuxI2cError> {
        let too_long = || LinuxI2cError {
            kind: ErrorKind::Other,
            os: std::io::Error::from(std::io::ErrorKind::InvalidInput),
        };
        let mut msgs = Vec::with_capacity(operations.len());
        for op in operations.iter_mut() {
            let (flags, len, buf) = match op {
                Operation::Read(b) => (I2C_M_RD, b.len(), b.as_mut_ptr()),
                // The kernel only reads from a write message's buffer.
                Operation::Write(b) => (0, b.len(), b.as_ptr().cast_mut()),
            };
            msgs.push(I2cMsg {
                addr: u16::from(address),
                flags,
                len: u16::try_from(len).map_err(|_| too_long())?,
                buf,
            });
        }
        if msgs.is_empty() {
            return Ok(());
        }
        let mut data = I2cRdwrIoctlData {
            msgs: msgs.as_mut_ptr(),
            nmsgs: u32::try_from(msgs.len()).map_err(|_| too_long())?,
        };
        // SAFETY: `data` points at `msgs`, whose buffers borrow `operations` for the whole
        // call; the kernel writes only into the read messages' buffers, within their lengths.
        let rc = unsafe { libc::ioctl(self.file.as_raw_fd(), I2C_RDWR as _, &mut data) };
        if rc < 0 {
            let os = std::io::Error::last_os_error();
            let kind = match os.raw_os_error() {
                Some(libc::ENXIO) | Some(libc::EREMOTEIO) => {
                    ErrorKind::NoAcknowledge(NoAcknowledgeSource::Unknown)
                }
                Some(libc::EAGAIN) => ErrorKind::ArbitrationLoss,
                _ => ErrorKind::Bus,
            };
            return Err(LinuxI2cError { kind, os });
        }
        Ok(())
    }
}

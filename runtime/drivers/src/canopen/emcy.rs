//! Emergency objects (CiA 301 §7.2.7): eight bytes on 0x080 + node id: the error code
//! (UNSIGNED16, little-endian), the error register (object 0x1001) and five manufacturer-specific
//! bytes. Error code 0x0000 means "error reset / no error". The classes of the code's high byte
//! follow CiA 301 Table 21 with the CiA 402 refinements a drive uses.

use super::cob::{self, NodeId};
use crate::can::{CanFrame, FrameError};
use alloc::vec::Vec;
use core::fmt;

/// Error register (object 0x1001) bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ErrorRegister(pub u8);

impl ErrorRegister {
    pub const GENERIC: u8 = 0x01;
    pub const CURRENT: u8 = 0x02;
    pub const VOLTAGE: u8 = 0x04;
    pub const TEMPERATURE: u8 = 0x08;
    pub const COMMUNICATION: u8 = 0x10;
    pub const DEVICE_PROFILE: u8 = 0x20;
    pub const MANUFACTURER: u8 = 0x80;

    /// Names of the set bits, for reports.
    pub fn flags(self) -> Vec<&'static str> {
        [
            (Self::GENERIC, "generic"),
            (Self::CURRENT, "current"),
            (Self::VOLTAGE, "voltage"),
            (Self::TEMPERATURE, "temperature"),
            (Self::COMMUNICATION, "communication"),
            (Self::DEVICE_PROFILE, "device profile"),
            (Self::MANUFACTURER, "manufacturer"),
        ]
        .into_iter()
        .filter(|(bit, _)| self.0 & bit != 0)
        .map(|(_, name)| name)
        .collect()
    }
}

/// Well-known error codes this project produces or reacts to.
pub mod codes {
    pub const NO_ERROR: u16 = 0x0000;
    pub const GENERIC: u16 = 0x1000;
    pub const OVERCURRENT: u16 = 0x2310;
    pub const OVERVOLTAGE: u16 = 0x3210;
    pub const UNDERVOLTAGE: u16 = 0x3220;
    pub const DEVICE_OVERTEMPERATURE: u16 = 0x4210;
    /// Life guard or heartbeat error (CiA 301).
    pub const HEARTBEAT: u16 = 0x8130;
    pub const PDO_LENGTH: u16 = 0x8210;
    /// Velocity speed controller (CiA 402): used by the simulator for "max motor speed exceeded".
    pub const VELOCITY_CONTROLLER: u16 = 0x8400;
    /// Following error (CiA 402).
    pub const FOLLOWING_ERROR: u16 = 0x8611;
    /// Reference limit (CiA 402): used by the simulator for "software position limit reached".
    pub const REFERENCE_LIMIT: u16 = 0x8612;
    pub const EXTERNAL: u16 = 0x9000;
}

/// One emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    pub error_code: u16,
    pub error_register: ErrorRegister,
    pub manufacturer: [u8; 5],
}

impl Emergency {
    pub fn new(error_code: u16, error_register: u8, manufacturer: [u8; 5]) -> Self {
        Emergency {
            error_code,
            error_register: ErrorRegister(error_register),
            manufacturer,
        }
    }

    /// Error code 0x0000: the node reports that its errors are gone.
    pub fn is_reset(&self) -> bool {
        self.error_code == codes::NO_ERROR
    }

    /// The CiA 301 / CiA 402 class of the error code.
    pub fn class(&self) -> &'static str {
        let code = self.error_code;
        match code {
            0x0000..=0x00FF => "error reset or no error",
            0x8110 => "CAN overrun (objects lost)",
            0x8120 => "CAN in error passive mode",
            0x8130 => "life guard or heartbeat error",
            0x8140 => "recovered from bus off",
            0x8150 => "CAN-ID collision",
            0x8210 => "PDO not processed due to length error",
            0x8220 => "PDO length exceeded",
            0x8611 => "following error",
            0x8612 => "reference limit",
            _ => match code >> 8 {
                0x10 => "generic error",
                0x20..=0x23 => "current",
                0x30..=0x33 => "voltage",
                0x40..=0x42 => "temperature",
                0x50 => "device hardware",
                0x60..=0x63 => "device software",
                0x70 => "additional modules",
                0x73 => "sensor",
                0x80 => "monitoring",
                0x81 => "communication",
                0x82 => "protocol error",
                0x83 => "torque control",
                0x84 => "velocity speed controller",
                0x85 => "position controller",
                0x86 => "positioning controller",
                0x87 => "sync controller",
                0x90 => "external error",
                0xF0 => "additional functions",
                0xFF => "device specific",
                _ => "unknown error class",
            },
        }
    }

    pub fn to_bytes(&self) -> [u8; 8] {
        let [lo, hi] = self.error_code.to_le_bytes();
        let m = self.manufacturer;
        [lo, hi, self.error_register.0, m[0], m[1], m[2], m[3], m[4]]
    }

    /// Decodes an EMCY payload. CiA 301 requires eight bytes; shorter payloads from lax
    /// devices are accepted if they hold at least code and register (missing bytes read 0).
    pub fn from_bytes(data: &[u8]) -> Option<Self> {
        if data.len() < 3 || data.len() > 8 {
            return None;
        }
        let mut manufacturer = [0u8; 5];
        manufacturer[..data.len() - 3].copy_from_slice(&data[3..]);
        Some(Emergency {
            error_code: u16::from_le_bytes([data[0], data[1]]),
            error_register: ErrorRegister(data[2]),
            manufacturer,
        })
    }

    pub fn frame(&self, node: NodeId) -> Result<CanFrame, FrameError> {
        CanFrame::standard(cob::emcy(node), &self.to_bytes())
    }
}

impl fmt::Display for Emergency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "EMCY {:#06x} ({}), error register {:#04x} [{}], manufacturer bytes {:02x?}",
            self.error_code,
            self.class(),
            self.error_register.0,
            self.error_register.flags().join(", "),
            self.manufacturer
        )
    }
}

//! The classic CAN 2.0 frame used throughout the drivers: an identifier (11 or 29 bit), up to
//! eight data bytes, or a remote request. It implements `embedded_can::Frame` so the CANopen
//! layer is written against the standard trait and any backend (in-memory, SocketCAN) can carry it.

use core::fmt;
use embedded_can::{Frame, Id, StandardId};

/// Largest payload of a classic CAN frame.
pub const MAX_DATA_LEN: usize = 8;

/// A classic CAN 2.0 frame: data or remote, standard or extended identifier.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: Id,
    data: [u8; MAX_DATA_LEN],
    dlc: u8,
    remote: bool,
}

/// Why a frame could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("CAN identifier {0:#x} does not fit in 11 bits")]
    StandardIdOutOfRange(u32),
    #[error("CAN payload of {0} bytes exceeds the classic CAN maximum of 8")]
    PayloadTooLong(usize),
}

impl CanFrame {
    /// A data frame with an 11-bit identifier (every CANopen COB-ID used here is 11 bits).
    pub fn standard(cob_id: u16, data: &[u8]) -> Result<Self, FrameError> {
        let id = StandardId::new(cob_id).ok_or(FrameError::StandardIdOutOfRange(cob_id.into()))?;
        <Self as Frame>::new(id, data).ok_or(FrameError::PayloadTooLong(data.len()))
    }

    /// An eight-byte data frame on an identifier known to be 11-bit (higher bits are masked
    /// off, which cannot happen for the COB-IDs of a valid node id). SDO frames are built so.
    pub fn sdo(cob_id: u16, data: [u8; 8]) -> Self {
        CanFrame {
            id: Id::Standard(StandardId::new(cob_id & 0x7FF).unwrap_or(StandardId::ZERO)),
            data,
            dlc: 8,
            remote: false,
        }
    }

    /// The 11-bit identifier, or `None` for an extended frame (CANopen never uses those here).
    pub fn standard_id(&self) -> Option<u16> {
        match self.id {
            Id::Standard(id) => Some(id.as_raw()),
            Id::Extended(_) => None,
        }
    }

    /// The raw identifier, 11 or 29 bits.
    pub fn raw_id(&self) -> u32 {
        match self.id {
            Id::Standard(id) => id.as_raw().into(),
            Id::Extended(id) => id.as_raw(),
        }
    }
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        if data.len() > MAX_DATA_LEN {
            return None;
        }
        let mut bytes = [0u8; MAX_DATA_LEN];
        bytes[..data.len()].copy_from_slice(data);
        Some(CanFrame {
            id: id.into(),
            data: bytes,
            dlc: data.len() as u8,
            remote: false,
        })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        if dlc > MAX_DATA_LEN {
            return None;
        }
        Some(CanFrame {
            id: id.into(),
            data: [0; MAX_DATA_LEN],
            dlc: dlc as u8,
            remote: true,
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        self.dlc.into()
    }

    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..self.dlc.into()]
        }
    }
}

/// Converts any `embedded_can::Frame` (e.g. a SocketCAN frame) into ours.
pub fn from_embedded<F: Frame>(frame: &F) -> Option<CanFrame> {
    if frame.is_remote_frame() {
        CanFrame::new_remote(frame.id(), frame.dlc())
    } else {
        <CanFrame as Frame>::new(frame.id(), frame.data())
    }
}

impl fmt::Debug for CanFrame {
    // candump style ("181#3701A08601002C01") keeps test failures readable.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.id {
            Id::Standard(id) => write!(f, "{:03X}#", id.as_raw())?,
            Id::Extended(id) => write!(f, "{:08X}#", id.as_raw())?,
        }
        if self.remote {
            write!(f, "R{}", self.dlc)
        } else {
            for byte in self.data() {
                write!(f, "{byte:02X}")?;
            }
            Ok(())
        }
    }
}

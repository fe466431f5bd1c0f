//! SDO protocol frames (CiA 301 §7.2.4.3): the eight-byte requests a client sends on
//! 0x600 + node and the responses a server sends on 0x580 + node, for expedited and segmented
//! transfer in both directions, and the abort codes. Block transfer is not supported (a server
//! here aborts it with "command specifier not valid"; a client never starts it).
//!
//! Byte 0 is the command specifier: bits 7..5 the command (ccs/scs), then for initiate frames
//! `n` (bits 3..2: bytes of the 4-byte data field that hold no data, valid when e = s = 1),
//! `e` (bit 1: expedited) and `s` (bit 0: size indicated); for segment frames `t` (bit 4:
//! toggle), `n` (bits 3..1: bytes of the 7 that hold no data) and `c` (bit 0: last segment).
//! Bytes 1–2 are the index (little-endian), byte 3 the sub-index.

use alloc::vec::Vec;
use core::fmt;

/// Data bytes a segment carries.
pub const SEGMENT_DATA: usize = 7;
/// Data bytes an expedited transfer carries at most.
pub const EXPEDITED_DATA: usize = 4;

/// An SDO abort code (CiA 301 Table 22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoAbortCode(pub u32);

impl SdoAbortCode {
    pub const TOGGLE_NOT_ALTERNATED: Self = Self(0x0503_0000);
    pub const TIMED_OUT: Self = Self(0x0504_0000);
    pub const INVALID_COMMAND: Self = Self(0x0504_0001);
    pub const OUT_OF_MEMORY: Self = Self(0x0504_0005);
    pub const UNSUPPORTED_ACCESS: Self = Self(0x0601_0000);
    pub const WRITE_ONLY: Self = Self(0x0601_0001);
    pub const READ_ONLY: Self = Self(0x0601_0002);
    pub const NO_OBJECT: Self = Self(0x0602_0000);
    pub const NOT_MAPPABLE: Self = Self(0x0604_0041);
    pub const PDO_TOO_LONG: Self = Self(0x0604_0042);
    pub const PARAMETER_INCOMPATIBLE: Self = Self(0x0604_0043);
    pub const INTERNAL_INCOMPATIBLE: Self = Self(0x0604_0047);
    pub const HARDWARE_ERROR: Self = Self(0x0606_0000);
    pub const LENGTH_MISMATCH: Self = Self(0x0607_0010);
    pub const LENGTH_TOO_HIGH: Self = Self(0x0607_0012);
    pub const LENGTH_TOO_LOW: Self = Self(0x0607_0013);
    pub const NO_SUBINDEX: Self = Self(0x0609_0011);
    pub const INVALID_VALUE: Self = Self(0x0609_0030);
    pub const VALUE_TOO_HIGH: Self = Self(0x0609_0031);
    pub const VALUE_TOO_LOW: Self = Self(0x0609_0032);
    pub const MAX_BELOW_MIN: Self = Self(0x0609_0036);
    pub const RESOURCE_UNAVAILABLE: Self = Self(0x060A_0023);
    pub const GENERAL: Self = Self(0x0800_0000);
    pub const CANNOT_STORE: Self = Self(0x0800_0020);
    pub const LOCAL_CONTROL: Self = Self(0x0800_0021);
    pub const DEVICE_STATE: Self = Self(0x0800_0022);
    pub const NO_DICTIONARY: Self = Self(0x0800_0023);
    pub const NO_DATA: Self = Self(0x0800_0024);

    /// The CiA 301 meaning of the code.
    pub fn description(self) -> &'static str {
        match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write-only object",
            0x0601_0002 => "attempt to write a read-only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => "number and length of mapped objects would exceed PDO length",
            0x0604_0043 => "general parameter incompatibility",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "invalid value for parameter",
            0x0609_0031 => "value of parameter written too high",
            0x0609_0032 => "value of parameter written too low",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => "data cannot be transferred or stored because of local control",
            0x0800_0022 => {
                "data cannot be transferred or stored because of the present device state"
            }
            0x0800_0023 => "object dictionary dynamic generation failed or no dictionary present",
            0x0800_0024 => "no data available",
            _ => "unknown abort code",
        }
    }
}

impl fmt::Display for SdoAbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:#010x} ({})", self.0, self.description())
    }
}

/// How an initiate frame carries its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Initiate {
    /// Expedited: 1..=4 data bytes inside the initiate frame itself.
    Expedited(Vec<u8>),
    /// Segmented: the data follows in segments; the total size if indicated.
    Segmented { size: Option<u32> },
}

/// A frame from client to server (0x600 + node).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoRequest {
    InitiateDownload {
        index: u16,
        subindex: u8,
        initiate: Initiate,
    },
    DownloadSegment {
        toggle: bool,
        data: Vec<u8>,
        last: bool,
    },
    InitiateUpload {
        index: u16,
        subindex: u8,
    },
    UploadSegment {
        toggle: bool,
    },
    Abort {
        index: u16,
        subindex: u8,
        code: SdoAbortCode,
    },
}

/// A frame from server to client (0x580 + node).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoResponse {
    InitiateDownload {
        index: u16,
        subindex: u8,
    },
    DownloadSegment {
        toggle: bool,
    },
    InitiateUpload {
        index: u16,
        subindex: u8,
        initiate: Initiate,
    },
    UploadSegment {
        toggle: bool,
        data: Vec<u8>,
        last: bool,
    },
    Abort {
        index: u16,
        subindex: u8,
        code: SdoAbortCode,
    },
}

/// Why an SDO frame could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SdoFrameError {
    #[error("SDO frame has {0} bytes; CiA 301 SDO frames have 8")]
    WrongLength(usize),
    #[error("unknown SDO command specifier {0:#04x}")]
    UnknownCommand(u8),
    #[error("expedited SDO data of {0} bytes (must be 1..=4)")]
    ExpeditedLength(usize),
    #[error("SDO segment data of {0} bytes (must be 0..=7)")]
    SegmentLength(usize),
}

fn multiplexer(bytes: &mut [u8; 8], index: u16, subindex: u8) {
    let [lo, hi] = index.to_le_bytes();
    bytes[1] = lo;
    bytes[2] = hi;
    bytes[3] = subindex;
}

fn read_multiplexer(data: &[u8]) -> (u16, u8) {
    (u16::from_le_bytes([data[1], data[2]]), data[3])
}

/// Initiate frame body shared by download requests and upload responses.
fn encode_initiate(
    command: u8,
    index: u16,
    subindex: u8,
    initiate: &Initiate,
) -> Result<[u8; 8], SdoFrameError> {
    let mut bytes = [0u8; 8];
    multiplexer(&mut bytes, index, subindex);
    match initiate {
        Initiate::Expedited(data) => {
            if data.is_empty() || data.len() > EXPEDITED_DATA {
                return Err(SdoFrameError::ExpeditedLength(data.len()));
            }
            let n = (EXPEDITED_DATA - data.len()) as u8;
            bytes[0] = command << 5 | n << 2 | 0b11;
            bytes[4..4 + data.len()].copy_from_slice(data);
        }
        Initiate::Segmented { size } => {
            bytes[0] = command << 5 | u8::from(size.is_some());
            if let Some(size) = size {
                bytes[4..8].copy_from_slice(&size.to_le_bytes());
            }
        }
    }
    Ok(bytes)
}

fn decode_initiate(data: &[u8]) -> Initiate {
    let cs = data[0];
    let expedited = cs & 0b10 != 0;
    let size_indicated = cs & 0b01 != 0;
    if expedited {
        // Without a size the whole 4-byte field is data (CiA 301: "unspecified number of bytes").
        let len = if size_indicated {
            EXPEDITED_DATA - usize::from((cs >> 2) & 0b11)
        } else {
            EXPEDITED_DATA
        };
        Initiate::Expedited(data[4..4 + len].to_vec())
    } else if size_indicated {
        Initiate::Segmented {
            size: Some(u32::from_le_bytes([data[4], data[5], data[6], data[7]])),
        }
    } else {
        Initiate::Segmented { size: None }
    }
}

fn encode_segment(
    command: u8,
    toggle: bool,
    data: &[u8],
    last: bool,
) -> Result<[u8; 8], SdoFrameError> {
    if data.len() > SEGMENT_DATA {
        return Err(SdoFrameError::SegmentLength(data.len()));
    }
    let mut bytes = [0u8; 8];
    let n = (SEGMENT_DATA - data.len()) as u8;
    bytes[0] = command << 5 | u8::from(toggle) << 4 | n << 1 | u8::from(last);
    bytes[1..1 + data.len()].copy_from_slice(data);
    Ok(bytes)
}

fn decode_segment(data: &[u8]) -> (bool, Vec<u8>, bool) {
    let cs = data[0];
    let len = SEGMENT_DATA - usize::from((cs >> 1) & 0b111);
    (cs & 0x10 != 0, data[1..1 + len].to_vec(), cs & 0x01 != 0)
}

fn encode_abort(index: u16, subindex: u8, code: SdoAbortCode) -> [u8; 8] {
    let mut bytes = [0u8; 8];
    bytes[0] = 0x80;
    multiplexer(&mut bytes, index, subindex);
    bytes[4..8].copy_from_slice(&code.0.to_le_bytes());
    bytes
}

fn decode_abort(data: &[u8]) -> (u16, u8, SdoAbortCode) {
    let (index, subindex) = read_multiplexer(data);
    (
        index,
        subindex,
        SdoAbortCode(u32::from_le_bytes([data[4], data[5], data[6], data[7]])),
    )
}

fn check_len(data: &[u8]) -> Result<(), SdoFrameError> {
    if data.len() == 8 {
        Ok(())
    } else {
        Err(SdoFrameError::WrongLength(data.len()))
    }
}

impl SdoRequest {
    pub fn encode(&self) -> Result<[u8; 8], SdoFrameError> {
        match self {
            SdoRequest::InitiateDownload {
                index,
                subindex,
                initiate,
            } => encode_initiate(1, *index, *subindex, initiate),
            SdoRequest::DownloadSegment { toggle, data, last } => {
                encode_segment(0, *toggle, data, *last)
            }
            SdoRequest::InitiateUpload { index, subindex } => {
                let mut bytes = [0u8; 8];
                bytes[0] = 2 << 5;
                multiplexer(&mut bytes, *index, *subindex);
                Ok(bytes)
            }
            SdoRequest::UploadSegment { toggle } => {
                let mut bytes = [0u8; 8];
                bytes[0] = 3 << 5 | u8::from(*toggle) << 4;
                Ok(bytes)
            }
            SdoRequest::Abort {
                index,
                subindex,
                code,
            } => Ok(encode_abort(*index, *subindex, *code)),
        }
    }

    pub fn decode(data: &[u8]) -> Result<Self, SdoFrameError> {
        check_len(data)?;
        let (index, subindex) = read_multiplexer(data);
        Ok(match data[0] >> 5 {
            0 => {
                let (toggle, data, last) = decode_segment(data);
                SdoRequest::DownloadSegment { toggle, data, last }
            }
            1 => SdoRequest::InitiateDownload {
                index,
                subindex,
                initiate: decode_initiate(data),
            },
            2 => SdoRequest::InitiateUpload { index, subindex },
            3 => SdoRequest::UploadSegment {
                toggle: data[0] & 0x10 != 0,
            },
            4 => {
                let (index, subindex, code) = decode_abort(data);
                SdoRequest::Abort {
                    index,
                    subindex,
                    code,
                }
            }
            _ => return Err(SdoFrameError::UnknownCommand(data[0])),
        })
    }
}

impl SdoResponse {
    pub fn encode(&self) -> Result<[u8; 8], SdoFrameError> {
        match self {
            SdoResponse::InitiateDownload { index, subindex } => {
                let mut bytes = [0u8; 8];
                bytes[0] = 3 << 5;
                multiplexer(&mut bytes, *index, *subindex);
                Ok(bytes)
            }
            SdoResponse::DownloadSegment { toggle } => {
                let mut bytes = [0u8; 8];
                bytes[0] = 1 << 5 | u8::from(*toggle) << 4;
                Ok(bytes)
            }
            SdoResponse::InitiateUpload {
                index,
                subindex,
                initiate,
            } => encode_initiate(2, *index, *subindex, initiate),
            SdoResponse::UploadSegment { toggle, data, last } => {
                encode_segment(0, *toggle, data, *last)
            }
            SdoResponse::Abort {
                index,
                subindex,
                code,
            } => Ok(encode_abort(*index, *subindex, *code)),
        }
    }

    pub fn decode(data: &[u8]) -> Result<Self, SdoFrameError> {
        check_len(data)?;
        let (index, subindex) = read_multiplexer(data);
        Ok(match data[0] >> 5 {
            0 => {
                let (toggle, data, last) = decode_segment(data);
                SdoResponse::UploadSegment { toggle, data, last }
            }
            1 => SdoResponse::DownloadSegment {
                toggle: data[0] & 0x10 != 0,
            },
            2 => SdoResponse::InitiateUpload {
                index,
                subindex,
                initiate: decode_initiate(data),
            },
            3 => SdoResponse::InitiateDownload { index, subindex },
            4 => {
                let (index, subindex, code) = decode_abort(data);
                SdoResponse::Abort {
                    index,
                    subindex,
                    code,
                }
            }
            _ => return Err(SdoFrameError::UnknownCommand(data[0])),
        })
    }
}

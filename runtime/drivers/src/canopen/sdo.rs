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

use alloc::borrow::Cow;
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
    #[error("{0} bytes do not fit an SDO size field")]
    SizeField(usize),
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

/// How a value of `data`'s length is initiated, by client and server alike: expedited when it
/// fits the initiate frame (1..=4 bytes), segmented with its size otherwise (a zero-length value
/// too: an expedited frame cannot say "no bytes").
pub fn initiate_for(data: &[u8]) -> Result<Initiate, SdoFrameError> {
    if !data.is_empty() && data.len() <= EXPEDITED_DATA {
        return Ok(Initiate::Expedited(data.to_vec()));
    }
    let size = u32::try_from(data.len()).map_err(|_| SdoFrameError::SizeField(data.len()))?;
    Ok(Initiate::Segmented { size: Some(size) })
}

/// The segment of a segmented value that starts at byte `sent`, and whether it is the last: at
/// most [`SEGMENT_DATA`] bytes each, a zero-length value one empty last segment.
pub fn segment_at(data: &[u8], sent: usize) -> (&[u8], bool) {
    let end = sent.saturating_add(SEGMENT_DATA).min(data.len());
    (&data[sent.min(end)..end], end == data.len())
}

/// The five layouts of an SDO frame. Requests and responses use all five and differ only in
/// the command specifier that names each ([`Commands`]), so one encoder and one decoder serve
/// both directions.
enum Layout<'a> {
    /// Segment data, its toggle and whether it is the last (command 0 both ways).
    Segment {
        toggle: bool,
        data: Cow<'a, [u8]>,
        last: bool,
    },
    /// An initiate with its expedited data or its size: download request, upload response.
    Initiate {
        index: u16,
        subindex: u8,
        initiate: Cow<'a, Initiate>,
    },
    /// The multiplexer alone: upload request, download confirmation.
    Multiplexer { index: u16, subindex: u8 },
    /// The toggle alone: upload-segment request, download-segment confirmation.
    Toggle { toggle: bool },
    /// An abort (command 4 both ways).
    Abort {
        index: u16,
        subindex: u8,
        code: SdoAbortCode,
    },
}

/// The command (byte 0, bits 7..5) of a segment and of an abort, in both directions.
const SEGMENT_COMMAND: u8 = 0;
const ABORT_COMMAND: u8 = 4;

/// The commands of the layouts whose command depends on the direction.
struct Commands {
    initiate: u8,
    multiplexer: u8,
    toggle: u8,
}

/// Client to server: initiate download 1, initiate upload 2, upload segment 3.
const REQUEST: Commands = Commands {
    initiate: 1,
    multiplexer: 2,
    toggle: 3,
};

/// Server to client: initiate upload 2, initiate download 3, download segment 1.
const RESPONSE: Commands = Commands {
    initiate: 2,
    multiplexer: 3,
    toggle: 1,
};

impl Layout<'_> {
    fn encode(&self, commands: &Commands) -> Result<[u8; 8], SdoFrameError> {
        let mut bytes = [0u8; 8];
        match self {
            Layout::Segment { toggle, data, last } => {
                if data.len() > SEGMENT_DATA {
                    return Err(SdoFrameError::SegmentLength(data.len()));
                }
                let n = (SEGMENT_DATA - data.len()) as u8;
                bytes[0] = SEGMENT_COMMAND << 5 | u8::from(*toggle) << 4 | n << 1 | u8::from(*last);
                bytes[1..1 + data.len()].copy_from_slice(data);
            }
            Layout::Initiate {
                index,
                subindex,
                initiate,
            } => {
                multiplexer(&mut bytes, *index, *subindex);
                bytes[0] = commands.initiate << 5;
                match &**initiate {
                    Initiate::Expedited(data) => {
                        if data.is_empty() || data.len() > EXPEDITED_DATA {
                            return Err(SdoFrameError::ExpeditedLength(data.len()));
                        }
                        let n = (EXPEDITED_DATA - data.len()) as u8;
                        bytes[0] |= n << 2 | 0b11;
                        bytes[4..4 + data.len()].copy_from_slice(data);
                    }
                    Initiate::Segmented { size } => {
                        bytes[0] |= u8::from(size.is_some());
                        if let Some(size) = size {
                            bytes[4..8].copy_from_slice(&size.to_le_bytes());
                        }
                    }
                }
            }
            Layout::Multiplexer { index, subindex } => {
                bytes[0] = commands.multiplexer << 5;
                multiplexer(&mut bytes, *index, *subindex);
            }
            Layout::Toggle { toggle } => bytes[0] = commands.toggle << 5 | u8::from(*toggle) << 4,
            Layout::Abort {
                index,
                subindex,
                code,
            } => {
                bytes[0] = ABORT_COMMAND << 5;
                multiplexer(&mut bytes, *index, *subindex);
                bytes[4..8].copy_from_slice(&code.0.to_le_bytes());
            }
        }
        Ok(bytes)
    }

    fn decode(data: &[u8], commands: &Commands) -> Result<Layout<'static>, SdoFrameError> {
        if data.len() != 8 {
            return Err(SdoFrameError::WrongLength(data.len()));
        }
        let cs = data[0];
        let (index, subindex) = read_multiplexer(data);
        let last_four = u32::from_le_bytes([data[4], data[5], data[6], data[7]]);
        let toggle = cs & 0x10 != 0;
        Ok(match cs >> 5 {
            SEGMENT_COMMAND => {
                let len = SEGMENT_DATA - usize::from((cs >> 1) & 0b111);
                Layout::Segment {
                    toggle,
                    data: Cow::Owned(data[1..1 + len].to_vec()),
                    last: cs & 0x01 != 0,
                }
            }
            ABORT_COMMAND => Layout::Abort {
                index,
                subindex,
                code: SdoAbortCode(last_four),
            },
            c if c == commands.initiate => {
                let (expedited, size_indicated) = (cs & 0b10 != 0, cs & 0b01 != 0);
                let initiate = if expedited {
                    // Without a size the whole 4-byte field is data (CiA 301: "unspecified
                    // number of bytes").
                    let len = if size_indicated {
                        EXPEDITED_DATA - usize::from((cs >> 2) & 0b11)
                    } else {
                        EXPEDITED_DATA
                    };
                    Initiate::Expedited(data[4..4 + len].to_vec())
                } else {
                    Initiate::Segmented {
                        size: size_indicated.then_some(last_four),
                    }
                };
                Layout::Initiate {
                    index,
                    subindex,
                    initiate: Cow::Owned(initiate),
                }
            }
            c if c == commands.multiplexer => Layout::Multiplexer { index, subindex },
            c if c == commands.toggle => Layout::Toggle { toggle },
            _ => return Err(SdoFrameError::UnknownCommand(cs)),
        })
    }
}

/// `encode` and `decode` of one direction's frame type through [`Layout`], given which of its
/// variants has which layout.
macro_rules! frame_codec {
    ($frame:ident, $commands:ident, segment: $segment:ident, initiate: $initiate:ident,
     multiplexer: $multiplexer:ident, toggle: $toggle:ident) => {
        impl $frame {
            /// The frame's eight bytes; data too long (or, expedited, empty) for its layout is
            /// an error.
            pub fn encode(&self) -> Result<[u8; 8], SdoFrameError> {
                let layout = match self {
                    $frame::$segment { toggle, data, last } => Layout::Segment {
                        toggle: *toggle,
                        data: Cow::Borrowed(data),
                        last: *last,
                    },
                    $frame::$initiate {
                        index,
                        subindex,
                        initiate,
                    } => Layout::Initiate {
                        index: *index,
                        subindex: *subindex,
                        initiate: Cow::Borrowed(initiate),
                    },
                    $frame::$multiplexer { index, subindex } => Layout::Multiplexer {
                        index: *index,
                        subindex: *subindex,
                    },
                    $frame::$toggle { toggle } => Layout::Toggle { toggle: *toggle },
                    $frame::Abort {
                        index,
                        subindex,
                        code,
                    } => Layout::Abort {
                        index: *index,
                        subindex: *subindex,
                        code: *code,
                    },
                };
                layout.encode(&$commands)
            }

            /// The frame in eight bytes; another length or an unknown command is an error.
            pub fn decode(data: &[u8]) -> Result<Self, SdoFrameError> {
                Ok(match Layout::decode(data, &$commands)? {
                    Layout::Segment { toggle, data, last } => $frame::$segment {
                        toggle,
                        data: data.into_owned(),
                        last,
                    },
                    Layout::Initiate {
                        index,
                        subindex,
                        initiate,
                    } => $frame::$initiate {
                        index,
                        subindex,
                        initiate: initiate.into_owned(),
                    },
                    Layout::Multiplexer { index, subindex } => {
                        $frame::$multiplexer { index, subindex }
                    }
                    Layout::Toggle { toggle } => $frame::$toggle { toggle },
                    Layout::Abort {
                        index,
                        subindex,
                        code,
                    } => $frame::Abort {
                        index,
                        subindex,
                        code,
                    },
                })
            }
        }
    };
}

frame_codec!(SdoRequest, REQUEST, segment: DownloadSegment, initiate: InitiateDownload,
    multiplexer: InitiateUpload, toggle: UploadSegment);
frame_codec!(SdoResponse, RESPONSE, segment: UploadSegment, initiate: InitiateUpload,
    multiplexer: InitiateDownload, toggle: DownloadSegment);

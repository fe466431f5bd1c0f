//! PDO configuration and payload layout (CiA 301 §7.2.2, objects 0x1400/0x1600 for receive
//! PDOs, 0x1800/0x1A00 for transmit PDOs). A mapping lists the objects a PDO carries, packed
//! little-endian back to back; a mapping entry is `index << 16 | subindex << 8 | length in bits`.
//! The COB-ID entry (sub 1 of the communication parameter) has bit 31 set while the PDO is not
//! valid and, for transmit PDOs, bit 30 set when remote requests are not allowed.
//!
//! `PdoConfig::sdo_writes` yields the CiA 301 reconfiguration sequence: invalidate the PDO,
//! set the transmission type, clear the mapping count, write the entries, set the count,
//! validate the PDO with its COB-ID.

use super::cob::{self, NodeId, PdoNumber};
use alloc::vec;
use alloc::vec::Vec;

/// One object carried by a PDO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MappedObject {
    pub index: u16,
    pub subindex: u8,
    /// Length in bits (8, 16 or 32 for the objects used here).
    pub bits: u8,
}

impl MappedObject {
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        MappedObject {
            index,
            subindex,
            bits,
        }
    }
    /// The 0x1600/0x1A00 sub-entry value.
    pub fn entry(&self) -> u32 {
        u32::from(self.index) << 16 | u32::from(self.subindex) << 8 | u32::from(self.bits)
    }
    pub fn from_entry(entry: u32) -> Self {
        MappedObject {
            index: (entry >> 16) as u16,
            subindex: (entry >> 8) as u8,
            bits: entry as u8,
        }
    }
}

/// Why a mapping is not acceptable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PdoError {
    #[error(
        "mapped object {index:#06x}:{subindex:02x} has {bits} bits; only whole bytes are supported"
    )]
    NotByteAligned { index: u16, subindex: u8, bits: u8 },
    #[error("mapping of {0} bits exceeds the 64 bits of a CAN frame")]
    TooLong(u32),
    #[error("PDO payload has {got} bytes where the mapping needs {expected}")]
    PayloadLength { expected: usize, got: usize },
    #[error("transmission type {0} is not synchronous (1..=240) or event driven (0xFE/0xFF)")]
    TransmissionType(u8),
}

/// The ordered list of objects a PDO carries.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PdoMapping {
    objects: Vec<MappedObject>,
}

impl PdoMapping {
    pub fn new(objects: Vec<MappedObject>) -> Result<Self, PdoError> {
        let mut total = 0u32;
        for o in &objects {
            if o.bits == 0 || !o.bits.is_multiple_of(8) {
                return Err(PdoError::NotByteAligned {
                    index: o.index,
                    subindex: o.subindex,
                    bits: o.bits,
                });
            }
            total += u32::from(o.bits);
        }
        if total > 64 {
            return Err(PdoError::TooLong(total));
        }
        Ok(PdoMapping { objects })
    }

    pub fn objects(&self) -> &[MappedObject] {
        &self.objects
    }

    /// Payload length in bytes.
    pub fn byte_len(&self) -> usize {
        self.objects.iter().map(|o| usize::from(o.bits / 8)).sum()
    }

    /// Byte offset and length of an object in the payload.
    pub fn locate(&self, index: u16, subindex: u8) -> Option<(usize, usize)> {
        let mut offset = 0;
        for o in &self.objects {
            let len = usize::from(o.bits / 8);
            if (o.index, o.subindex) == (index, subindex) {
                return Some((offset, len));
            }
            offset += len;
        }
        None
    }

    /// Packs each object's little-endian bytes (from `value_of`) into a payload; the closure
    /// returns the object's bytes, which are truncated or zero-padded to the mapped length.
    pub fn pack(&self, mut value_of: impl FnMut(&MappedObject) -> Vec<u8>) -> Vec<u8> {
        let mut payload = Vec::with_capacity(self.byte_len());
        for o in &self.objects {
            let len = usize::from(o.bits / 8);
            let mut bytes = value_of(o);
            bytes.resize(len, 0);
            payload.extend_from_slice(&bytes);
        }
        payload
    }

    /// Splits a payload into the mapped objects' bytes.
    pub fn unpack<'a>(&self, payload: &'a [u8]) -> Result<Vec<(MappedObject, &'a [u8])>, PdoError> {
        if payload.len() != self.byte_len() {
            return Err(PdoError::PayloadLength {
                expected: self.byte_len(),
                got: payload.len(),
            });
        }
        let mut out = Vec::with_capacity(self.objects.len());
        let mut offset = 0;
        for o in &self.objects {
            let len = usize::from(o.bits / 8);
            out.push((*o, &payload[offset..offset + len]));
            offset += len;
        }
        Ok(out)
    }
}

/// Which way a PDO goes, seen from the node that owns the dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoDirection {
    /// RPDO: the node receives it (host → drive set-points).
    Receive,
    /// TPDO: the node transmits it (drive → host actual values).
    Transmit,
}

/// PDO transmission type (sub 2 of the communication parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransmissionType {
    /// Every n-th SYNC, n in 1..=240: RPDO data take effect, TPDO data are sampled, on SYNC.
    Synchronous(u8),
    /// 0xFE / 0xFF: on events (not used by the drivers here).
    EventDriven(u8),
}

impl TransmissionType {
    pub fn from_code(code: u8) -> Result<Self, PdoError> {
        match code {
            1..=240 => Ok(TransmissionType::Synchronous(code)),
            0xFE | 0xFF => Ok(TransmissionType::EventDriven(code)),
            _ => Err(PdoError::TransmissionType(code)),
        }
    }
    pub fn code(self) -> u8 {
        match self {
            TransmissionType::Synchronous(n) | TransmissionType::EventDriven(n) => n,
        }
    }
}

/// Bit 31 of a PDO COB-ID entry: the PDO does not exist / is not valid.
pub const COB_ID_INVALID: u32 = 1 << 31;
/// Bit 30 of a TPDO COB-ID entry: no remote request allowed.
pub const COB_ID_NO_RTR: u32 = 1 << 30;

/// Everything that defines one PDO.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoConfig {
    pub direction: PdoDirection,
    pub number: PdoNumber,
    pub cob_id: u16,
    pub transmission: TransmissionType,
    pub mapping: PdoMapping,
}

impl PdoConfig {
    /// A synchronous PDO (every SYNC) on the predefined COB-ID of `node`.
    pub fn synchronous(
        direction: PdoDirection,
        number: PdoNumber,
        node: NodeId,
        mapping: PdoMapping,
    ) -> Self {
        let cob_id = match direction {
            PdoDirection::Receive => cob::rpdo(node, number),
            PdoDirection::Transmit => cob::tpdo(node, number),
        };
        PdoConfig {
            direction,
            number,
            cob_id,
            transmission: TransmissionType::Synchronous(1),
            mapping,
        }
    }

    /// 0x1400 + n (RPDO) or 0x1800 + n (TPDO).
    pub fn communication_index(&self) -> u16 {
        communication_index(self.direction, self.number)
    }

    /// 0x1600 + n (RPDO) or 0x1A00 + n (TPDO).
    pub fn mapping_index(&self) -> u16 {
        mapping_index(self.direction, self.number)
    }

    /// The COB-ID entry value, valid or not.
    pub fn cob_id_entry(&self, valid: bool) -> u32 {
        let mut entry = u32::from(self.cob_id);
        if self.direction == PdoDirection::Transmit {
            entry |= COB_ID_NO_RTR;
        }
        if !valid {
            entry |= COB_ID_INVALID;
        }
        entry
    }

    /// The SDO writes that install this PDO, in the CiA 301 order.
    pub fn sdo_writes(&self) -> Vec<SdoWrite> {
        let comm = self.communication_index();
        let map = self.mapping_index();
        let mut writes = vec![
            SdoWrite::u32(comm, 1, self.cob_id_entry(false)),
            SdoWrite::u8(comm, 2, self.transmission.code()),
            SdoWrite::u8(map, 0, 0),
        ];
        for (i, o) in self.mapping.objects().iter().enumerate() {
            writes.push(SdoWrite::u32(map, i as u8 + 1, o.entry()));
        }
        writes.push(SdoWrite::u8(map, 0, self.mapping.objects().len() as u8));
        writes.push(SdoWrite::u32(comm, 1, self.cob_id_entry(true)));
        writes
    }
}

pub fn communication_index(direction: PdoDirection, number: PdoNumber) -> u16 {
    match direction {
        PdoDirection::Receive => 0x1400 + number.offset(),
        PdoDirection::Transmit => 0x1800 + number.offset(),
    }
}

pub fn mapping_index(direction: PdoDirection, number: PdoNumber) -> u16 {
    match direction {
        PdoDirection::Receive => 0x1600 + number.offset(),
        PdoDirection::Transmit => 0x1A00 + number.offset(),
    }
}

/// The SDO write that switches a PDO off (COB-ID with bit 31), keeping its predefined COB-ID.
pub fn disable_write(direction: PdoDirection, number: PdoNumber, node: NodeId) -> SdoWrite {
    let cob_id = match direction {
        PdoDirection::Receive => u32::from(cob::rpdo(node, number)),
        PdoDirection::Transmit => u32::from(cob::tpdo(node, number)) | COB_ID_NO_RTR,
    };
    SdoWrite::u32(
        communication_index(direction, number),
        1,
        cob_id | COB_ID_INVALID,
    )
}

/// One object write: index, sub-index and little-endian value bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SdoWrite {
    pub index: u16,
    pub subindex: u8,
    pub data: Vec<u8>,
}

impl SdoWrite {
    pub fn u8(index: u16, subindex: u8, value: u8) -> Self {
        SdoWrite {
            index,
            subindex,
            data: vec![value],
        }
    }
    pub fn u16(index: u16, subindex: u8, value: u16) -> Self {
        SdoWrite {
            index,
            subindex,
            data: value.to_le_bytes().to_vec(),
        }
    }
    pub fn u32(index: u16, subindex: u8, value: u32) -> Self {
        SdoWrite {
            index,
            subindex,
            data: value.to_le_bytes().to_vec(),
        }
    }
    pub fn i8(index: u16, subindex: u8, value: i8) -> Self {
        SdoWrite {
            index,
            subindex,
            data: value.to_le_bytes().to_vec(),
        }
    }
    pub fn i32(index: u16, subindex: u8, value: i32) -> Self {
        SdoWrite {
            index,
            subindex,
            data: value.to_le_bytes().to_vec(),
        }
    }
}

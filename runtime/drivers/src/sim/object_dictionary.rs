//! The object dictionary of a simulated CANopen node: typed storage per (index, sub-index)
//! with access rights and sizes, answering with the CiA 301 abort code an SDO server must give
//! for an unknown object or sub-index, a wrong access or a wrong length. Meaning (what a write
//! does to the device) lives in the node, not here.

use crate::canopen::SdoAbortCode;
use std::collections::BTreeMap;

/// Access rights of an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    ReadWrite,
    WriteOnly,
}

/// An entry's size rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// Exactly this many bytes (the basic types).
    Fixed(usize),
    /// Up to this many bytes (VISIBLE_STRING, DOMAIN).
    Variable(usize),
}

/// One object dictionary entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub access: Access,
    pub size: Size,
    /// Can be mapped into a PDO.
    pub mappable: bool,
    pub data: Vec<u8>,
}

impl Entry {
    pub fn fixed(access: Access, data: Vec<u8>) -> Self {
        Entry {
            access,
            size: Size::Fixed(data.len()),
            mappable: false,
            data,
        }
    }
    pub fn mappable(mut self) -> Self {
        self.mappable = true;
        self
    }
    pub fn variable(access: Access, max: usize, data: Vec<u8>) -> Self {
        Entry {
            access,
            size: Size::Variable(max),
            mappable: false,
            data,
        }
    }
}

/// The dictionary itself.
#[derive(Debug, Clone, Default)]
pub struct ObjectDictionary {
    entries: BTreeMap<(u16, u8), Entry>,
}

impl ObjectDictionary {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn insert(&mut self, index: u16, subindex: u8, entry: Entry) {
        self.entries.insert((index, subindex), entry);
    }

    pub fn entry(&self, index: u16, subindex: u8) -> Result<&Entry, SdoAbortCode> {
        match self.entries.get(&(index, subindex)) {
            Some(entry) => Ok(entry),
            None if self
                .entries
                .range((index, 0)..=(index, 0xFF))
                .next()
                .is_some() =>
            {
                Err(SdoAbortCode::NO_SUBINDEX)
            }
            None => Err(SdoAbortCode::NO_OBJECT),
        }
    }

    /// An SDO read: access and existence checked.
    pub fn read(&self, index: u16, subindex: u8) -> Result<Vec<u8>, SdoAbortCode> {
        let entry = self.entry(index, subindex)?;
        if entry.access == Access::WriteOnly {
            return Err(SdoAbortCode::WRITE_ONLY);
        }
        Ok(entry.data.clone())
    }

    /// Whether an SDO write of `len` bytes (`None`: not known yet) would be accepted by the
    /// storage rules.
    pub fn check_write(
        &self,
        index: u16,
        subindex: u8,
        len: Option<usize>,
    ) -> Result<(), SdoAbortCode> {
        let entry = self.entry(index, subindex)?;
        if entry.access == Access::ReadOnly {
            return Err(SdoAbortCode::READ_ONLY);
        }
        if let Some(len) = len {
            match entry.size {
                Size::Fixed(n) if len > n => return Err(SdoAbortCode::LENGTH_TOO_HIGH),
                Size::Fixed(n) if len < n => return Err(SdoAbortCode::LENGTH_TOO_LOW),
                Size::Variable(max) if len > max => return Err(SdoAbortCode::LENGTH_TOO_HIGH),
                _ => {}
            }
        }
        Ok(())
    }

    /// An SDO write: access, existence and length checked, then stored.
    pub fn write(&mut self, index: u16, subindex: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        self.check_write(index, subindex, Some(data.len()))?;
        self.set(index, subindex, data);
        Ok(())
    }

    /// Stores a value without access checks (the device updating its own objects). Ignored for
    /// an entry that does not exist.
    pub fn set(&mut self, index: u16, subindex: u8, data: &[u8]) {
        if let Some(entry) = self.entries.get_mut(&(index, subindex)) {
            entry.data.clear();
            entry.data.extend_from_slice(data);
        }
    }

    /// The stored bytes, without access checks.
    pub fn get(&self, index: u16, subindex: u8) -> Option<&[u8]> {
        self.entries
            .get(&(index, subindex))
            .map(|e| e.data.as_slice())
    }

    fn get_array<const N: usize>(&self, index: u16, subindex: u8) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(data) = self.get(index, subindex) {
            let n = data.len().min(N);
            out[..n].copy_from_slice(&data[..n]);
        }
        out
    }

    pub fn u8(&self, index: u16, subindex: u8) -> u8 {
        self.get_array::<1>(index, subindex)[0]
    }
    pub fn i8(&self, index: u16, subindex: u8) -> i8 {
        self.u8(index, subindex) as i8
    }
    pub fn u16(&self, index: u16, subindex: u8) -> u16 {
        u16::from_le_bytes(self.get_array(index, subindex))
    }
    pub fn i16(&self, index: u16, subindex: u8) -> i16 {
        i16::from_le_bytes(self.get_array(index, subindex))
    }
    pub fn u32(&self, index: u16, subindex: u8) -> u32 {
        u32::from_le_bytes(self.get_array(index, subindex))
    }
    pub fn i32(&self, index: u16, subindex: u8) -> i32 {
        i32::from_le_bytes(self.get_array(index, subindex))
    }
}

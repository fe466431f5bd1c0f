//! Node identifiers and the CiA 301 predefined connection set: which 11-bit COB-ID carries
//! which service for which node (NMT 0x000, SYNC 0x080, EMCY 0x080+n, TPDO1..4 0x180/0x280/
//! 0x380/0x480+n, RPDO1..4 0x200/0x300/0x400/0x500+n, SDO 0x580+n / 0x600+n, heartbeat 0x700+n).

use core::fmt;

/// A CANopen node id, 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("CANopen node id {0} is outside 1..=127")]
pub struct InvalidNodeId(pub u8);

impl NodeId {
    pub fn new(id: u8) -> Result<Self, InvalidNodeId> {
        if (1..=127).contains(&id) {
            Ok(NodeId(id))
        } else {
            Err(InvalidNodeId(id))
        }
    }
    pub fn raw(self) -> u8 {
        self.0
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "node {}", self.0)
    }
}

pub const NMT: u16 = 0x000;
pub const SYNC: u16 = 0x080;
const EMCY_BASE: u16 = 0x080;
const TPDO_BASE: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
const RPDO_BASE: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
const SDO_TX_BASE: u16 = 0x580;
const SDO_RX_BASE: u16 = 0x600;
const HEARTBEAT_BASE: u16 = 0x700;

/// A PDO number, 1..=4 (the predefined connection set has four of each direction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PdoNumber(u8);

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("PDO number {0} is outside 1..=4")]
pub struct InvalidPdoNumber(pub u8);

impl PdoNumber {
    pub fn new(n: u8) -> Result<Self, InvalidPdoNumber> {
        if (1..=4).contains(&n) {
            Ok(PdoNumber(n))
        } else {
            Err(InvalidPdoNumber(n))
        }
    }
    pub const FIRST: PdoNumber = PdoNumber(1);
    pub const SECOND: PdoNumber = PdoNumber(2);
    pub const THIRD: PdoNumber = PdoNumber(3);
    pub const FOURTH: PdoNumber = PdoNumber(4);
    pub const ALL: [PdoNumber; 4] = [PdoNumber(1), PdoNumber(2), PdoNumber(3), PdoNumber(4)];

    /// Zero-based offset, as used in object indices (0x1400 + offset, ...).
    pub fn offset(self) -> u16 {
        u16::from(self.0 - 1)
    }
}

pub fn emcy(node: NodeId) -> u16 {
    EMCY_BASE + u16::from(node.0)
}
/// Default COB-ID of a node's transmit PDO (node → host).
pub fn tpdo(node: NodeId, pdo: PdoNumber) -> u16 {
    TPDO_BASE[usize::from(pdo.0 - 1)] + u16::from(node.0)
}
/// Default COB-ID of a node's receive PDO (host → node).
pub fn rpdo(node: NodeId, pdo: PdoNumber) -> u16 {
    RPDO_BASE[usize::from(pdo.0 - 1)] + u16::from(node.0)
}
/// SDO server → client (the node's responses).
pub fn sdo_tx(node: NodeId) -> u16 {
    SDO_TX_BASE + u16::from(node.0)
}
/// SDO client → server (requests to the node).
pub fn sdo_rx(node: NodeId) -> u16 {
    SDO_RX_BASE + u16::from(node.0)
}
pub fn heartbeat(node: NodeId) -> u16 {
    HEARTBEAT_BASE + u16::from(node.0)
}

/// The service and node a received COB-ID stands for, in the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    Nmt,
    Sync,
    Emergency(NodeId),
    Tpdo(PdoNumber, NodeId),
    Rpdo(PdoNumber, NodeId),
    SdoTx(NodeId),
    SdoRx(NodeId),
    Heartbeat(NodeId),
    Unknown(u16),
}

/// Classifies an 11-bit COB-ID by the predefined connection set.
pub fn classify(cob_id: u16) -> Service {
    let function = cob_id & 0x780;
    let node = NodeId::new((cob_id & 0x7F) as u8);
    match (function, node) {
        (0x000, _) if cob_id == NMT => Service::Nmt,
        (0x080, _) if cob_id == SYNC => Service::Sync,
        (0x080, Ok(n)) => Service::Emergency(n),
        (0x180, Ok(n)) => Service::Tpdo(PdoNumber(1), n),
        (0x280, Ok(n)) => Service::Tpdo(PdoNumber(2), n),
        (0x380, Ok(n)) => Service::Tpdo(PdoNumber(3), n),
        (0x480, Ok(n)) => Service::Tpdo(PdoNumber(4), n),
        (0x200, Ok(n)) => Service::Rpdo(PdoNumber(1), n),
        (0x300, Ok(n)) => Service::Rpdo(PdoNumber(2), n),
        (0x400, Ok(n)) => Service::Rpdo(PdoNumber(3), n),
        (0x500, Ok(n)) => Service::Rpdo(PdoNumber(4), n),
        (0x580, Ok(n)) => Service::SdoTx(n),
        (0x600, Ok(n)) => Service::SdoRx(n),
        (0x700, Ok(n)) => Service::Heartbeat(n),
        _ => Service::Unknown(cob_id),
    }
}

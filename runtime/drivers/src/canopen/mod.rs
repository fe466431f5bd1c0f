//! CANopen CiA 301, the parts a host driving servo drives needs: node and COB-ID arithmetic,
//! NMT, SDO (frames and a client), PDO mapping and payloads, SYNC, heartbeat and EMCY. Written
//! here rather than taken from a crate: the subset is small, it must be byte-exact against the
//! specification in tests, and it runs unchanged over the in-memory bus and SocketCAN.

pub mod cob;
pub mod emcy;
pub mod heartbeat;
pub mod master;
pub mod nmt;
pub mod pdo;
pub mod sdo;
pub mod sdo_client;
pub mod sync;

pub use cob::{NodeId, PdoNumber};
pub use emcy::Emergency;
pub use master::BusMaster;
pub use nmt::{NmtCommand, NmtState, NmtTarget};
pub use sdo::SdoAbortCode;
pub use sdo_client::{SdoClient, SdoError};

//! CAN transport: the frame type, the bus trait the protocol layers use, the in-memory bus for
//! simulation, and (behind the `linux-can` feature) the SocketCAN backend for hardware.

pub mod bus;
pub mod frame;
pub mod memory;
#[cfg(feature = "linux-can")]
pub mod socketcan;

pub use bus::{BusError, CanBus};
pub use frame::{CanFrame, FrameError};
pub use memory::{BusPort, FrameFilter, MemoryBus, SimulatedNode, TraceEntry};
#[cfg(feature = "linux-can")]
pub use socketcan::SocketCanBus;

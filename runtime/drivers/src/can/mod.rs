//! CAN transport: the frame type, the bus trait the protocol layers use and the in-memory bus
//! for simulation (`std`); the SocketCAN backend for hardware is [`crate::linux`]'s.

pub mod bus;
pub mod frame;
#[cfg(feature = "std")]
pub mod memory;

#[cfg(feature = "linux")]
pub use crate::linux::SocketCanBus;
pub use bus::{BusError, CanBus};
pub use frame::{CanFrame, FrameError};
#[cfg(feature = "std")]
pub use memory::{BusPort, FrameFilter, MemoryBus, SimulatedNode, TraceEntry};

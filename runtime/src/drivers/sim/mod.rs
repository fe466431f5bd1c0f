//! Simulated devices for tests and for the simulator backend: an EPOS4 node on the in-memory
//! CAN bus and a BNO055 on a simulated I²C bus, both with fault injection.

pub mod bno055;
pub mod epos4;
pub mod object_dictionary;
pub mod rng;
pub mod sdo_server;

pub use bno055::{ImuFault, NoDelay, SimBno055};
pub use epos4::{MotorModel, SimEpos4, SimEpos4Config, SimEpos4Handle, SimStats};

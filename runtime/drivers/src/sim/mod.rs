//! Simulated devices, all of them, for tests, the co-simulation and the simulator backend:
//! - at the protocol level, answering the real drivers: an EPOS4 node ([`epos4`]) and a CiA 406
//!   encoder node ([`spring_encoder`]) on the in-memory CAN bus, BNO055s ([`bno055`]) on a
//!   simulated I²C bus ([`i2c`]), with the object dictionary and SDO server they share;
//! - at the level of the driver traits, fed by the simulator's plant ([`plant_devices`]): the
//!   drives, spring encoders and IMUs with quantisation, latency, noise and the lies they can tell.
//!
//! Every one has fault injection, and one random generator ([`rng`]) for their noise.

pub mod bno055;
pub mod epos4;
pub mod i2c;
pub mod object_dictionary;
pub mod plant_devices;
pub mod rng;
pub mod sdo_server;
pub mod spring_encoder;

pub use bno055::{ImuFault, NoDelay, SimBno055};
pub use epos4::{MotorModel, SimEpos4, SimEpos4Config, SimEpos4Handle, SimStats};
pub use i2c::SimI2cBus;
pub use spring_encoder::{SimSpringEncoder, SimSpringEncoderHandle};

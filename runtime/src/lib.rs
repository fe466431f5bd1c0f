//! The knee-rehab runtime: links the generated model to drivers, control and safety.

pub mod bench;
pub mod capacity;
pub mod control;
/// The device drivers and simulated devices, a crate of their own (`runtime/drivers`).
pub use drivers;
pub mod figures;
pub mod hardware;
pub mod identify;
pub mod knee_joint;
pub mod model;
pub mod patient;
pub mod plan;
pub mod plots;
pub mod reference;
pub mod report;
pub mod routine;
pub mod safety;
pub mod sea;
pub mod session;
pub mod setup;
pub mod sim;
pub mod store;

//! The knee-rehab runtime: links the generated model to drivers, control and safety.

pub mod drivers;
pub mod patient;
pub mod plots;
pub mod routine;
pub mod sea;

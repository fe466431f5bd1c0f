//! The controller's hardware path: the real protocol drivers (the `drivers` crate) assembled
//! into the controller's [`DeviceIo`](crate::control::io::DeviceIo) ([`backend`]), the glue that turns absolute IMU angles into Q3/Q4 ([`links`]), a
//! lock-step co-simulation of the plant with simulated devices speaking the real protocols
//! ([`cosim`]), the bus and device check of `knee-rehab run --dry-run` ([`dry_run`]) and the
//! entry points of `knee-rehab run` ([`run`]).

pub mod backend;
pub mod cosim;
pub mod dry_run;
pub mod links;
pub mod run;

pub use backend::{HardwareBackend, HardwareConfig, HardwareError, QuickStopRecord, drive_limits};

//! CiA 402, the drive profile: object indices, the power state machine, unit conversions and
//! the EPOS4 driver in cyclic synchronous torque mode.

pub mod epos4;
pub mod objects;
pub mod state;
pub mod units;

pub use epos4::{DriveError, DriveInfo, Epos4Config, Epos4Drive, JointLimits, NodeFailure};
pub use state::{Command, DriveState, Statusword};
pub use units::{DriveUnits, Polarity, UnitError};

//! IMUs: the BNO055 over I²C, quaternion maths, the link angle about the mechanism's plane
//! normal from two orientations with zero calibration, and the link-angle sensor built on them.

pub mod bno055;
pub mod link_angle;
pub mod quaternion;
pub mod sensor;

pub use bno055::{Bno055Address, Bno055Imu, FixedReference, ImuError, QuaternionSource};
pub use link_angle::{AngleMethod, LinkAngleError, LinkAngleEstimator};
pub use quaternion::Quaternion;
pub use sensor::{ImuLinkSensor, LinkSensorError};

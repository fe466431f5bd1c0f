//! Hardware drivers of the knee-rehab device and their simulated counterparts.
//!
//! - [`hal`]: the traits the controller uses for simulator and hardware alike
//!   ([`hal::Actuator`], [`hal::LinkAngleSensor`]).
//! - [`can`]: CAN frames, the bus trait, the in-memory bus, the SocketCAN backend (`linux-can`).
//! - [`canopen`]: CiA 301 (NMT, SDO, PDO, SYNC, heartbeat, EMCY).
//! - [`cia402`]: the CiA 402 drive profile and the EPOS4 driver in cyclic synchronous torque mode.
//! - [`imu`]: BNO055 IMUs and link angles from their quaternions.
//! - [`sim`]: simulated EPOS4 nodes and BNO055 devices, with fault injection.
//! - [`clock`]: the time sources every timeout is measured with.

pub mod can;
pub mod canopen;
pub mod cia402;
pub mod clock;
pub mod hal;
pub mod imu;
pub mod sim;

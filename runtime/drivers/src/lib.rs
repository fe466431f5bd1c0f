//! The device drivers of the knee-rehab device, and all its simulated devices.
//!
//! - [`hal`]: the traits the controller uses for simulator and hardware alike
//!   ([`hal::Actuator`], [`hal::LinkAngleSensor`]).
//! - [`can`]: CAN frames, the bus trait, the in-memory bus (`std`).
//! - [`canopen`]: CiA 301 (NMT, SDO, PDO, SYNC, heartbeat, EMCY).
//! - [`cia402`]: the CiA 402 drive profile and the EPOS4 driver in cyclic synchronous torque mode.
//! - [`cia406`]: the CiA 406 encoder profile: the spring deflection encoders.
//! - [`imu`]: BNO055 IMUs and link angles from their quaternions.
//! - [`clock`]: the time sources every timeout is measured with.
//! - [`sim`] (`std`): every simulated device, protocol-level and plant-level, with fault injection.
//! - [`linux`] (feature `linux`): SocketCAN and i2c-dev, the Linux backends.
//!
//! # `no_std`
//! Without the default `std` feature the crate is `#![no_std]` with `alloc` (SDO transfers,
//! EMCY texts): the protocol layers, the drivers and their errors (`core::error::Error`, no
//! `io::Error`: the Linux backends keep theirs) build for a microcontroller. `std` adds the
//! in-memory bus, the host's clocks and the simulated devices, which share state across
//! handles with `Arc<Mutex<…>>`.
//!
//! # A control loop over two simulated drives
//! The same code runs on hardware with `linux::SocketCanBus::open("can0")` in place of
//! `bus.port()` (feature `linux`) and real time passing in place of `bus.advance`.
//! ```
//! use drivers::can::MemoryBus;
//! use drivers::canopen::{BusMaster, NodeId};
//! use drivers::cia402::{Epos4Config, Epos4Drive, JointLimits};
//! use drivers::hal::Actuator;
//! use drivers::sim::{SimEpos4, SimEpos4Config};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let bus = MemoryBus::new();
//! let host = NodeId::new(100)?;
//! let limits = JointLimits { min_position: -1.0, max_position: 1.0, max_velocity: 3.0, max_torque: 5.0 };
//! let mut drives = Vec::new();
//! for id in [1, 2] {
//!     let node = NodeId::new(id)?;
//!     SimEpos4::new(SimEpos4Config::new(node, 100.0))?.attach(&bus);
//!     let mut config = Epos4Config::new(node, 4096, 100.0, limits);
//!     config.host_heartbeat = Some((host, Duration::from_millis(50)));
//!     drives.push(Epos4Drive::new(bus.port(), config)?);
//! }
//! let mut master = BusMaster::new(bus.port(), Some((host, Duration::from_millis(10))));
//! for drive in &mut drives {
//!     drive.configure()?;
//!     drive.enable()?;
//! }
//! for _ in 0..100 {
//!     // Read every actuator; on any error, quick-stop them all and leave the loop.
//!     let states: Result<Vec<_>, _> = drives.iter_mut().map(|d| d.read()).collect();
//!     let Ok(states) = states else {
//!         for d in &mut drives {
//!             let _ = d.quick_stop();
//!         }
//!         break;
//!     };
//!     for (drive, state) in drives.iter_mut().zip(&states) {
//!         drive.command_torque(-20.0 * state.position - 1.0 * state.velocity)?;
//!     }
//!     master.sync()?; // the drives apply the torques and sample on this SYNC
//!     bus.advance(Duration::from_millis(1)); // on hardware: wait for the next period
//! }
//! # Ok(())
//! # }
//! ```

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod can;
pub mod canopen;
pub mod cia402;
pub mod cia406;
pub mod clock;
pub mod hal;
pub mod imu;
#[cfg(feature = "linux")]
pub mod linux;
#[cfg(feature = "std")]
pub mod sim;

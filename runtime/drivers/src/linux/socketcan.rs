//! The SocketCAN backend: a raw CAN socket on a Linux interface such as `can0` as a
//! [`CanBus`]. Open one per participant (each driver, the bus master): the kernel loops every
//! frame sent on one socket back to the others on the same interface, so each driver sees the
//! master's SYNC exactly as it does on the in-memory bus.
//!
//! Error frames (bus-off, error passive, ...) are only delivered if the socket's error mask
//! asks for them; when they arrive they are reported as [`BusError::ErrorFrame`]. The socket's
//! own failures are a [`SocketCanError`] (with the OS error), boxed into
//! [`BusError::Interface`] for the protocol layers.

use crate::can::bus::{BusError, CanBus};
use crate::can::frame::{CanFrame, from_embedded};
use socketcan::{CanSocket, EmbeddedFrame, Socket};
use std::io::ErrorKind;
use std::time::{Duration, Instant};

/// What the socket itself reported, with the OS error behind it.
#[derive(Debug, thiserror::Error)]
pub enum SocketCanError {
    #[error("{action}: {source}")]
    Os {
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("frame {0} is not a classic CAN frame")]
    NotRepresentable(String),
}

fn os(action: &'static str) -> impl Fn(std::io::Error) -> BusError {
    move |source| BusError::interface(SocketCanError::Os { action, source })
}

/// A raw CAN socket on one interface.
pub struct SocketCanBus {
    socket: CanSocket,
    epoch: Instant,
}

impl SocketCanBus {
    /// Opens `interface` (e.g. "can0"); the bus clock starts now.
    pub fn open(interface: &str) -> Result<Self, BusError> {
        let socket = CanSocket::open(interface).map_err(os("opening the CAN socket"))?;
        socket
            .set_nonblocking(false)
            .map_err(os("making the CAN socket blocking"))?;
        Ok(SocketCanBus {
            socket,
            epoch: Instant::now(),
        })
    }

    /// The underlying socket, e.g. to install receive filters.
    pub fn socket(&self) -> &CanSocket {
        &self.socket
    }
}

fn to_socketcan(frame: &CanFrame) -> Option<socketcan::CanFrame> {
    if embedded_can::Frame::is_remote_frame(frame) {
        socketcan::CanFrame::new_remote(
            embedded_can::Frame::id(frame),
            embedded_can::Frame::dlc(frame),
        )
    } else {
        socketcan::CanFrame::new(
            embedded_can::Frame::id(frame),
            embedded_can::Frame::data(frame),
        )
    }
}

impl CanBus for SocketCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        // Our frames are valid classic CAN frames by construction, so this always converts.
        let frame = to_socketcan(frame).ok_or_else(|| {
            BusError::interface(SocketCanError::NotRepresentable(format!("{frame:?}")))
        })?;
        self.socket
            .write_frame_insist(&frame)
            .map_err(os("sending a frame"))?;
        Ok(())
    }

    fn receive(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError> {
        match self.socket.read_frame_timeout(timeout) {
            Ok(socketcan::CanFrame::Error(error)) => {
                Err(BusError::ErrorFrame(error.into_error().to_string()))
            }
            Ok(frame) => Ok(from_embedded(&frame)),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => Ok(None),
            Err(e) => Err(os("receiving a frame")(e)),
        }
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }
}

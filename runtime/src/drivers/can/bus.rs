//! The bus trait the CANopen drivers run over, and its error. A bus sends frames, receives them
//! with a bounded wait, and tells the time: on hardware the time since the bus was opened, in
//! simulation the simulated time (waiting on a simulated bus lets simulated time pass, so a
//! driver's timeouts mean the same thing in both worlds).

use super::frame::CanFrame;
use std::time::Duration;

/// What went wrong on the bus itself (not in a CANopen protocol above it).
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("CAN interface I/O error: {0}")]
    Io(#[from] std::io::Error),
    #[error("receive queue overrun: {lost} frame(s) lost before they were read")]
    Overrun { lost: u64 },
    #[error("CAN controller reported an error frame: {0}")]
    ErrorFrame(String),
}

/// A CAN bus as seen by one participant: every frame others send is received, in order.
pub trait CanBus {
    /// Queues one frame for transmission.
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError>;

    /// The next received frame, waiting at most `timeout` for one (`Duration::ZERO`: no wait).
    /// `Ok(None)` means nothing arrived in time.
    fn receive(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError>;

    /// Monotonic time of this bus, used for every timeout and timestamp in the drivers.
    fn now(&self) -> Duration;
}

impl<B: CanBus + ?Sized> CanBus for &mut B {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn receive(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError> {
        (**self).receive(timeout)
    }
    fn now(&self) -> Duration {
        (**self).now()
    }
}

impl<B: CanBus + ?Sized> CanBus for Box<B> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn receive(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError> {
        (**self).receive(timeout)
    }
    fn now(&self) -> Duration {
        (**self).now()
    }
}

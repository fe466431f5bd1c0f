//! The bus trait the CANopen drivers run over, and its error. A bus sends frames, receives them
//! with a bounded wait, and tells the time: on hardware the time since the bus was opened, in
//! simulation the simulated time (waiting on a simulated bus lets simulated time pass, so a
//! driver's timeouts mean the same thing in both worlds).

use alloc::boxed::Box;
use alloc::string::String;
use core::time::Duration;

use super::frame::CanFrame;

/// What went wrong on the bus itself (not in a CANopen protocol above it). Without std: a
/// backend's own error (on Linux the socket's `io::Error`) travels boxed as [`BusError::Interface`].
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("CAN interface error: {0}")]
    Interface(#[source] Box<dyn core::error::Error + Send + Sync + 'static>),
    #[error("receive queue overrun: {lost} frame(s) lost before they were read")]
    Overrun { lost: u64 },
    #[error("CAN controller reported an error frame: {0}")]
    ErrorFrame(String),
}

impl BusError {
    /// The backend's own error as a bus error.
    pub fn interface(error: impl core::error::Error + Send + Sync + 'static) -> Self {
        BusError::Interface(Box::new(error))
    }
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

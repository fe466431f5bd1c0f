//! SYNC (CiA 301 §7.2.5): the periodic frame on COB-ID 0x080 that makes every synchronous PDO
//! happen at once: drives latch received set-points and sample their actual values on it.
//! Without a counter the frame is empty; with one (0x1019 > 0) it carries one byte that
//! counts 1..=overflow.

use super::cob;
use crate::can::{CanBus, CanFrame, FrameError};

/// Produces SYNC frames; the caller decides when (once per control period).
#[derive(Debug, Clone)]
pub struct SyncProducer {
    /// `None`: no counter byte. `Some(n)`: counter runs 1..=n (CiA 301 allows 2..=240).
    counter_overflow: Option<u8>,
    counter: u8,
    sent: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("SYNC counter overflow {0} is outside 2..=240 (CiA 301 object 0x1019)")]
pub struct InvalidSyncOverflow(pub u8);

impl SyncProducer {
    /// A SYNC producer without a counter (the usual case, and the EPOS4 default).
    pub fn new() -> Self {
        SyncProducer {
            counter_overflow: None,
            counter: 0,
            sent: 0,
        }
    }

    /// A SYNC producer whose frames carry a counter 1..=overflow.
    pub fn with_counter(overflow: u8) -> Result<Self, InvalidSyncOverflow> {
        if !(2..=240).contains(&overflow) {
            return Err(InvalidSyncOverflow(overflow));
        }
        Ok(SyncProducer {
            counter_overflow: Some(overflow),
            counter: 0,
            sent: 0,
        })
    }

    /// The next SYNC frame (advances the counter).
    pub fn next_frame(&mut self) -> Result<CanFrame, FrameError> {
        self.sent += 1;
        match self.counter_overflow {
            None => CanFrame::standard(cob::SYNC, &[]),
            Some(overflow) => {
                self.counter = if self.counter >= overflow {
                    1
                } else {
                    self.counter + 1
                };
                CanFrame::standard(cob::SYNC, &[self.counter])
            }
        }
    }

    /// Builds and sends the next SYNC.
    pub fn send<B: CanBus>(&mut self, bus: &mut B) -> Result<(), crate::can::BusError> {
        // A SYNC frame always fits (0 or 1 byte on 0x080), so a build error cannot occur.
        if let Ok(frame) = self.next_frame() {
            bus.send(&frame)?;
        }
        Ok(())
    }

    /// SYNC frames produced so far.
    pub fn count(&self) -> u64 {
        self.sent
    }
}

impl Default for SyncProducer {
    fn default() -> Self {
        Self::new()
    }
}

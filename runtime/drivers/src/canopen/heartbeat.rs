//! Heartbeat (CiA 301 §7.2.8.3.2): each producer sends its NMT state on 0x700 + node id every
//! producer period (object 0x1017, ms); a consumer (object 0x1016: node id and time, ms)
//! declares the producer lost when no heartbeat arrives within the consumer time. This is the
//! watchdog in both directions: the host watches each drive, each drive watches the host.

use super::cob::{self, NodeId};
use super::nmt::NmtState;
use crate::can::{CanFrame, FrameError};
use core::time::Duration;

/// The heartbeat frame of `node` in `state`.
pub fn frame(node: NodeId, state: NmtState) -> Result<CanFrame, FrameError> {
    CanFrame::standard(cob::heartbeat(node), &[state.code()])
}

/// Decodes a heartbeat payload.
pub fn decode(data: &[u8]) -> Option<NmtState> {
    let [code] = *data else { return None };
    NmtState::from_code(code)
}

/// Value of one 0x1016 sub-entry: bits 23..16 the monitored node, bits 15..0 the time in ms.
pub fn consumer_entry(node: NodeId, timeout_ms: u16) -> u32 {
    (u32::from(node.raw()) << 16) | u32::from(timeout_ms)
}

/// Splits a 0x1016 sub-entry into node id (0 = unused) and time in ms (0 = disabled).
pub fn decode_consumer_entry(entry: u32) -> (u8, u16) {
    (((entry >> 16) & 0xFF) as u8, (entry & 0xFFFF) as u16)
}

/// Sends the heartbeat of one node every `period`.
#[derive(Debug, Clone)]
pub struct HeartbeatProducer {
    node: NodeId,
    period: Duration,
    next_due: Option<Duration>,
}

impl HeartbeatProducer {
    /// `period` zero disables the producer (as 0x1017 = 0 does).
    pub fn new(node: NodeId, period: Duration) -> Self {
        HeartbeatProducer {
            node,
            period,
            next_due: None,
        }
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    pub fn set_period(&mut self, period: Duration, now: Duration) {
        self.period = period;
        self.next_due = Some(now + period);
    }

    /// The heartbeat frame if one is due at `now` (the first call produces one at once).
    pub fn poll(&mut self, now: Duration, state: NmtState) -> Option<CanFrame> {
        if self.period.is_zero() {
            return None;
        }
        let due = self.next_due.unwrap_or(now);
        if now < due {
            return None;
        }
        // Schedule from the due time, not from `now`, so a late poll does not drift the rate;
        // but never schedule into the past after a long gap.
        let mut next = due + self.period;
        if next <= now {
            next = now + self.period;
        }
        self.next_due = Some(next);
        frame(self.node, state).ok()
    }
}

/// A producer went silent for longer than its consumer time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("heartbeat of {node} lost: none for {silent_for:?} (consumer time {timeout:?})")]
pub struct HeartbeatLost {
    pub node: NodeId,
    pub silent_for: Duration,
    pub timeout: Duration,
}

/// Watches the heartbeat of one producer.
#[derive(Debug, Clone)]
pub struct HeartbeatConsumer {
    node: NodeId,
    timeout: Duration,
    /// Time of the last heartbeat, or of arming if none came since.
    last_seen: Option<Duration>,
    last_state: Option<NmtState>,
}

impl HeartbeatConsumer {
    pub fn new(node: NodeId, timeout: Duration) -> Self {
        HeartbeatConsumer {
            node,
            timeout,
            last_seen: None,
            last_state: None,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Starts monitoring at `now`: from here on, silence longer than the timeout is an error
    /// even if no heartbeat was ever received (CiA 301 waits for the first one; a host that
    /// configured the producer itself knows one must come).
    pub fn arm(&mut self, now: Duration) {
        self.last_seen = Some(now);
    }

    /// Stops monitoring (e.g. while the node is being reset on purpose).
    pub fn disarm(&mut self) {
        self.last_seen = None;
    }

    pub fn is_armed(&self) -> bool {
        self.last_seen.is_some()
    }

    /// Records a heartbeat; monitoring starts with the first one if not armed yet.
    pub fn on_heartbeat(&mut self, now: Duration, state: NmtState) {
        self.last_seen = Some(now);
        self.last_state = Some(state);
    }

    /// The state from the last heartbeat.
    pub fn last_state(&self) -> Option<NmtState> {
        self.last_state
    }

    /// Time of the last heartbeat (or arming).
    pub fn last_seen(&self) -> Option<Duration> {
        self.last_seen
    }

    /// `Err` once the producer has been silent for more than the timeout.
    pub fn check(&self, now: Duration) -> Result<(), HeartbeatLost> {
        let Some(last) = self.last_seen else {
            return Ok(());
        };
        let silent_for = now.saturating_sub(last);
        if !self.timeout.is_zero() && silent_for > self.timeout {
            Err(HeartbeatLost {
                node: self.node,
                silent_for,
                timeout: self.timeout,
            })
        } else {
            Ok(())
        }
    }
}

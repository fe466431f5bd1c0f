//! An in-memory CAN bus for simulation and tests. Participants are *ports* (drivers, each with
//! its own receive queue, as if each had its own controller on the wire) and *simulated nodes*
//! (devices that react to frames and to the passage of simulated time). A frame sent by anyone
//! reaches every other participant, in send order, with no latency. The bus can be told to
//! drop frames (by identifier, a number of times or forever) and can keep a trace of all
//! traffic for byte-level checks.
//!
//! Waiting on a port (`receive` with a timeout) advances the shared simulated clock, ticking
//! the nodes, so a blocking SDO exchange or a heartbeat timeout takes simulated time exactly as
//! it would take real time on hardware.

use super::bus::{BusError, CanBus};
use super::frame::CanFrame;
use crate::clock::{Clock, SimClock};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// A device simulated on the bus (e.g. a drive). It answers frames and acts as time passes;
/// frames it wants to send go into `out` and are delivered after the current one.
pub trait SimulatedNode: Send {
    /// A frame another participant sent, at simulated time `now`.
    fn on_frame(&mut self, frame: &CanFrame, now: Duration, out: &mut Vec<CanFrame>);
    /// Simulated time has moved forward to `now`.
    fn advance_to(&mut self, now: Duration, out: &mut Vec<CanFrame>);
}

/// Which frames a drop rule or trace query concerns: `(frame id & mask) == (id & mask)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameFilter {
    id: u16,
    mask: u16,
}

impl FrameFilter {
    /// Exactly this 11-bit identifier.
    pub fn id(id: u16) -> Self {
        FrameFilter { id, mask: 0x7FF }
    }
    /// Identifiers equal to `id` in the bits set in `mask`.
    pub fn masked(id: u16, mask: u16) -> Self {
        FrameFilter { id, mask }
    }
    /// Every frame.
    pub fn any() -> Self {
        FrameFilter { id: 0, mask: 0 }
    }
    pub fn matches(&self, frame: &CanFrame) -> bool {
        match frame.standard_id() {
            Some(id) => (id & self.mask) == (self.id & self.mask),
            None => self.mask == 0,
        }
    }
}

/// One frame seen on the bus (or dropped from it), with its simulated time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TraceEntry {
    pub time: Duration,
    pub frame: CanFrame,
    pub dropped: bool,
}

#[derive(Debug)]
struct DropRule {
    filter: FrameFilter,
    /// `None`: drop every matching frame until cleared.
    remaining: Option<u64>,
}

#[derive(Debug, Default)]
struct PortQueue {
    frames: VecDeque<CanFrame>,
    lost: u64,
    open: bool,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Sender {
    Port(usize),
    Node(usize),
}

struct Core {
    clock: SimClock,
    ports: Vec<PortQueue>,
    nodes: Vec<Arc<Mutex<dyn SimulatedNode>>>,
    drops: Vec<DropRule>,
    trace: Option<Vec<TraceEntry>>,
    dropped: u64,
    delivered: u64,
    step: Duration,
    queue_capacity: usize,
}

fn lock<T: ?Sized>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic in a test while holding the lock must not hide the original failure behind a
    // poison error; the simulated state is still usable for reporting.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Core {
    fn should_drop(&mut self, frame: &CanFrame) -> bool {
        let mut drop = false;
        for rule in self.drops.iter_mut() {
            if rule.filter.matches(frame) {
                match &mut rule.remaining {
                    None => drop = true,
                    Some(0) => {}
                    Some(n) => {
                        *n -= 1;
                        drop = true;
                    }
                }
                if drop {
                    break;
                }
            }
        }
        self.drops.retain(|r| r.remaining != Some(0));
        drop
    }

    fn transmit(&mut self, sender: Sender, frame: CanFrame) {
        let now = self.clock.now();
        let mut pending = VecDeque::from([(sender, frame)]);
        let mut out = Vec::new();
        while let Some((from, frame)) = pending.pop_front() {
            let dropped = self.should_drop(&frame);
            if let Some(trace) = self.trace.as_mut() {
                trace.push(TraceEntry {
                    time: now,
                    frame,
                    dropped,
                });
            }
            if dropped {
                self.dropped += 1;
                continue;
            }
            self.delivered += 1;
            let capacity = self.queue_capacity;
            for (i, port) in self.ports.iter_mut().enumerate() {
                if from == Sender::Port(i) || !port.open {
                    continue;
                }
                if port.frames.len() >= capacity {
                    port.frames.pop_front();
                    port.lost += 1;
                }
                port.frames.push_back(frame);
            }
            for (i, node) in self.nodes.iter().enumerate() {
                if from == Sender::Node(i) {
                    continue;
                }
                lock(node).on_frame(&frame, now, &mut out);
                pending.extend(out.drain(..).map(|f| (Sender::Node(i), f)));
            }
        }
    }

    fn advance(&mut self, dt: Duration) {
        let target = self.clock.now() + dt;
        let mut out = Vec::new();
        loop {
            let now = self.clock.now();
            if now >= target {
                break;
            }
            let next = (now + self.step).min(target);
            self.clock.set(next);
            for i in 0..self.nodes.len() {
                lock(&self.nodes[i]).advance_to(next, &mut out);
                for frame in out.drain(..) {
                    self.transmit(Sender::Node(i), frame);
                }
            }
        }
    }
}

/// Handle to a shared in-memory bus; clones refer to the same bus.
#[derive(Clone)]
pub struct MemoryBus {
    core: Arc<Mutex<Core>>,
}

impl Default for MemoryBus {
    fn default() -> Self {
        Self::new()
    }
}

impl MemoryBus {
    /// A bus with its own simulated clock starting at zero.
    pub fn new() -> Self {
        Self::with_clock(SimClock::new())
    }

    /// A bus on a given simulated clock (share it with other simulated devices, e.g. IMUs).
    pub fn with_clock(clock: SimClock) -> Self {
        MemoryBus {
            core: Arc::new(Mutex::new(Core {
                clock,
                ports: Vec::new(),
                nodes: Vec::new(),
                drops: Vec::new(),
                trace: None,
                dropped: 0,
                delivered: 0,
                step: Duration::from_micros(100),
                queue_capacity: 8192,
            })),
        }
    }

    /// The simulated clock of this bus.
    pub fn clock(&self) -> SimClock {
        lock(&self.core).clock.clone()
    }

    /// Current simulated time.
    pub fn now(&self) -> Duration {
        lock(&self.core).clock.now()
    }

    /// A new participant with its own receive queue (frames sent before it existed are not
    /// in it).
    pub fn port(&self) -> BusPort {
        let mut core = lock(&self.core);
        core.ports.push(PortQueue {
            open: true,
            ..PortQueue::default()
        });
        BusPort {
            core: Arc::clone(&self.core),
            index: core.ports.len() - 1,
        }
    }

    /// Attaches a simulated node; keep a clone of the `Arc` to inspect or fault it.
    pub fn attach(&self, node: Arc<Mutex<dyn SimulatedNode>>) {
        lock(&self.core).nodes.push(node);
    }

    /// Lets simulated time pass, ticking the nodes every 100 µs of it.
    pub fn advance(&self, dt: Duration) {
        lock(&self.core).advance(dt);
    }

    /// Drops the next `count` frames matching `filter` (they reach nobody).
    pub fn drop_next(&self, filter: FrameFilter, count: u64) {
        lock(&self.core).drops.push(DropRule {
            filter,
            remaining: Some(count),
        });
    }

    /// Drops every frame matching `filter` until `clear_drops`.
    pub fn drop_matching(&self, filter: FrameFilter) {
        lock(&self.core).drops.push(DropRule {
            filter,
            remaining: None,
        });
    }

    /// Removes all drop rules.
    pub fn clear_drops(&self) {
        lock(&self.core).drops.clear();
    }

    /// Frames dropped so far.
    pub fn dropped_count(&self) -> u64 {
        lock(&self.core).dropped
    }

    /// Frames delivered so far.
    pub fn delivered_count(&self) -> u64 {
        lock(&self.core).delivered
    }

    /// Starts recording every frame (delivered or dropped).
    pub fn enable_trace(&self) {
        let mut core = lock(&self.core);
        if core.trace.is_none() {
            core.trace = Some(Vec::new());
        }
    }

    /// The frames recorded since the last call (and keeps recording).
    pub fn take_trace(&self) -> Vec<TraceEntry> {
        lock(&self.core)
            .trace
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }
}

/// One participant's connection to a `MemoryBus`.
pub struct BusPort {
    core: Arc<Mutex<Core>>,
    index: usize,
}

impl BusPort {
    /// The simulated clock of the bus this port is on.
    pub fn clock(&self) -> SimClock {
        lock(&self.core).clock.clone()
    }
}

impl CanBus for BusPort {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        lock(&self.core).transmit(Sender::Port(self.index), *frame);
        Ok(())
    }

    fn receive(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError> {
        let mut core = lock(&self.core);
        let deadline = core.clock.now() + timeout;
        loop {
            let port = &mut core.ports[self.index];
            if port.lost > 0 {
                let lost = std::mem::take(&mut port.lost);
                return Err(BusError::Overrun { lost });
            }
            if let Some(frame) = port.frames.pop_front() {
                return Ok(Some(frame));
            }
            let now = core.clock.now();
            if now >= deadline {
                return Ok(None);
            }
            let step = core.step.min(deadline - now);
            core.advance(step);
        }
    }

    fn now(&self) -> Duration {
        lock(&self.core).clock.now()
    }
}

impl Drop for BusPort {
    fn drop(&mut self) {
        let mut core = lock(&self.core);
        let port = &mut core.ports[self.index];
        port.open = false;
        port.frames.clear();
    }
}

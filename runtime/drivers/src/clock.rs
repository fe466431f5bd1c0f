//! Time sources for the drivers. Everything that times out or stamps a sample asks a clock:
//! the host's monotonic clock on hardware, a shared simulated clock in simulation, so the same
//! driver code detects a silent node after the same (simulated or real) delay.

use core::time::Duration;
#[cfg(feature = "std")]
use std::sync::Arc;
#[cfg(feature = "std")]
use std::sync::atomic::{AtomicU64, Ordering};
#[cfg(feature = "std")]
use std::time::Instant;

/// A monotonic time source.
pub trait Clock {
    /// Time since this clock's epoch.
    fn now(&self) -> Duration;
}

/// The host's monotonic clock, with its epoch at construction (`std`).
#[cfg(feature = "std")]
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    epoch: Instant,
}

#[cfg(feature = "std")]
impl MonotonicClock {
    pub fn new() -> Self {
        MonotonicClock {
            epoch: Instant::now(),
        }
    }
}

#[cfg(feature = "std")]
impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(feature = "std")]
impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }
}

/// Simulated time shared by every simulated device and the drivers talking to them. Cloning
/// shares the same time; only `advance`/`set` move it, and never backwards (`std`).
#[cfg(feature = "std")]
#[derive(Debug, Clone, Default)]
pub struct SimClock {
    nanos: Arc<AtomicU64>,
}

#[cfg(feature = "std")]
impl SimClock {
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves simulated time forward by `dt`.
    pub fn advance(&self, dt: Duration) {
        let dt = u64::try_from(dt.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_add(dt, Ordering::SeqCst);
    }

    /// Moves simulated time to `t` if that is later than now (time never runs backwards).
    pub fn set(&self, t: Duration) {
        let t = u64::try_from(t.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_max(t, Ordering::SeqCst);
    }
}

#[cfg(feature = "std")]
impl Clock for SimClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::SeqCst))
    }
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now(&self) -> Duration {
        (**self).now()
    }
}

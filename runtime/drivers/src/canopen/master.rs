//! The host's own CANopen duties on a bus, apart from any one drive: the SYNC that paces every
//! drive at once, the host heartbeat the drives watch (their 0x1016 consumer), and NMT
//! commands. One `BusMaster` per bus, on its own port or socket.

use super::cob::NodeId;
use super::heartbeat::HeartbeatProducer;
use super::nmt::{self, NmtCommand, NmtState, NmtTarget};
use super::sync::SyncProducer;
use crate::can::{BusError, CanBus, FrameError};
use core::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum MasterError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Frame(#[from] FrameError),
}

/// SYNC producer, host heartbeat producer and NMT master.
pub struct BusMaster<B: CanBus> {
    bus: B,
    sync: SyncProducer,
    heartbeat: Option<HeartbeatProducer>,
}

impl<B: CanBus> BusMaster<B> {
    /// `host_heartbeat`: the host's node id and heartbeat period, if the drives are to watch
    /// the host (recommended: a drive then stops on its own when the host dies).
    pub fn new(bus: B, host_heartbeat: Option<(NodeId, Duration)>) -> Self {
        BusMaster {
            bus,
            sync: SyncProducer::new(),
            heartbeat: host_heartbeat.map(|(node, period)| HeartbeatProducer::new(node, period)),
        }
    }

    /// Uses a SYNC producer with a counter instead of the plain one.
    pub fn with_sync(mut self, sync: SyncProducer) -> Self {
        self.sync = sync;
        self
    }

    /// Sends the host heartbeat if it is due. Called by `sync`, and on its own while no
    /// cyclic exchange runs (configuration, idle).
    pub fn service_heartbeat(&mut self) -> Result<(), MasterError> {
        let now = self.bus.now();
        if let Some(hb) = self.heartbeat.as_mut()
            && let Some(frame) = hb.poll(now, NmtState::Operational)
        {
            self.bus.send(&frame)?;
        }
        Ok(())
    }

    /// Ends a control period: host heartbeat if due, then SYNC. Drives apply the torques they
    /// received since the last SYNC and sample their actual values on it.
    pub fn sync(&mut self) -> Result<(), MasterError> {
        self.service_heartbeat()?;
        let frame = self.sync.next_frame()?;
        self.bus.send(&frame)?;
        Ok(())
    }

    /// SYNC frames sent so far.
    pub fn sync_count(&self) -> u64 {
        self.sync.count()
    }

    /// Sends an NMT command.
    pub fn nmt(&mut self, command: NmtCommand, target: NmtTarget) -> Result<(), MasterError> {
        let frame = nmt::command_frame(command, target)?;
        self.bus.send(&frame)?;
        Ok(())
    }

    /// The bus this master sends on.
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    pub fn now(&self) -> Duration {
        self.bus.now()
    }
}

//! A simulated CiA 406 encoder node across a spring ([`crate::cia406`]'s counterpart): SDO
//! server, NMT, SYNC → TPDO1, with the same silence injection as the simulated drive.

use crate::can::{CanFrame, MemoryBus, SimulatedNode};
use crate::canopen::cob::{self, NodeId, PdoNumber, Service};
use crate::canopen::heartbeat::HeartbeatProducer;
use crate::canopen::nmt::{self, NmtCommand, NmtState};
use crate::canopen::sdo::SdoAbortCode;
use crate::cia406::{
    DEVICE_TYPE, IDENTITY, POSITION_VALUE, PRODUCER_HEARTBEAT_TIME, PROFILE_CIA406, RESOLUTION,
    TPDO1_COMMUNICATION,
};
use crate::sim::object_dictionary::{Access, Entry, ObjectDictionary};
use crate::sim::sdo_server::{ObjectAccess, SdoServer};
use embedded_can::Frame;
use std::f64::consts::TAU;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// A simulated CiA 406 single-turn absolute encoder across a spring.
pub struct SimSpringEncoder {
    node: NodeId,
    od: ObjectDictionary,
    sdo: SdoServer,
    nmt: NmtState,
    resolution: u32,
    deflection: f64,
    silent: bool,
    booted: bool,
    tpdos: u64,
    heartbeat: HeartbeatProducer,
    now: Duration,
    outbox: Vec<CanFrame>,
}

fn lock<T: ?Sized>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl SimSpringEncoder {
    /// An encoder with `resolution` counts per turn (a 20-bit encoder: 2²⁰), TPDO1 not yet
    /// synchronous (transmission type 0xFF until configured, as delivered).
    pub fn new(node: NodeId, resolution: u32) -> Self {
        let mut od = ObjectDictionary::new();
        let u32e = |a, v: u32| Entry::fixed(a, v.to_le_bytes().to_vec());
        od.insert(
            DEVICE_TYPE,
            0,
            u32e(Access::ReadOnly, 0x0001_0000 | PROFILE_CIA406),
        );
        od.insert(RESOLUTION, 0, u32e(Access::ReadOnly, resolution.max(2)));
        od.insert(POSITION_VALUE, 0, u32e(Access::ReadOnly, 0).mappable());
        od.insert(
            TPDO1_COMMUNICATION,
            0,
            Entry::fixed(Access::ReadOnly, vec![2]),
        );
        od.insert(
            TPDO1_COMMUNICATION,
            1,
            u32e(
                Access::ReadWrite,
                u32::from(cob::tpdo(node, PdoNumber::FIRST)),
            ),
        );
        od.insert(
            TPDO1_COMMUNICATION,
            2,
            Entry::fixed(Access::ReadWrite, vec![0xFF]),
        );
        od.insert(
            PRODUCER_HEARTBEAT_TIME,
            0,
            Entry::fixed(Access::ReadWrite, 0u16.to_le_bytes().to_vec()),
        );
        od.insert(IDENTITY, 0, Entry::fixed(Access::ReadOnly, vec![4]));
        // A made-up vendor and product: the simulated encoder claims to be no real part.
        for (sub, v) in [(1, 0x0000_0123u32), (2, 0x0406_0020), (3, 0x0001_0000)] {
            od.insert(IDENTITY, sub, u32e(Access::ReadOnly, v));
        }
        od.insert(IDENTITY, 4, u32e(Access::ReadOnly, u32::from(node.raw())));
        SimSpringEncoder {
            node,
            od,
            sdo: SdoServer::new(),
            nmt: NmtState::PreOperational,
            resolution: resolution.max(2),
            deflection: 0.0,
            silent: false,
            booted: false,
            tpdos: 0,
            heartbeat: HeartbeatProducer::new(node, Duration::ZERO),
            now: Duration::ZERO,
            outbox: Vec::new(),
        }
    }

    /// Puts the node on a bus; the handle sets the deflection and injects faults.
    pub fn attach(self, bus: &MemoryBus) -> SimSpringEncoderHandle {
        let shared = Arc::new(Mutex::new(self));
        bus.attach(shared.clone());
        SimSpringEncoderHandle { inner: shared }
    }

    fn counts(&self) -> u32 {
        let r = i64::from(self.resolution);
        let counts = (self.deflection / TAU * r as f64).round() as i64;
        counts.rem_euclid(r) as u32
    }
}

impl ObjectAccess for SimSpringEncoder {
    fn read(&mut self, index: u16, subindex: u8) -> Result<Vec<u8>, SdoAbortCode> {
        let counts = self.counts();
        self.od.set(POSITION_VALUE, 0, &counts.to_le_bytes());
        self.od.read(index, subindex)
    }
    fn check_write(
        &mut self,
        index: u16,
        subindex: u8,
        len: Option<usize>,
    ) -> Result<(), SdoAbortCode> {
        self.od.check_write(index, subindex, len)
    }
    fn write(&mut self, index: u16, subindex: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        if index == TPDO1_COMMUNICATION && self.nmt == NmtState::Operational {
            return Err(SdoAbortCode::DEVICE_STATE);
        }
        self.od.write(index, subindex, data)?;
        if index == PRODUCER_HEARTBEAT_TIME {
            let ms = self.od.u16(PRODUCER_HEARTBEAT_TIME, 0);
            self.heartbeat
                .set_period(Duration::from_millis(ms.into()), self.now);
        }
        Ok(())
    }
}

impl SimulatedNode for SimSpringEncoder {
    fn on_frame(&mut self, frame: &CanFrame, now: Duration, out: &mut Vec<CanFrame>) {
        if self.silent {
            return;
        }
        self.now = now;
        let Some(id) = frame.standard_id() else {
            return;
        };
        match cob::classify(id) {
            Service::Nmt => {
                if let Some((command, target)) = nmt::decode_command(frame.data())
                    && target.includes(self.node)
                {
                    self.nmt = match command {
                        NmtCommand::Start => NmtState::Operational,
                        NmtCommand::Stop => NmtState::Stopped,
                        _ => NmtState::PreOperational,
                    };
                }
            }
            Service::Sync if self.nmt == NmtState::Operational => {
                let kind = self.od.u8(TPDO1_COMMUNICATION, 2);
                if kind == 1
                    && let Ok(frame) = CanFrame::standard(
                        cob::tpdo(self.node, PdoNumber::FIRST),
                        &self.counts().to_le_bytes(),
                    )
                {
                    self.tpdos += 1;
                    self.outbox.push(frame);
                }
            }
            Service::SdoRx(node) if node == self.node && self.nmt != NmtState::Stopped => {
                let mut server = std::mem::take(&mut self.sdo);
                let response = server.handle(frame.data(), self);
                self.sdo = server;
                if let Some(response) = response
                    && let Ok(bytes) = response.encode()
                    && let Ok(frame) = CanFrame::standard(cob::sdo_tx(self.node), &bytes)
                {
                    self.outbox.push(frame);
                }
            }
            _ => {}
        }
        out.append(&mut self.outbox);
    }

    fn advance_to(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        self.now = now;
        if self.silent {
            self.outbox.clear();
            return;
        }
        if let Some(frame) = self.heartbeat.poll(now, self.nmt) {
            self.outbox.push(frame);
        }
        if !self.booted {
            self.booted = true;
            if let Ok(frame) = crate::canopen::heartbeat::frame(self.node, NmtState::BootUp) {
                self.outbox.push(frame);
            }
        }
        out.append(&mut self.outbox);
    }
}

/// A shared handle to a simulated spring encoder on a bus.
#[derive(Clone)]
pub struct SimSpringEncoderHandle {
    inner: Arc<Mutex<SimSpringEncoder>>,
}

impl SimSpringEncoderHandle {
    /// The true deflection θ − q, rad.
    pub fn set_deflection(&self, deflection: f64) {
        if deflection.is_finite() {
            lock(&self.inner).deflection = deflection;
        }
    }
    pub fn set_silent(&self, silent: bool) {
        lock(&self.inner).silent = silent;
    }
    pub fn nmt_state(&self) -> NmtState {
        lock(&self.inner).nmt
    }
    /// TPDOs sent so far.
    pub fn tpdos(&self) -> u64 {
        lock(&self.inner).tpdos
    }
}

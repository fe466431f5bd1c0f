//! CiA 406, the encoder profile: the host side of the SEA spring deflection sensors. On the device: one absolute rotary encoder across each
//! spring, a CANopen node of the CiA 406 encoder profile on the drives' bus (node ids 3 and 4
//! by default). It sends its position value (0x6004, UNSIGNED32) in TPDO1 (0x180 + node) on
//! every SYNC (transmission type 1, set at configuration), so the deflection is sampled on the
//! same SYNC as the drives' motor encoders and its staleness is counted in the same SYNCs.
//!
//! Why a separate node rather than the EPOS4's auxiliary encoder input: the aux input's
//! objects and PDO mapping are firmware specific and the EPOS4 driver owns the drive's PDOs;
//! an encoder node keeps the deflection measurement independent of the drive (a faulted drive
//! still reports how much torque its spring carries) and is configured with CiA 301 only.
//!
//! [`SpringEncoder`] is the host side (a [`LinkAngleSensor`] giving the deflection θ − q in
//! rad); the simulated node is [`crate::sim::SimSpringEncoder`].

use alloc::string::ToString;
use alloc::vec::Vec;
use core::f64::consts::TAU;
use core::time::Duration;

use crate::can::{BusError, CanBus, CanFrame};
use crate::canopen::cob::{self, NodeId, PdoNumber};
use crate::canopen::nmt::{self, NmtCommand, NmtTarget};
use crate::canopen::sdo_client::{SdoClient, SdoError};
use crate::hal::{LinkAngleSample, LinkAngleSensor, SampleStamp};
use embedded_can::Frame;

/// 0x1000 device type.
pub const DEVICE_TYPE: u16 = 0x1000;
/// The CiA 406 profile number in the low word of 0x1000.
pub const PROFILE_CIA406: u32 = 406;
/// 0x6001 measuring units per revolution.
pub const RESOLUTION: u16 = 0x6001;
/// 0x6004 position value.
pub const POSITION_VALUE: u16 = 0x6004;
/// 0x1800 TPDO1 communication parameter (sub 2: transmission type).
pub const TPDO1_COMMUNICATION: u16 = 0x1800;
/// 0x1017 producer heartbeat time, ms.
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
/// 0x1018 identity (1 vendor, 2 product, 3 revision, 4 serial).
pub const IDENTITY: u16 = 0x1018;

/// How one spring encoder is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpringEncoderConfig {
    pub node_id: NodeId,
    /// The encoder reading (counts) at zero deflection, from the device's calibration.
    pub zero_counts: u32,
    /// +1 or −1: the sign that makes the reading θ − q.
    pub sign: f64,
    /// SYNCs the newest sample may lag behind before a read fails.
    pub max_stale_cycles: u32,
    /// How long a read waits for the sample of the latest SYNC.
    pub sample_wait: Duration,
    pub sdo_timeout: Duration,
}

impl SpringEncoderConfig {
    pub fn new(node_id: NodeId) -> Self {
        SpringEncoderConfig {
            node_id,
            zero_counts: 0,
            sign: 1.0,
            max_stale_cycles: 3,
            sample_wait: Duration::from_micros(500),
            sdo_timeout: Duration::from_millis(50),
        }
    }
}

/// Why a deflection could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SpringEncoderError {
    #[error("spring encoder {node}: {source}")]
    Sdo {
        node: NodeId,
        #[source]
        source: SdoError,
    },
    #[error("spring encoder {node}: bus error: {source}")]
    Bus {
        node: NodeId,
        #[source]
        source: BusError,
    },
    #[error("spring encoder {node} is not a CiA 406 encoder: device type {device_type:#010x}")]
    WrongDevice { node: NodeId, device_type: u32 },
    #[error("spring encoder {node}: {index:#06x} holds {got} bytes, {expected} expected")]
    ObjectLength {
        node: NodeId,
        index: u16,
        expected: usize,
        got: usize,
    },
    #[error("spring encoder {node}: resolution {resolution} counts per turn is not usable")]
    Resolution { node: NodeId, resolution: u32 },
    #[error("spring encoder {node} is not configured: call configure first")]
    NotConfigured { node: NodeId },
    #[error("spring encoder {node}: no sample received since configuration")]
    NoData { node: NodeId },
    #[error(
        "spring encoder {node}: newest sample is from SYNC {sample_sync}, {} SYNCs behind SYNC {current_sync} (at most {max} tolerated)",
        current_sync - sample_sync
    )]
    Stale {
        node: NodeId,
        sample_sync: u64,
        current_sync: u64,
        max: u32,
    },
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    counts: u32,
    sync: u64,
    time: Duration,
}

/// The host side of one spring encoder, on its own bus port (it listens to SYNC and its
/// TPDO1; on SocketCAN: its own socket on the drives' interface).
pub struct SpringEncoder<B: CanBus> {
    bus: B,
    config: SpringEncoderConfig,
    sdo: SdoClient,
    resolution: Option<u32>,
    syncs: u64,
    sample: Option<Sample>,
}

fn fixed<const N: usize>(
    node: NodeId,
    index: u16,
    bytes: Vec<u8>,
) -> Result<[u8; N], SpringEncoderError> {
    let got = bytes.len();
    bytes
        .try_into()
        .map_err(|_| SpringEncoderError::ObjectLength {
            node,
            index,
            expected: N,
            got,
        })
}

impl<B: CanBus> SpringEncoder<B> {
    pub fn new(bus: B, config: SpringEncoderConfig) -> Self {
        SpringEncoder {
            sdo: SdoClient::new(config.node_id, config.sdo_timeout),
            bus,
            config,
            resolution: None,
            syncs: 0,
            sample: None,
        }
    }

    pub fn node_id(&self) -> NodeId {
        self.config.node_id
    }

    /// Counts per turn, once configured.
    pub fn resolution(&self) -> Option<u32> {
        self.resolution
    }

    fn bus_error(&self, source: BusError) -> SpringEncoderError {
        SpringEncoderError::Bus {
            node: self.config.node_id,
            source,
        }
    }

    fn nmt(&mut self, command: NmtCommand) -> Result<(), SpringEncoderError> {
        let node = self.config.node_id;
        // A valid node id always makes a valid NMT frame; a failure here is a bus problem.
        let frame = nmt::command_frame(command, NmtTarget::Node(node)).map_err(|e| {
            SpringEncoderError::Bus {
                node,
                source: BusError::ErrorFrame(e.to_string()),
            }
        })?;
        self.bus.send(&frame).map_err(|e| self.bus_error(e))
    }

    fn upload(&mut self, index: u16, subindex: u8) -> Result<Vec<u8>, SpringEncoderError> {
        let node = self.config.node_id;
        self.sdo
            .upload(&mut self.bus, index, subindex, &mut |_, _| {})
            .map_err(|source| SpringEncoderError::Sdo { node, source })
    }

    /// Reads the device type (0x1000) and checks the CiA 406 profile.
    pub fn identify(&mut self) -> Result<u32, SpringEncoderError> {
        let node = self.config.node_id;
        let device_type =
            u32::from_le_bytes(fixed(node, DEVICE_TYPE, self.upload(DEVICE_TYPE, 0)?)?);
        if device_type & 0xFFFF != PROFILE_CIA406 {
            return Err(SpringEncoderError::WrongDevice { node, device_type });
        }
        Ok(device_type)
    }

    /// Pre-operational, identity and resolution checked, TPDO1 synchronous (type 1),
    /// operational.
    pub fn configure(&mut self) -> Result<(), SpringEncoderError> {
        let node = self.config.node_id;
        self.resolution = None;
        self.sample = None;
        self.nmt(NmtCommand::EnterPreOperational)?;
        self.identify()?;
        let resolution = u32::from_le_bytes(fixed(node, RESOLUTION, self.upload(RESOLUTION, 0)?)?);
        if !(2..=1 << 30).contains(&resolution) {
            return Err(SpringEncoderError::Resolution { node, resolution });
        }
        self.sdo
            .download(&mut self.bus, TPDO1_COMMUNICATION, 2, &[1], &mut |_, _| {})
            .map_err(|source| SpringEncoderError::Sdo { node, source })?;
        let counts = u32::from_le_bytes(fixed(
            node,
            POSITION_VALUE,
            self.upload(POSITION_VALUE, 0)?,
        )?);
        self.sample = Some(Sample {
            counts,
            sync: self.syncs,
            time: self.bus.now(),
        });
        self.nmt(NmtCommand::Start)?;
        self.resolution = Some(resolution);
        Ok(())
    }

    fn handle(&mut self, frame: &CanFrame) {
        let Some(id) = frame.standard_id() else {
            return;
        };
        if id == cob::SYNC {
            self.syncs += 1;
        } else if id == cob::tpdo(self.config.node_id, PdoNumber::FIRST) && frame.data().len() >= 4
        {
            let d = frame.data();
            self.sample = Some(Sample {
                counts: u32::from_le_bytes([d[0], d[1], d[2], d[3]]),
                sync: self.syncs,
                time: self.bus.now(),
            });
        }
    }

    fn receive(&mut self, timeout: Duration) -> Result<bool, SpringEncoderError> {
        match self.bus.receive(timeout) {
            Ok(Some(frame)) => {
                self.handle(&frame);
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(self.bus_error(e)),
        }
    }

    /// The deflection θ − q (rad) of the newest sample.
    pub fn read(&mut self) -> Result<LinkAngleSample, SpringEncoderError> {
        let node = self.config.node_id;
        let resolution = self
            .resolution
            .ok_or(SpringEncoderError::NotConfigured { node })?;
        while self.receive(Duration::ZERO)? {}
        let deadline = self.bus.now() + self.config.sample_wait;
        while self.sample.is_some_and(|s| s.sync < self.syncs) {
            let now = self.bus.now();
            if now >= deadline || !self.receive(deadline - now)? {
                break;
            }
        }
        let sample = self.sample.ok_or(SpringEncoderError::NoData { node })?;
        if self.syncs - sample.sync > u64::from(self.config.max_stale_cycles) {
            return Err(SpringEncoderError::Stale {
                node,
                sample_sync: sample.sync,
                current_sync: self.syncs,
                max: self.config.max_stale_cycles,
            });
        }
        let r = i64::from(resolution);
        let mut counts =
            (i64::from(sample.counts) - i64::from(self.config.zero_counts)).rem_euclid(r);
        if counts > r / 2 {
            counts -= r;
        }
        Ok(LinkAngleSample {
            angle: self.config.sign * counts as f64 * TAU / resolution as f64,
            stamp: SampleStamp {
                counter: sample.sync,
                time: sample.time,
            },
        })
    }
}

impl<B: CanBus> LinkAngleSensor for SpringEncoder<B> {
    type Error = SpringEncoderError;
    fn read_angle(&mut self) -> Result<LinkAngleSample, SpringEncoderError> {
        self.read()
    }
}

//! `knee-rehab run --dry-run`: checks the bus and the devices without moving anything, and
//! says what is missing or wrong.
//!
//! For every CANopen node (drives Q1, Q2: CiA 402; spring encoders: CiA 406):
//! - its SDO server answers, with the expected profile in the device type (0x1000);
//! - its identity (0x1018: vendor, product, revision, serial);
//! - its heartbeat: the producer time (0x1017) is read, set to 100 ms if the node had none
//!   (configuration does that anyway), and a heartbeat must arrive within three periods; the
//!   NMT state it carries is reported.
//!
//! For every BNO055: the chip id register (0x00) must read 0xA0. Nothing is written to the
//! IMUs and no drive is enabled; NMT states are left as found.

use crate::drivers::can::{BusError, CanBus, CanFrame, MemoryBus};
use crate::drivers::canopen::cob;
use crate::drivers::canopen::heartbeat;
use crate::drivers::canopen::sdo_client::SdoClient;
use crate::drivers::canopen::{NmtState, NodeId};
use crate::drivers::cia402::objects::PROFILE_CIA402;
use crate::drivers::cia406::PROFILE_CIA406;
use crate::drivers::sim::bno055::{CHIP_ID, REG_CHIP_ID};
use embedded_can::Frame;
use embedded_hal::i2c::I2c;
use std::cell::Cell;
use std::fmt;
use std::time::Duration;

/// What the dry run looks for.
#[derive(Debug, Clone, PartialEq)]
pub struct DryRunTargets {
    /// (role, node, expected profile).
    pub nodes: Vec<(&'static str, NodeId, u32)>,
    /// (role, I²C address).
    pub imus: Vec<(&'static str, u8)>,
    pub sdo_timeout: Duration,
    /// Heartbeat period set on nodes that produce none, and the wait is three of them.
    pub heartbeat_period: Duration,
}

impl DryRunTargets {
    /// The device's nodes and IMUs (see [`super::backend`]).
    pub fn device() -> Self {
        let mut nodes = Vec::new();
        for (role, id, profile) in [
            ("drive Q1", super::backend::DRIVE_NODES[0], PROFILE_CIA402),
            ("drive Q2", super::backend::DRIVE_NODES[1], PROFILE_CIA402),
            (
                "spring encoder Q1",
                super::backend::SPRING_NODES[0],
                PROFILE_CIA406,
            ),
            (
                "spring encoder Q2",
                super::backend::SPRING_NODES[1],
                PROFILE_CIA406,
            ),
        ] {
            if let Ok(node) = NodeId::new(id) {
                nodes.push((role, node, profile));
            }
        }
        DryRunTargets {
            nodes,
            imus: vec![("IMU L3", 0x28), ("IMU L4", 0x29)],
            sdo_timeout: Duration::from_millis(50),
            heartbeat_period: Duration::from_millis(100),
        }
    }
}

/// The identity object 0x1018.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    pub vendor: u32,
    pub product: u32,
    pub revision: u32,
    pub serial: u32,
}

/// One node's findings; each check says why it failed.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeCheck {
    pub role: &'static str,
    pub node: NodeId,
    pub device_type: Result<u32, String>,
    pub identity: Result<Identity, String>,
    pub heartbeat: Result<NmtState, String>,
}

impl NodeCheck {
    pub fn passed(&self) -> bool {
        self.device_type.is_ok() && self.identity.is_ok() && self.heartbeat.is_ok()
    }
}

/// One IMU's findings.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuCheck {
    pub role: &'static str,
    pub address: u8,
    pub chip_id: Result<u8, String>,
}

/// Everything the dry run found.
#[derive(Debug, Clone, PartialEq)]
pub struct DryRunReport {
    pub nodes: Vec<NodeCheck>,
    pub imus: Vec<ImuCheck>,
}

impl DryRunReport {
    pub fn passed(&self) -> bool {
        self.nodes.iter().all(NodeCheck::passed) && self.imus.iter().all(|i| i.chip_id.is_ok())
    }
}

fn mark<T, E>(r: &Result<T, E>) -> &'static str {
    if r.is_ok() { "ok  " } else { "FAIL" }
}

impl fmt::Display for DryRunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for n in &self.nodes {
            writeln!(f, "{} (node {}):", n.role, n.node.raw())?;
            match &n.device_type {
                Ok(t) => writeln!(f, "  {} device type {t:#010x}", mark(&n.device_type))?,
                Err(e) => writeln!(f, "  FAIL device type: {e}")?,
            }
            match &n.identity {
                Ok(i) => writeln!(
                    f,
                    "  {} identity: vendor {:#010x}, product {:#010x}, revision {:#010x}, serial {}",
                    mark(&n.identity),
                    i.vendor,
                    i.product,
                    i.revision,
                    i.serial
                )?,
                Err(e) => writeln!(f, "  FAIL identity: {e}")?,
            }
            match &n.heartbeat {
                Ok(s) => writeln!(f, "  {} heartbeat: NMT {s:?}", mark(&n.heartbeat))?,
                Err(e) => writeln!(f, "  FAIL heartbeat: {e}")?,
            }
        }
        for i in &self.imus {
            match &i.chip_id {
                Ok(id) => writeln!(
                    f,
                    "{} (I²C {:#04x}): ok   chip id {id:#04x}",
                    i.role, i.address
                )?,
                Err(e) => writeln!(f, "{} (I²C {:#04x}): FAIL {e}", i.role, i.address)?,
            }
        }
        write!(
            f,
            "dry run {}",
            if self.passed() { "passed" } else { "FAILED" }
        )
    }
}

fn u32_of(bytes: &[u8]) -> Result<u32, String> {
    <[u8; 4]>::try_from(bytes)
        .map(u32::from_le_bytes)
        .map_err(|_| format!("{} bytes where 4 were expected", bytes.len()))
}

fn check_node<B: CanBus>(
    bus: &mut B,
    role: &'static str,
    node: NodeId,
    profile: u32,
    targets: &DryRunTargets,
) -> NodeCheck {
    let sdo = SdoClient::new(node, targets.sdo_timeout);
    let seen: Cell<Option<NmtState>> = Cell::new(None);
    let hb_id = cob::heartbeat(node);
    let mut watch = |f: &CanFrame, _t: Duration| {
        if f.standard_id() == Some(hb_id)
            && let Some(s) = heartbeat::decode(f.data())
        {
            seen.set(Some(s));
        }
    };
    let read = |bus: &mut B, index: u16, sub: u8, watch: &mut dyn FnMut(&CanFrame, Duration)| {
        sdo.upload(bus, index, sub, watch)
            .map_err(|e| e.to_string())
            .and_then(|b| u32_of(&b))
    };
    let device_type = read(bus, 0x1000, 0, &mut watch).and_then(|t| {
        if t & 0xFFFF == profile {
            Ok(t)
        } else {
            Err(format!(
                "{t:#010x} is not a CiA {profile} device (profile {})",
                t & 0xFFFF
            ))
        }
    });
    let identity = (|| {
        Ok(Identity {
            vendor: read(bus, 0x1018, 1, &mut watch)?,
            product: read(bus, 0x1018, 2, &mut watch)?,
            revision: read(bus, 0x1018, 3, &mut watch)?,
            serial: read(bus, 0x1018, 4, &mut watch)?,
        })
    })();
    let heartbeat = (|| {
        let period_ms = sdo
            .upload(bus, 0x1017, 0, &mut watch)
            .map_err(|e| format!("producer heartbeat time 0x1017: {e}"))?;
        let period_ms = match <[u8; 2]>::try_from(period_ms.as_slice()) {
            Ok(b) => u16::from_le_bytes(b),
            Err(_) => return Err("0x1017 is not 2 bytes".to_string()),
        };
        let period = if period_ms == 0 {
            let ms = targets
                .heartbeat_period
                .as_millis()
                .min(u128::from(u16::MAX)) as u16;
            sdo.download(bus, 0x1017, 0, &ms.to_le_bytes(), &mut watch)
                .map_err(|e| format!("setting producer heartbeat time: {e}"))?;
            targets.heartbeat_period
        } else {
            Duration::from_millis(period_ms.into())
        };
        seen.set(None);
        let deadline = bus.now() + 3 * period;
        while seen.get().is_none() {
            let now = bus.now();
            if now >= deadline {
                return Err(format!(
                    "no heartbeat within {:?} (producer time {:?})",
                    3 * period,
                    period
                ));
            }
            match bus.receive(deadline - now) {
                Ok(Some(f)) => watch(&f, now),
                Ok(None) => {}
                Err(e) => return Err(format!("bus: {e}")),
            }
        }
        seen.get().ok_or_else(|| "no heartbeat".to_string())
    })();
    NodeCheck {
        role,
        node,
        device_type,
        identity,
        heartbeat,
    }
}

/// Runs every check (a node that does not answer does not stop the others).
pub fn dry_run<B: CanBus, I: I2c>(
    bus: &mut B,
    i2c: &mut I,
    targets: &DryRunTargets,
) -> Result<DryRunReport, BusError> {
    let nodes = targets
        .nodes
        .iter()
        .map(|&(role, node, profile)| check_node(bus, role, node, profile, targets))
        .collect();
    let imus = targets
        .imus
        .iter()
        .map(|&(role, address)| {
            let mut id = [0u8; 1];
            let chip_id = match i2c.write_read(address, &[REG_CHIP_ID], &mut id) {
                Err(e) => Err(format!(
                    "no answer on I²C: {:?}",
                    embedded_hal::i2c::Error::kind(&e)
                )),
                Ok(()) if id[0] == CHIP_ID => Ok(id[0]),
                Ok(()) => Err(format!(
                    "chip id {:#04x}, a BNO055 answers {CHIP_ID:#04x}",
                    id[0]
                )),
            };
            ImuCheck {
                role,
                address,
                chip_id,
            }
        })
        .collect();
    Ok(DryRunReport { nodes, imus })
}

/// The dry run on an in-memory bus (simulated devices), for tests and demonstrations.
pub fn dry_run_memory<I: I2c>(
    bus: &MemoryBus,
    i2c: &mut I,
    targets: &DryRunTargets,
) -> Result<DryRunReport, BusError> {
    let mut port = bus.port();
    dry_run(&mut port, i2c, targets)
}

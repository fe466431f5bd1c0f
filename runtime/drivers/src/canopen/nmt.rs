//! NMT (network management, CiA 301 §7.2.8): the master's node control commands
//! (COB-ID 0x000, two bytes: command specifier, node id or 0 for all) and the NMT states a
//! node reports in its heartbeat.

use super::cob::{self, NodeId};
use crate::can::{CanFrame, FrameError};

/// NMT node control command specifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtCommand {
    Start,
    Stop,
    EnterPreOperational,
    ResetNode,
    ResetCommunication,
}

impl NmtCommand {
    pub fn specifier(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }
    pub fn from_specifier(cs: u8) -> Option<Self> {
        Some(match cs {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
}

/// Which nodes an NMT command addresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtTarget {
    All,
    Node(NodeId),
}

impl NmtTarget {
    pub fn includes(self, node: NodeId) -> bool {
        match self {
            NmtTarget::All => true,
            NmtTarget::Node(n) => n == node,
        }
    }
}

/// The NMT command frame.
pub fn command_frame(command: NmtCommand, target: NmtTarget) -> Result<CanFrame, FrameError> {
    let node = match target {
        NmtTarget::All => 0,
        NmtTarget::Node(n) => n.raw(),
    };
    CanFrame::standard(cob::NMT, &[command.specifier(), node])
}

/// Decodes an NMT command frame (already known to be on COB-ID 0x000).
pub fn decode_command(data: &[u8]) -> Option<(NmtCommand, NmtTarget)> {
    let [cs, node] = *data else { return None };
    let command = NmtCommand::from_specifier(cs)?;
    let target = if node == 0 {
        NmtTarget::All
    } else {
        NmtTarget::Node(NodeId::new(node).ok()?)
    };
    Some((command, target))
}

/// NMT state as carried by a heartbeat (bit 7, the toggle of node guarding, is not used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtState {
    BootUp,
    Stopped,
    Operational,
    PreOperational,
}

impl NmtState {
    pub fn code(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code & 0x7F {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            _ => return None,
        })
    }
}

//! The CiA 402 power state machine: decoding the statusword into a state (masks 0x4F and 0x6F),
//! the controlword commands, the device-side transitions (used by the simulated drive) and the
//! host-side path to "operation enabled" (used by the driver).
//!
//! Controlword bits: 0 switch on, 1 enable voltage, 2 quick stop (active low), 3 enable
//! operation, 7 fault reset (acts on its rising edge). Statusword bits: 0 ready to switch on,
//! 1 switched on, 2 operation enabled, 3 fault, 4 voltage enabled, 5 quick stop, 6 switch on
//! disabled, 7 warning.

use core::fmt;

/// A state of the CiA 402 power state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriveState {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl DriveState {
    /// Decodes the state bits of a statusword; `None` for a pattern CiA 402 does not define.
    pub fn from_statusword(statusword: u16) -> Option<Self> {
        match statusword & 0x4F {
            0x00 => return Some(DriveState::NotReadyToSwitchOn),
            0x40 => return Some(DriveState::SwitchOnDisabled),
            0x0F => return Some(DriveState::FaultReactionActive),
            0x08 => return Some(DriveState::Fault),
            _ => {}
        }
        match statusword & 0x6F {
            0x21 => Some(DriveState::ReadyToSwitchOn),
            0x23 => Some(DriveState::SwitchedOn),
            0x27 => Some(DriveState::OperationEnabled),
            0x07 => Some(DriveState::QuickStopActive),
            _ => None,
        }
    }

    /// The state bits (0–3, 5, 6) a drive reports in this state; bit 4 (voltage enabled) and
    /// the others are the device's to add.
    pub fn statusword_bits(self) -> u16 {
        match self {
            DriveState::NotReadyToSwitchOn => 0x0000,
            DriveState::SwitchOnDisabled => 0x0040,
            DriveState::ReadyToSwitchOn => 0x0021,
            DriveState::SwitchedOn => 0x0023,
            DriveState::OperationEnabled => 0x0027,
            DriveState::QuickStopActive => 0x0007,
            DriveState::FaultReactionActive => 0x000F,
            DriveState::Fault => 0x0008,
        }
    }

    /// Whether the motor can be driven (power stage on, torque applied) in this state.
    pub fn power_stage_on(self) -> bool {
        matches!(
            self,
            DriveState::OperationEnabled
                | DriveState::QuickStopActive
                | DriveState::FaultReactionActive
        )
    }

    pub fn is_fault(self) -> bool {
        matches!(self, DriveState::Fault | DriveState::FaultReactionActive)
    }
}

impl fmt::Display for DriveState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DriveState::NotReadyToSwitchOn => "not ready to switch on",
            DriveState::SwitchOnDisabled => "switch on disabled",
            DriveState::ReadyToSwitchOn => "ready to switch on",
            DriveState::SwitchedOn => "switched on",
            DriveState::OperationEnabled => "operation enabled",
            DriveState::QuickStopActive => "quick stop active",
            DriveState::FaultReactionActive => "fault reaction active",
            DriveState::Fault => "fault",
        })
    }
}

/// Statusword bits beyond the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Statusword(pub u16);

impl Statusword {
    pub fn state(self) -> Option<DriveState> {
        DriveState::from_statusword(self.0)
    }
    pub fn voltage_enabled(self) -> bool {
        self.0 & 0x0010 != 0
    }
    pub fn warning(self) -> bool {
        self.0 & 0x0080 != 0
    }
    pub fn remote(self) -> bool {
        self.0 & 0x0200 != 0
    }
    pub fn target_reached(self) -> bool {
        self.0 & 0x0400 != 0
    }
    pub fn internal_limit_active(self) -> bool {
        self.0 & 0x0800 != 0
    }
}

/// A controlword command (CiA 402 Table 29). `SwitchOn` doubles as "disable operation" and
/// `EnableOperation` as "switch on + enable operation": they are the same bit patterns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0x06: transitions 2, 6, 8.
    Shutdown,
    /// 0x07: transitions 3, 5.
    SwitchOn,
    /// 0x0F: transitions 3+4, 4, 16.
    EnableOperation,
    /// 0x00: transitions 7, 9, 10, 12.
    DisableVoltage,
    /// 0x02: transitions 7, 10, 11.
    QuickStop,
    /// 0x80 after a word with bit 7 clear: transition 15.
    FaultReset,
}

impl Command {
    /// The controlword to write.
    pub fn controlword(self) -> u16 {
        match self {
            Command::Shutdown => 0x0006,
            Command::SwitchOn => 0x0007,
            Command::EnableOperation => 0x000F,
            Command::DisableVoltage => 0x0000,
            Command::QuickStop => 0x0002,
            Command::FaultReset => 0x0080,
        }
    }

    /// Decodes a controlword as a device does. A fault reset is recognised only on the rising
    /// edge of bit 7, so the previous word is needed; while bit 7 stays high no command acts.
    pub fn decode(previous: u16, controlword: u16) -> Option<Command> {
        let cw = controlword;
        if cw & 0x80 != 0 {
            return (previous & 0x80 == 0).then_some(Command::FaultReset);
        }
        // Order matters: "disable voltage" (bit 1 clear) wins over everything, then quick stop
        // (bit 2 clear), as in the CiA 402 command table.
        if cw & 0x02 == 0 {
            Some(Command::DisableVoltage)
        } else if cw & 0x04 == 0 {
            Some(Command::QuickStop)
        } else if cw & 0x01 == 0 {
            Some(Command::Shutdown)
        } else if cw & 0x08 == 0 {
            Some(Command::SwitchOn)
        } else {
            Some(Command::EnableOperation)
        }
    }
}

/// The drive-side state transition for `command` in `state` (CiA 402 Figure 18), or `None`
/// when the command does nothing there. `quick_stop_option` is 0x605A: with codes 5..=8 the
/// drive may return from quick stop active to operation enabled (transition 16).
pub fn transition(
    state: DriveState,
    command: Command,
    quick_stop_option: i16,
) -> Option<DriveState> {
    use Command as C;
    use DriveState as S;
    Some(match (state, command) {
        (S::SwitchOnDisabled, C::Shutdown) => S::ReadyToSwitchOn, // 2
        (S::ReadyToSwitchOn, C::SwitchOn) => S::SwitchedOn,       // 3
        (S::ReadyToSwitchOn, C::EnableOperation) => S::OperationEnabled, // 3 + 4
        (S::SwitchedOn, C::EnableOperation) => S::OperationEnabled, // 4
        (S::OperationEnabled, C::SwitchOn) => S::SwitchedOn,      // 5
        (S::SwitchedOn, C::Shutdown) => S::ReadyToSwitchOn,       // 6
        (S::ReadyToSwitchOn, C::QuickStop | C::DisableVoltage) => S::SwitchOnDisabled, // 7
        (S::OperationEnabled, C::Shutdown) => S::ReadyToSwitchOn, // 8
        (S::OperationEnabled, C::DisableVoltage) => S::SwitchOnDisabled, // 9
        (S::SwitchedOn, C::QuickStop | C::DisableVoltage) => S::SwitchOnDisabled, // 10
        (S::OperationEnabled, C::QuickStop) => S::QuickStopActive, // 11
        (S::QuickStopActive, C::DisableVoltage) => S::SwitchOnDisabled, // 12
        (S::QuickStopActive, C::EnableOperation) if (5..=8).contains(&quick_stop_option) => {
            S::OperationEnabled // 16
        }
        (S::Fault, C::FaultReset) => S::SwitchOnDisabled, // 15
        _ => return None,
    })
}

/// What the host should send next to bring a drive from `state` to operation enabled.
/// `Ok(None)`: already there. `Err(state)`: only a fault reset (an explicit, separate act:
/// no automatic motion after a fault) or waiting can help.
pub fn next_command_to_enable(state: DriveState) -> Result<Option<Command>, DriveState> {
    match state {
        DriveState::OperationEnabled => Ok(None),
        DriveState::SwitchOnDisabled => Ok(Some(Command::Shutdown)),
        DriveState::ReadyToSwitchOn => Ok(Some(Command::SwitchOn)),
        DriveState::SwitchedOn => Ok(Some(Command::EnableOperation)),
        // Leave quick stop through switch on disabled rather than transition 16, so that
        // enabling after a quick stop always runs the full, deliberate sequence.
        DriveState::QuickStopActive => Ok(Some(Command::DisableVoltage)),
        DriveState::NotReadyToSwitchOn | DriveState::FaultReactionActive | DriveState::Fault => {
            Err(state)
        }
    }
}

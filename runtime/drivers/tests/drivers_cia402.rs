//! CiA 402: statusword decoding (masks 0x4F / 0x6F), controlword commands and their decoding,
//! every transition of the power state machine, the host's path to operation enabled, and the
//! unit conversions (increments ↔ rad, rpm ↔ rad/s, per mille of rated torque ↔ N·m).

use DriveState as S;
use drivers::cia402::epos4::interpolation_period;
use drivers::cia402::state::{Command, DriveState, Statusword, next_command_to_enable, transition};
use drivers::cia402::units::{
    DriveUnits, Polarity, UnitError, nm_to_permille, permille_to_nm, rad_per_s_to_rpm,
    rpm_to_rad_per_s,
};
use std::f64::consts::{PI, TAU};
use std::time::Duration;

#[test]
fn statusword_decoding() {
    let cases = [
        (0x0000, S::NotReadyToSwitchOn),
        (0x0040, S::SwitchOnDisabled),
        (0x0250, S::SwitchOnDisabled), // extra bits (voltage, remote) do not matter
        (0x0021, S::ReadyToSwitchOn),
        (0x0031, S::ReadyToSwitchOn),
        (0x0023, S::SwitchedOn),
        (0x0027, S::OperationEnabled),
        (0x0237, S::OperationEnabled),
        (0x1637, S::OperationEnabled),
        (0x0007, S::QuickStopActive),
        (0x0017, S::QuickStopActive),
        (0x000F, S::FaultReactionActive),
        (0x001F, S::FaultReactionActive),
        (0x0008, S::Fault),
        (0x0218, S::Fault),
        (0x00A8, S::Fault), // warning bit set too
    ];
    for (word, state) in cases {
        assert_eq!(
            DriveState::from_statusword(word),
            Some(state),
            "{word:#06x}"
        );
    }
    // Patterns CiA 402 leaves undefined.
    for word in [0x0001, 0x0003, 0x0061, 0x0067] {
        assert_eq!(DriveState::from_statusword(word), None, "{word:#06x}");
    }
    for state in [
        S::NotReadyToSwitchOn,
        S::SwitchOnDisabled,
        S::ReadyToSwitchOn,
        S::SwitchedOn,
        S::OperationEnabled,
        S::QuickStopActive,
        S::FaultReactionActive,
        S::Fault,
    ] {
        assert_eq!(
            DriveState::from_statusword(state.statusword_bits()),
            Some(state)
        );
    }
    let sw = Statusword(0x0A97);
    assert!(
        sw.voltage_enabled()
            && sw.warning()
            && sw.remote()
            && !sw.target_reached()
            && sw.internal_limit_active()
    );
}

#[test]
fn controlword_commands_and_decoding() {
    let words = [
        (Command::Shutdown, 0x0006),
        (Command::SwitchOn, 0x0007),
        (Command::EnableOperation, 0x000F),
        (Command::DisableVoltage, 0x0000),
        (Command::QuickStop, 0x0002),
        (Command::FaultReset, 0x0080),
    ];
    for (command, word) in words {
        assert_eq!(command.controlword(), word);
        assert_eq!(Command::decode(0x0000, word), Some(command), "{word:#06x}");
    }
    // Don't-care bits (x in the CiA 402 table) do not change the command.
    assert_eq!(Command::decode(0, 0x0004), Some(Command::DisableVoltage)); // 0xxx xx0x
    assert_eq!(Command::decode(0, 0x000A), Some(Command::QuickStop)); // 0xxx x01x
    assert_eq!(Command::decode(0, 0x000E), Some(Command::Shutdown)); // 0xxx x110
    assert_eq!(Command::decode(0, 0x0107), Some(Command::SwitchOn)); // halt bit 8 ignored
    // Fault reset acts on the rising edge of bit 7 only.
    assert_eq!(Command::decode(0x0080, 0x0080), None);
    assert_eq!(Command::decode(0x0006, 0x0086), Some(Command::FaultReset));
}

#[test]
fn every_state_machine_transition() {
    let expected = [
        (
            S::SwitchOnDisabled,
            Command::Shutdown,
            Some(S::ReadyToSwitchOn),
        ), // 2
        (S::ReadyToSwitchOn, Command::SwitchOn, Some(S::SwitchedOn)), // 3
        (
            S::SwitchedOn,
            Command::EnableOperation,
            Some(S::OperationEnabled),
        ), // 4
        (S::OperationEnabled, Command::SwitchOn, Some(S::SwitchedOn)), // 5 (disable operation)
        (S::SwitchedOn, Command::Shutdown, Some(S::ReadyToSwitchOn)), // 6
        (
            S::ReadyToSwitchOn,
            Command::DisableVoltage,
            Some(S::SwitchOnDisabled),
        ), // 7
        (
            S::ReadyToSwitchOn,
            Command::QuickStop,
            Some(S::SwitchOnDisabled),
        ), // 7
        (
            S::OperationEnabled,
            Command::Shutdown,
            Some(S::ReadyToSwitchOn),
        ), // 8
        (
            S::OperationEnabled,
            Command::DisableVoltage,
            Some(S::SwitchOnDisabled),
        ), // 9
        (
            S::SwitchedOn,
            Command::DisableVoltage,
            Some(S::SwitchOnDisabled),
        ), // 10
        (S::SwitchedOn, Command::QuickStop, Some(S::SwitchOnDisabled)), // 10
        (
            S::OperationEnabled,
            Command::QuickStop,
            Some(S::QuickStopActive),
        ), // 11
        (
            S::QuickStopActive,
            Command::DisableVoltage,
            Some(S::SwitchOnDisabled),
        ), // 12
        (S::Fault, Command::FaultReset, Some(S::SwitchOnDisabled)),   // 15
        (
            S::ReadyToSwitchOn,
            Command::EnableOperation,
            Some(S::OperationEnabled),
        ), // 3 + 4
        // Commands that do nothing where they are given.
        (S::SwitchOnDisabled, Command::EnableOperation, None),
        (S::SwitchOnDisabled, Command::SwitchOn, None),
        (S::Fault, Command::Shutdown, None),
        (S::Fault, Command::EnableOperation, None),
        (S::FaultReactionActive, Command::FaultReset, None),
        (S::OperationEnabled, Command::FaultReset, None),
        (S::QuickStopActive, Command::Shutdown, None),
    ];
    for (from, command, to) in expected {
        assert_eq!(
            transition(from, command, 2),
            to,
            "{from:?} --{command:?}-->"
        );
    }
    // Transition 16 only with quick stop option codes 5..=8.
    assert_eq!(
        transition(S::QuickStopActive, Command::EnableOperation, 2),
        None
    );
    assert_eq!(
        transition(S::QuickStopActive, Command::EnableOperation, 6),
        Some(S::OperationEnabled)
    );
}

#[test]
fn host_path_to_operation_enabled() {
    let mut state = S::SwitchOnDisabled;
    let mut commands = Vec::new();
    while let Ok(Some(command)) = next_command_to_enable(state) {
        commands.push(command);
        state = transition(state, command, 2).unwrap();
    }
    assert_eq!(state, S::OperationEnabled);
    assert_eq!(
        commands,
        [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation
        ]
    );
    assert_eq!(
        next_command_to_enable(S::QuickStopActive),
        Ok(Some(Command::DisableVoltage))
    );
    assert_eq!(
        next_command_to_enable(S::Fault),
        Err(S::Fault),
        "a fault needs a deliberate reset"
    );
    assert_eq!(
        next_command_to_enable(S::FaultReactionActive),
        Err(S::FaultReactionActive)
    );
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn primitive_conversions() {
    assert!(close(rpm_to_rad_per_s(60.0), TAU, 1e-12));
    assert!(close(rad_per_s_to_rpm(PI), 30.0, 1e-12));
    // 250 ‰ of 200 mN·m is 50 mN·m.
    assert!(close(permille_to_nm(250.0, 200), 0.05, 1e-15));
    assert!(close(nm_to_permille(0.05, 200), 250.0, 1e-9));
}

#[test]
fn drive_unit_conversions() {
    // 4096 increments per motor turn, 100:1 gear, encoder reads 1000 at θ = 0, 100 mN·m rated.
    let u = DriveUnits::new(4096, 100.0, Polarity::Normal, 1000, 100).unwrap();
    // A quarter output turn is 25 motor turns = 102400 increments.
    assert!(close(
        u.position_from_increments(1000 + 102_400),
        PI / 2.0,
        1e-12
    ));
    assert_eq!(u.increments_from_position(PI / 2.0).unwrap(), 103_400);
    assert_eq!(
        u.increments_from_position(-PI / 2.0).unwrap(),
        1000 - 102_400
    );
    // 1000 motor rpm is 10 output rpm = 1.047 rad/s.
    assert!(close(u.velocity_from_rpm(1000), TAU / 6.0, 1e-12));
    assert_eq!(u.rpm_from_velocity(TAU / 6.0).unwrap(), 1000);
    // 500 ‰ of 100 mN·m at the motor is 0.05 N·m, ×100 at the output.
    assert!(close(u.torque_from_permille(500), 5.0, 1e-12));
    assert_eq!(u.permille_from_torque(5.0).unwrap(), 500);
    assert_eq!(u.permille_from_torque(-2.345).unwrap(), -235);
    // Limits: rounded so the drive never allows more than asked.
    assert_eq!(u.max_torque_permille(8.0).unwrap(), 800);
    assert_eq!(u.max_torque_permille(8.0099).unwrap(), 800);
    assert_eq!(u.max_motor_speed_rpm(5.0).unwrap(), 4774); // 5 rad/s · 100 · 60/2π = 4774.6
    let (lo, hi) = u.position_limits_increments(-1.5, 1.5).unwrap();
    assert!(u.position_from_increments(lo) >= -1.5 && u.position_from_increments(hi) <= 1.5);
    assert!(u.position_from_increments(lo - 1) < -1.5 && u.position_from_increments(hi + 1) > 1.5);

    // Reversed mounting: signs flip, position limits swap ends in increment space.
    let r = DriveUnits::new(4096, 100.0, Polarity::Reversed, 0, 100).unwrap();
    assert!(close(r.position_from_increments(102_400), -PI / 2.0, 1e-12));
    assert!(close(r.velocity_from_rpm(1000), -TAU / 6.0, 1e-12));
    assert!(close(r.torque_from_permille(500), -5.0, 1e-12));
    assert_eq!(r.permille_from_torque(5.0).unwrap(), -500);
    let (lo, hi) = r.position_limits_increments(-0.5, 1.0).unwrap();
    assert!(lo < hi);
    assert!(r.position_from_increments(lo) <= 1.0 && r.position_from_increments(hi) >= -0.5);
    assert!(r.position_from_increments(lo - 1) > 1.0 && r.position_from_increments(hi + 1) < -0.5);

    // Round trips over a range.
    for k in -50..=50 {
        let theta = k as f64 * 0.037;
        let inc = u.increments_from_position(theta).unwrap();
        assert!(close(
            u.position_from_increments(inc),
            theta,
            TAU / (4096.0 * 100.0) / 2.0 + 1e-12
        ));
    }
}

#[test]
fn unit_errors() {
    assert!(matches!(
        DriveUnits::new(0, 100.0, Polarity::Normal, 0, 100),
        Err(UnitError::NotPositive { .. })
    ));
    assert!(DriveUnits::new(4096, 0.0, Polarity::Normal, 0, 100).is_err());
    assert!(DriveUnits::new(4096, f64::NAN, Polarity::Normal, 0, 100).is_err());
    assert!(DriveUnits::new(4096, 100.0, Polarity::Normal, 0, 0).is_err());
    let u = DriveUnits::new(4096, 100.0, Polarity::Normal, 0, 100).unwrap();
    assert!(matches!(
        u.permille_from_torque(f64::NAN),
        Err(UnitError::NotFinite { .. })
    ));
    assert!(matches!(
        u.permille_from_torque(1e6),
        Err(UnitError::OutOfRange { .. })
    ));
    assert!(u.increments_from_position(1e9).is_err());
    assert!(u.rpm_from_velocity(f64::INFINITY).is_err());
    assert!(u.max_torque_permille(0.0).is_err());
    assert!(u.max_torque_permille(1e-6).is_err(), "below one per mille");
    assert!(u.max_motor_speed_rpm(-1.0).is_err());
    assert!(u.position_limits_increments(1.0, -1.0).is_err());
    let e = u.permille_from_torque(1e6).unwrap_err().to_string();
    assert!(e.contains("INTEGER16"), "{e}");
}

#[test]
fn interpolation_periods() {
    assert_eq!(
        interpolation_period(Duration::from_millis(1)),
        Some((1, -3))
    );
    assert_eq!(
        interpolation_period(Duration::from_micros(500)),
        Some((5, -4))
    );
    assert_eq!(
        interpolation_period(Duration::from_micros(2500)),
        Some((25, -4))
    );
    assert_eq!(
        interpolation_period(Duration::from_millis(4)),
        Some((4, -3))
    );
    assert_eq!(interpolation_period(Duration::from_micros(1234)), None);
    assert_eq!(interpolation_period(Duration::from_secs(1)), None);
}

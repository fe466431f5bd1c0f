//! `knee-rehab run`: without the `linux-can` feature it refuses clearly and exits non-zero; the
//! session arguments are checked the same way as `simulate`'s.

use std::process::Command;

fn knee_rehab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
        .args(args)
        .output()
        .expect("runs")
}

#[test]
fn run_without_hardware_support_says_so() {
    let out = knee_rehab(&[
        "run",
        "--can",
        "can0",
        "--imu",
        "/dev/i2c-1",
        "--dry-run",
        "--routine",
        "leg-raise",
        "--out",
        "/tmp/knee-rehab-run-test",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if cfg!(feature = "linux-can") {
        // With the feature, a machine without can0 fails the dry run, naming the interface.
        assert!(!out.status.success());
        assert!(stderr.contains("can0"), "{stderr}");
    } else {
        assert!(!out.status.success());
        assert!(stderr.contains("not compiled in"), "{stderr}");
    }
}

#[test]
fn run_refuses_simulator_faults() {
    let out = knee_rehab(&[
        "run",
        "--can",
        "can0",
        "--imu",
        "/dev/i2c-1",
        "--routine",
        "leg-raise",
        "--out",
        "/tmp/knee-rehab-run-test",
        "--fault",
        "spasm@3",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("simulator"));
}

//! `knee-rehab run` refuses to start a routine unless the device rests at its first pose: the
//! co-simulated device rests at the straight-leg raise's start, and a heel slide is asked for.
//! The refusal names the measured and the expected angles, and no drive has been enabled.

use runtime::drivers::cia402::DriveState;
use runtime::drivers::sim::NoDelay;
use runtime::hardware::HardwareConfig;
use runtime::hardware::backend::HardwareBackend;
use runtime::hardware::cosim::{CoSimDevices, SimHardware};
use runtime::hardware::links::share_i2c;
use runtime::hardware::run::{RunError, plan_session, run_session_on};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::PatientSpec;
use runtime::routine::TherapySettings;
use runtime::session::{Rig, SessionSpec};
use runtime::setup::{SetupTargets, place_patient};
use std::time::Duration;

#[test]
fn refuses_a_routine_that_does_not_start_where_the_device_rests() {
    let patient = PatientSpec::new(1.75, 75.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let model = GeneratedLeg::new(leg).unwrap();
    let resting = SessionSpec::new(TherapySettings::straight_leg_raise(30.0));
    let rig = Rig::new(model, GeneratedDevice::new(), &resting).unwrap();
    let plant = rig.world.plant().clone();
    let devices = CoSimDevices::new(&plant, 0.0, 1).unwrap();

    let asked = SessionSpec::new(TherapySettings::heel_slide(90.0));
    let plan = plan_session(model, GeneratedDevice::new(), &asked).unwrap();
    let config =
        HardwareConfig::for_session(&plan.limits, &[asked.sea; 2], Duration::from_millis(1))
            .unwrap();
    let bus = devices.bus.clone();
    let mut backend: SimHardware = HardwareBackend::connect(
        config,
        || Ok(bus.port()),
        share_i2c(devices.i2c()),
        [NoDelay; 2],
        devices.bus.clock(),
    )
    .unwrap();
    let clock = devices.bus.clock();
    let e = run_session_on(&mut backend, &model, plan, &asked, &clock).unwrap_err();
    println!("{e}");
    assert!(matches!(e, RunError::NotAtStartPose { .. }), "{e}");
    assert!(e.to_string().contains("move it to the start pose first"));
    for d in &devices.drives {
        assert_ne!(d.drive_state(), DriveState::OperationEnabled);
    }
}

#[test]
fn the_simulators_resting_start_is_within_the_start_tolerance() {
    // The device at rest under the leg's weight (the simulator's start) is close enough to the
    // routine's first pose for `run` to accept it.
    use runtime::hardware::run::START_POSE_TOLERANCE_DEG;
    let patient = PatientSpec::new(1.75, 75.0).build().unwrap();
    let (_, leg) = place_patient(&patient, &SetupTargets::default()).unwrap();
    let model = GeneratedLeg::new(leg).unwrap();
    for settings in [
        TherapySettings::straight_leg_raise(60.0),
        TherapySettings::heel_slide(120.0),
    ] {
        let exercise = settings.exercise;
        let spec = SessionSpec::new(settings);
        let rig = Rig::new(model, GeneratedDevice::new(), &spec).unwrap();
        let rest = rig.world.plant().state().qa;
        let plan = plan_session(model, GeneratedDevice::new(), &spec).unwrap();
        for (i, (r, s)) in rest.iter().zip(plan.start.q).enumerate() {
            let d = (r - s).abs().to_degrees();
            println!("{exercise:?} Q{}: rest {d:.2}° from the start pose", i + 1);
            assert!(d <= START_POSE_TOLERANCE_DEG, "{d}");
        }
    }
}

//! The device spec's drives and the runtime's series elastic actuator are one actuator: the
//! gear ratio, rotor inertia and spring stiffness written in `knee_5bar.toml` (which the leg
//! model extends) are those the controller and simulator use, so that changing one without the
//! other fails here rather than silently.

use model_spec::Expr;
use runtime::sea::SeaParameters;

#[test]
fn the_spec_drives_are_the_runtime_actuators() {
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    for spec in ["knee_5bar.toml", "knee_5bar_leg.toml"] {
        let path = model_spec::shipped_specs_dir().join(spec);
        let l = model_spec::load(&path).unwrap_or_else(|e| panic!("{}", e.render()));
        let values = l.parameter_values(&Default::default()).unwrap();
        for coordinate in ["Q1", "Q2"] {
            let j = l
                .joints
                .iter()
                .find(|j| j.coordinate == coordinate)
                .unwrap();
            let d = j
                .drive
                .as_ref()
                .unwrap_or_else(|| panic!("{spec}: {coordinate} has no drive"));
            let value = |e: &Expr| e.eval(&values);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
            assert!(
                close(value(&d.gear_ratio), sea.gear_ratio),
                "{spec} {coordinate}"
            );
            assert!(
                close(value(&d.rotor_inertia), sea.motor_inertia),
                "{spec} {coordinate}: rotor inertia {} vs the SEA's {}",
                value(&d.rotor_inertia),
                sea.motor_inertia
            );
            let k = d.stiffness.as_ref().map(value);
            assert_eq!(k, Some(sea.stiffness), "{spec} {coordinate}: series spring");
        }
    }
}

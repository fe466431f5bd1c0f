//! Parameter overrides (`eval --param`, `export`, `bench`) are held to the rules validation
//! applies to the spec's own values: `positive = true`, runtime ranges, a given mass positive,
//! a planar Izz not negative, a spatial tensor positive semidefinite and within the triangle
//! inequality. Each refusal names the parameter or body and the rule.

use model_spec::{ParamError, load, parse_str, shipped_specs_dir};
use std::collections::BTreeMap;

fn knee() -> model_spec::Linkage {
    load(&shipped_specs_dir().join("knee_5bar.toml")).expect("the shipped knee loads")
}

fn with(name: &str, value: f64) -> BTreeMap<String, f64> {
    BTreeMap::from([(name.to_string(), value)])
}

#[test]
fn a_positive_parameter_stays_positive() {
    let knee = knee();
    for (name, value) in [("m1", -1.0), ("J1", -1.0), ("L1", 0.0), ("L3", -0.2)] {
        let err = knee.parameter_values(&with(name, value)).unwrap_err();
        assert_eq!(
            err,
            ParamError::NotPositive {
                name: name.to_string(),
                value
            }
        );
        let text = err.to_string();
        assert!(text.contains(name) && text.contains("positive"), "{text}");
    }
    // The defaults and a sensible override pass.
    assert!(knee.parameter_values(&BTreeMap::new()).is_ok());
    assert_eq!(
        knee.parameter_values(&with("L1", 0.65)).unwrap()["L1"],
        0.65
    );
}

const PLANAR: &str = r#"
[model]
name = "bar"
description = "one bar"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81
unit = "m/s^2"

[parameters.m]
value = 1.0
unit = "kg"

[parameters.j]
value = 0.01
unit = "kg m^2"

[[bodies]]
name = "bar"
mass = "m"
com = [0.1, 0.0]
inertia = "j"

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "bar"
origin = [0.0, 0.0]
actuated = true
"#;

const SPATIAL: &str = r#"
[model]
name = "rod"
description = "one rod"
kind = "spatial"
gravity = [0.0, 0.0, "-g"]

[parameters.g]
value = 9.81
unit = "m/s^2"

[parameters.ixx]
value = 0.01
unit = "kg m^2"

[parameters.ixy]
value = 0.0
unit = "kg m^2"

[[bodies]]
name = "rod"
mass = 1.0
com = [0.1, 0.0, 0.0]
inertia = ["ixx", 0.01, 0.015, "ixy", 0.0, 0.0]

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "rod"
origin = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
actuated = true
"#;

fn body_problem(linkage: &model_spec::Linkage, name: &str, value: f64) -> String {
    match linkage.parameter_values(&with(name, value)) {
        Err(e @ ParamError::Body { .. }) => e.to_string(),
        other => panic!("{name} = {value}: expected a body refusal, got {other:?}"),
    }
}

#[test]
fn a_body_stays_a_real_body() {
    let bar = parse_str(PLANAR, "bar.toml").unwrap_or_else(|d| panic!("{d}"));
    let text = body_problem(&bar, "m", -1.0);
    assert!(
        text.contains("`bar`") && text.contains("mass would be -1"),
        "{text}"
    );
    let text = body_problem(&bar, "m", 0.0);
    assert!(text.contains("mass would be 0"), "{text}");
    let text = body_problem(&bar, "j", -0.5);
    assert!(text.contains("Izz would be -0.5"), "{text}");
    assert!(bar.parameter_values(&with("j", 0.0)).is_ok());

    let rod = parse_str(SPATIAL, "rod.toml").unwrap_or_else(|d| panic!("{d}"));
    // ixx = 0.05 > iyy + izz = 0.025: the triangle inequality fails.
    let text = body_problem(&rod, "ixx", 0.05);
    assert!(text.contains("triangle inequality"), "{text}");
    // A product of inertia larger than the moments: not positive semidefinite.
    let text = body_problem(&rod, "ixy", 0.02);
    assert!(text.contains("positive semidefinite"), "{text}");
    assert!(rod.parameter_values(&with("ixy", 0.001)).is_ok());
}

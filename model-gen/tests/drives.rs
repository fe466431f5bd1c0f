//! Drives and friction (`drive = { … }`, `armature = …`) against the independent numeric
//! Lagrangian of `crosscheck` (which adds the drive inertia to its own kinetic energy and the
//! friction to its own generalized forces): `eval`'s reduced dynamics, and the emitted Rust,
//! built offline in a scratch crate and run at states the numeric model assembled. The specs
//! are a spatial 3R arm with rigid drives on every joint (armature, reflected rotor inertia,
//! viscous and Coulomb friction) and a planar four-bar whose passive coupler joint has friction
//! and whose crank has a series elastic drive (rotor behind the spring: not in M).

mod scratch_crate;

use crosscheck::{NumericModel, StateSampler};
use model_gen::eval::{Acceleration, Evaluator};
use model_gen::mechanics::Model;
use scratch_crate::{SHOW, ScratchCrate, array, compare_shown};
use std::collections::BTreeMap;
use std::fmt::Write as _;

const ARM: &str = r#"
[model]
name = "driven_arm"
kind = "spatial"
gravity = [0.0, 0.0, "-g"]

[parameters.g]
value = 9.81
[parameters.G1]
value = -62.6111
doc = "PUMA 560 joint 1 gear ratio (Corke, Robotics Toolbox mdl_puma560)"
[parameters.Jm1]
value = 200e-6
unit = "kg m^2"

[[bodies]]
name = "base"
mass = 0
inertia = [0.18, 0.18, 0.35, 0.0, 0.0, 0.0]

[[bodies]]
name = "upper"
mass = 17.4
com = [0.3, 0.01, 0.05]
inertia = [0.13, 0.524, 0.539, 0.01, 0.0, 0.02]

[[bodies]]
name = "fore"
mass = 4.8
com = [0.2, 0.0, -0.01]
inertia = [0.066, 0.086, 0.03, 0.0, 0.001, 0.0]

[[joints]]
coordinate = "q1"
type = "revolute"
parent = "ground"
child = "base"
axis = [0.0, 0.0, 1.0]
actuated = true
drive = { gear_ratio = "G1", rotor_inertia = "Jm1", viscous = "G1^2 * 1.48e-3", coulomb = "abs(G1) * 0.415" }

[[joints]]
coordinate = "q2"
type = "revolute"
parent = "base"
child = "upper"
origin = [0.0, 0.0, 0.6]
rpy = ["pi / 2", 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
actuated = true
[joints.drive]
gear_ratio = 107.815
rotor_inertia = 200e-6
viscous = 9.5
coulomb = 13.6
coulomb_velocity = 0.05

[[joints]]
coordinate = "q3"
type = "revolute"
parent = "upper"
child = "fore"
origin = [0.4318, 0.0, 0.15]
axis = [0.0, 0.0, 1.0]
actuated = true
armature = 0.58
"#;

const FOUR_BAR: &str = r#"
[model]
name = "driven_four_bar"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81

[[bodies]]
name = "crank"
mass = 0.4
com = [0.05, 0.0]
inertia = 0.001
points = { tip = [0.1, 0.0] }

[[bodies]]
name = "coupler"
mass = 0.8
com = [0.15, 0.0]
inertia = 0.006
points = { tip = [0.3, 0.0] }

[[bodies]]
name = "rocker"
mass = 0.6
com = [0.1, 0.0]
inertia = 0.003
points = { tip = [0.2, 0.0] }

[[joints]]
coordinate = "a"
type = "revolute"
parent = "ground"
child = "crank"
actuated = true
limits = [-3.2, 3.2]
drive = { gear_ratio = 100, rotor_inertia = 5.46e-4, viscous = 0.3, stiffness = 800 }

[[joints]]
coordinate = "b"
type = "revolute"
parent = "crank"
child = "coupler"
origin = [0.1, 0.0]
drive = { viscous = 0.05, coulomb = 0.2 }

[[joints]]
coordinate = "c"
type = "revolute"
parent = "ground"
child = "rocker"
origin = [0.25, 0.0]
armature = 0.01

[[closures]]
name = "pin"
a = { body = "coupler", point = "tip" }
b = { body = "rocker", point = "tip" }
assembly_mode = "positive"
"#;

struct Case {
    stem: &'static str,
    text: &'static str,
}

const CASES: [Case; 2] = [
    Case {
        stem: "driven_arm",
        text: ARM,
    },
    Case {
        stem: "driven_four_bar",
        text: FOUR_BAR,
    },
];

/// Sampled states: full q, q̇_a, q̈_a, and τ for forward dynamics.
struct Sample {
    q: Vec<f64>,
    qd_a: Vec<f64>,
    qdd_a: Vec<f64>,
    tau: Vec<f64>,
}

fn samples(m: &NumericModel, seed: u64, count: usize) -> Vec<Sample> {
    let mut sampler = StateSampler::new(m, seed).expect("a sampler");
    (0..count)
        .map(|_| {
            let s = sampler.state().expect("a state");
            let na = m.na();
            Sample {
                q: s.q.as_slice().to_vec(),
                qd_a: s.qd_a.as_slice().to_vec(),
                qdd_a: sampler.vector(na, 2.0).as_slice().to_vec(),
                tau: sampler.vector(na, 5.0).as_slice().to_vec(),
            }
        })
        .collect()
}

fn worst(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |w, (x, y)| w.max((x - y).abs() / scale))
}

fn linkage(case: &Case) -> model_spec::Linkage {
    model_spec::parse_str(case.text, &format!("{}.toml", case.stem))
        .unwrap_or_else(|d| panic!("{d}"))
}

#[test]
fn drives_parse_with_their_defaults_and_rules() {
    let l = linkage(&CASES[0]);
    let d = l.joints[0].drive.as_ref().expect("q1 has a drive");
    assert_eq!(d.coulomb_velocity, model_spec::Expr::Num(0.01));
    let q3 = l.joints[2].drive.as_ref().expect("armature shorthand");
    assert_eq!(q3.armature, model_spec::Expr::Num(0.58));
    assert_eq!(q3.gear_ratio, model_spec::Expr::Num(1.0));
    // Written back and read again: the same linkage.
    let mut again = model_spec::parse_str(&model_spec::to_toml(&l), "again.toml").unwrap();
    again.source = l.source.clone();
    assert_eq!(again, l);
    // PUMA 560 joint 1: G² J_m = 62.6111² · 200e-6 = 0.784 kg m² on M's diagonal.
    let m = NumericModel::new(&l, &BTreeMap::new()).unwrap();
    assert!(
        (m.drives[0].inertia - 0.78403).abs() < 1e-4,
        "{:?}",
        m.drives[0]
    );
    // Behind a spring the rotor is not the link's.
    let f = NumericModel::new(&linkage(&CASES[1]), &BTreeMap::new()).unwrap();
    assert_eq!(f.drives[0].inertia, 0.0);

    for (bad, message) in [
        ("viscous = \"G1^2 * 1.48e-3\"", "viscous = -1"),
        ("coulomb = \"abs(G1) * 0.415\"", "coulomb_velocity = 0"),
        ("rotor_inertia = \"Jm1\"", "rotor_inertia = -1e-6"),
        ("gear_ratio = \"G1\"", "gear_ratio = 0"),
    ] {
        let text = ARM.replacen(bad, message, 1);
        assert_ne!(text, ARM);
        let d = model_spec::parse_str(&text, "bad.toml").expect_err(message);
        assert_eq!(d.len(), 1, "{d}");
        let key = message.split(' ').next().unwrap();
        assert!(d.items[0].message.contains(key), "{d}");
        let line = text.lines().position(|l| l.contains(message)).unwrap() + 1;
        assert_eq!(d.items[0].line, line, "{d}");
    }
    let both = ARM.replacen(
        "armature = 0.58",
        "armature = 0.58\ndrive = { viscous = 1 }",
        1,
    );
    let d = model_spec::parse_str(&both, "both.toml").expect_err("both");
    assert!(d.items[0].message.contains("both `armature`"), "{d}");
    let typo = ARM.replacen("coulomb_velocity = 0.05", "coulomb_speed = 0.05", 1);
    let d = model_spec::parse_str(&typo, "typo.toml").expect_err("typo");
    assert!(d.render().contains("coulomb_speed"), "{d}");
    // An override is held to the drive's rules too.
    let mut over = BTreeMap::new();
    over.insert("Jm1".to_string(), -1.0);
    let e = l
        .parameter_values(&over)
        .expect_err("a negative rotor inertia");
    assert!(e.to_string().contains("rotor_inertia"), "{e}");
}

#[test]
fn massless_bodies_are_allowed_where_something_still_moves() {
    // The arm's base has no mass (as in the PUMA 560 model) but an inertia about its axis.
    assert!(model_spec::parse_str(ARM, "arm.toml").is_ok());
    // A chain whose last joint moves nothing with mass or inertia: M would be singular.
    let tip = ARM.replacen(
        "mass = 4.8\ncom = [0.2, 0.0, -0.01]\ninertia = [0.066, 0.086, 0.03, 0.0, 0.001, 0.0]",
        "mass = 0\ninertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        1,
    );
    let no_drive = tip.replacen("armature = 0.58", "", 1);
    let d = model_spec::parse_str(&no_drive, "tip.toml").expect_err("massless tip");
    assert!(d.items[0].message.contains("moves only massless"), "{d}");
    // With a drive inertia on that joint it is a model again.
    assert!(model_spec::parse_str(&tip, "tip.toml").is_ok());
    // A massless body is written `mass = 0`; an expression that comes to zero is an error.
    let zero = ARM.replacen("mass = 17.4", "mass = \"g - 9.81\"", 1);
    assert!(model_spec::parse_str(&zero, "zero.toml").is_err());
}

#[test]
fn eval_matches_the_numeric_lagrangian_with_drives() {
    for (k, case) in CASES.iter().enumerate() {
        let l = linkage(case);
        let model = Model::derive(&l).unwrap();
        let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
        let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
        let na = num.na();
        let mut w: f64 = 0.0;
        let mut friction_seen: f64 = 0.0;
        for s in samples(&num, 40 + k as u64, 20) {
            let e = ev
                .evaluate_with(&s.q[..na], &s.qd_a, Acceleration::Given(&s.qdd_a))
                .unwrap();
            let tau = num.inverse_dynamics(&s.q, &s.qd_a, &s.qdd_a).unwrap();
            w = w.max(worst(e.tau.as_ref().unwrap(), tau.as_slice()));
            let r = num.reduced_dynamics(&s.q, &s.qd_a).unwrap();
            w = w.max(worst(&e.bias, r.bias.as_slice()));
            w = w.max(worst(
                e.mass_matrix.to_nested().concat().as_slice(),
                r.mass.transpose().as_slice(),
            ));
            let qd = num.velocities(&s.q, &s.qd_a).unwrap();
            let f = num.friction(qd.as_slice());
            w = w.max(worst(&e.tree_friction, f.as_slice()));
            friction_seen = friction_seen.max(f.amax());
            let fd = ev
                .evaluate_with(&s.q[..na], &s.qd_a, Acceleration::Forces(&s.tau))
                .unwrap();
            let qdd = num.forward_dynamics(&s.q, &s.qd_a, &s.tau).unwrap();
            w = w.max(worst(fd.qdd.as_ref().unwrap(), qdd.as_slice()));
        }
        assert!(friction_seen > 0.01, "{}: no friction exercised", case.stem);
        assert!(w < 1e-10, "{}: eval vs numeric, worst {w:e}", case.stem);
    }
}

#[test]
fn emitted_code_matches_the_numeric_lagrangian_with_drives() {
    let scratch = ScratchCrate::new("drives-scratch");
    let mut main = String::from(SHOW);
    let mut expected: Vec<(String, Vec<f64>)> = Vec::new();
    let mut body = String::new();
    for (k, case) in CASES.iter().enumerate() {
        let l = linkage(case);
        let model = Model::derive(&l).unwrap();
        let code = model_gen::emit::rust::generate(&model).unwrap();
        scratch.write(&format!("src/{}.rs", case.stem), &code);
        let _ = writeln!(main, "mod {};", case.stem);
        let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
        for (i, s) in samples(&num, 70 + k as u64, 8).iter().enumerate() {
            let m = case.stem;
            let _ = writeln!(
                body,
                "{{ use {m}::*; let p = Params::default(); let q = {}; let qd_a = {}; let qdd_a = {}; let tau = {};\n\
                 show(\"{m}/{i}/id\", &inverse_dynamics(&p, &q, &qd_a, &qdd_a).unwrap());\n\
                 show(\"{m}/{i}/fd\", &forward_dynamics(&p, &q, &qd_a, &tau).unwrap());\n\
                 show(\"{m}/{i}/lambda\", &constraint_forces(&p, &q, &qd_a, &qdd_a).unwrap());\n\
                 show(\"{m}/{i}/m\", &mass_matrix(&p, &q).concat());\n\
                 show(\"{m}/{i}/f\", &joint_friction(&p, &q, &full_velocity(&p, &q, &qd_a).unwrap())); }}",
                array(&s.q),
                array(&s.qd_a),
                array(&s.qdd_a),
                array(&s.tau)
            );
            let id = num.inverse_dynamics(&s.q, &s.qd_a, &s.qdd_a).unwrap();
            expected.push((format!("{m}/{i}/id"), id.as_slice().to_vec()));
            let fd = num.forward_dynamics(&s.q, &s.qd_a, &s.tau).unwrap();
            expected.push((format!("{m}/{i}/fd"), fd.as_slice().to_vec()));
            let sol = num.constraint_forces(&s.q, &s.qd_a, id.as_slice()).unwrap();
            expected.push((format!("{m}/{i}/lambda"), sol.lambda.as_slice().to_vec()));
            let mass = num.mass_matrix(&s.q).unwrap();
            expected.push((format!("{m}/{i}/m"), mass.transpose().as_slice().to_vec()));
            let qd = num.velocities(&s.q, &s.qd_a).unwrap();
            expected.push((
                format!("{m}/{i}/f"),
                num.friction(qd.as_slice()).as_slice().to_vec(),
            ));
        }
    }
    let _ = writeln!(main, "fn main() {{\n{body}\n}}");
    scratch.write("src/main.rs", &main);
    let w = compare_shown(&scratch.run_ok(), &expected, 1e-10, worst);
    eprintln!("drives: emitted code vs numeric Lagrangian, worst relative {w:e}");
}

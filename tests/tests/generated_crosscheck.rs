//! The generated code of every shipped spec against the independent numeric Lagrangian
//! (`crosscheck::NumericModel`), at 1000 random consistent states per spec on the default
//! assembly branch (issue 3 §5): loop forward kinematics, tree and reduced dynamics, inverse and
//! forward dynamics, constraint forces, closures, task points, inverse kinematics, and the
//! identities (M SPD, Ṁ − 2C skew, power balance) on the generated values. Errors are
//! per-entry |a − b| / max(1, |b|) against the numeric value b (bound 1e-9); the norm-relative
//! error ‖a − b‖∞ / ‖b‖∞ is printed alongside.
//!
//! `cargo test -p crosscheck --test generated_crosscheck -- --nocapture` prints the tables.

mod generated_support;

use crosscheck::{Acceptance, StateSampler};
use generated_support::checks::{Chain, KNEE_CHAINS, KNEE_LEG_CHAINS, PENDULUM_CHAINS};
use generated_support::checks::{Options, assembly_modes, check_structure, crosscheck};
use generated_support::{ModelError, Table, adapter, adapter_of, numeric, shipped};
use std::collections::BTreeMap;

/// Random consistent states per spec.
const STATES: usize = 1000;
/// States of the wider sampling (closer to singularities, beyond the passive limits).
const WIDE_STATES: usize = 300;
const WIDE: Acceptance = Acceptance {
    min_transmission: 0.05,
    passive_limits: false,
};
/// Sampled configurations at which every assembly mode combination is solved.
const MODE_STATES: usize = 100;

/// Specs whose generated `passive_coordinates_in` ignores the requested assembly modes (a
/// generator bug, reported): the Newton loop solve converges to the guess's branch, whatever
/// `modes` says, and returns it as if it were the requested one. Checked both ways.
const IGNORES_ASSEMBLY_MODES: &[&str] = &[];

fn run(name: &str, seed: u64, chains: &[Chain]) {
    let generated = adapter_of(name);
    let generated = generated.as_ref();
    assert_eq!(generated.name(), name, "the adapter of {name}");
    let num = numeric(generated.name(), &BTreeMap::new());
    let mut table = Table::new(generated.name());
    check_structure(generated, &num, &mut table);
    let mut sampler = StateSampler::new(&num, seed).unwrap();
    let options = Options {
        states: STATES,
        chains,
        any_turn: false,
    };
    crosscheck(generated, &num, &mut sampler, &options, &mut table);
    if generated.nl() > 0 {
        let known = IGNORES_ASSEMBLY_MODES.contains(&generated.name());
        let wrong = assembly_modes(
            generated,
            &num,
            &mut sampler,
            MODE_STATES,
            known,
            &mut table,
        );
        if known {
            eprintln!(
                "{}: KNOWN DISCREPANCY: {wrong} loop solutions in a mode other than the requested one",
                generated.name()
            );
            assert!(
                wrong > 0,
                "{} now respects the requested assembly modes: remove it from IGNORES_ASSEMBLY_MODES",
                generated.name()
            );
        }
    }
    table.assert_within();

    // Closer to the parallel singularities (transmission down to 0.05) and with the passive
    // coordinates free to leave their limits: the conditioning worsens, the bound stays.
    if generated.nc() > 0 {
        let mut table = Table::new(&format!(
            "{} (transmission >= {}, passive limits ignored)",
            generated.name(),
            WIDE.min_transmission
        ));
        let mut sampler = StateSampler::with_acceptance(&num, seed + 1000, WIDE).unwrap();
        let options = Options {
            states: WIDE_STATES,
            chains,
            any_turn: true,
        };
        crosscheck(generated, &num, &mut sampler, &options, &mut table);
        table.assert_within();
    }
}

/// One test per spec: `spec: seed, chain table;`.
macro_rules! crosscheck_tests {
    ($($spec:ident: $seed:expr, $chains:expr;)*) => {
        $(
            #[test]
            fn $spec() {
                run(stringify!($spec), $seed, $chains);
            }
        )*
        const COVERED: &[&str] = &[$(stringify!($spec)),*];
    };
}

crosscheck_tests! {
    knee_5bar: 31, KNEE_CHAINS;
    knee_5bar_leg: 32, KNEE_LEG_CHAINS;
    double_pendulum: 33, PENDULUM_CHAINS;
    four_bar: 34, &[];
    slider_crank: 35, &[];
    serial_chain_7: 36, &[];
    spatial_arm: 37, &[];
    ur5: 38, &[];
}

/// Every spec the `generated` crate ships (`generated::SPECS`, which are the spec files) has an
/// adapter and a cross-check, and the adapter table and the tests list nothing else.
#[test]
fn every_shipped_spec_is_covered() {
    let mut stems: Vec<String> = model_spec::shipped_specs()
        .iter()
        .map(|path| {
            path.file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string()
        })
        .collect();
    stems.sort();
    assert_eq!(
        stems,
        generated::SPECS,
        "generated::SPECS vs the spec files"
    );
    for name in generated::SPECS {
        let adapter = adapter::by_name(name)
            .unwrap_or_else(|| panic!("shipped spec {name} has no adapter (`shipped!` table)"));
        assert_eq!(adapter.name(), name, "the adapter listed as {name}");
        assert!(
            COVERED.contains(&name),
            "shipped spec {name} has no generated cross-check"
        );
    }
    let mut adapted: Vec<&str> = adapter::SHIPPED.iter().map(|(name, _)| *name).collect();
    adapted.sort();
    assert_eq!(
        adapted,
        generated::SPECS,
        "the adapter table vs generated::SPECS"
    );
    let mut covered = COVERED.to_vec();
    covered.sort();
    assert_eq!(
        covered,
        generated::SPECS,
        "the cross-checks vs generated::SPECS"
    );
    assert_eq!(shipped().len(), generated::SPECS.len());
}

/// Functions that (a generator bug, reported) answer a NaN input with `Ok` carrying NaN (they
/// do not check their inputs or outputs), or with `Singular { measure: NaN }` (the pivoting
/// solve's scale uses `f64::max`, which skips NaN, so a NaN matrix passes its finiteness check).
const NAN_LEAKS: &[&str] = &[];

/// Non-finite inputs are `NonFinite`, unreachable targets `Unreachable` with a negative
/// measure; a `Result` never carries a NaN.
#[test]
fn bad_input_is_an_error_never_nan() {
    let mut violations = Vec::new();
    for generated in shipped() {
        let name = generated.name();
        let (n, na) = (generated.n(), generated.na());
        let num = numeric(name, &BTreeMap::new());
        let mut sampler = StateSampler::new(&num, 5).unwrap();
        let q = sampler.configuration().unwrap();
        let qs = q.as_slice();
        let zero = vec![0.0; na];
        let mut nan_q = q.clone();
        nan_q[n - 1] = f64::NAN;
        let mut nan_a = zero.clone();
        nan_a[0] = f64::NAN;
        let mut finite =
            |what: &str, r: Result<nalgebra::DVector<f64>, ModelError>, must_fail: bool| match r {
                Ok(v) => {
                    if must_fail {
                        violations.push(format!("{name}: {what} accepted a NaN input: Ok({v:?})"));
                    } else if !v.iter().all(|x| x.is_finite()) {
                        violations.push(format!("{name}: {what} returned Ok with NaN: {v:?}"));
                    }
                }
                Err(ModelError::NonFinite) => {}
                Err(e) => violations.push(format!("{name}: {what}: {e:?}, expected NonFinite")),
            };
        finite(
            "reduced_dynamics(NaN q)",
            generated
                .reduced_dynamics(nan_q.as_slice(), &zero)
                .map(|r| r.bias),
            true,
        );
        finite(
            "reduced_dynamics(NaN qd_a)",
            generated.reduced_dynamics(qs, &nan_a).map(|r| r.bias),
            true,
        );
        finite(
            "inverse_dynamics(NaN qdd_a)",
            generated.inverse_dynamics(qs, &zero, &nan_a),
            true,
        );
        finite(
            "forward_dynamics(NaN tau)",
            generated.forward_dynamics(qs, &zero, &nan_a),
            true,
        );
        finite(
            "forward_dynamics(NaN q)",
            generated.forward_dynamics(nan_q.as_slice(), &zero, &zero),
            true,
        );
        finite(
            "constraint_forces(NaN qdd_a)",
            generated.constraint_forces(qs, &zero, &nan_a),
            true,
        );
        finite(
            "passive_coordinates(NaN qa)",
            generated.passive_coordinates(&nan_a, qs),
            true,
        );
        finite(
            "passive_coordinates(NaN guess)",
            generated.passive_coordinates(&qs[..na], nan_q.as_slice()),
            generated.nc() > 0,
        );
        finite(
            "velocity_map(NaN q)",
            generated
                .velocity_map(nan_q.as_slice())
                .map(|s| nalgebra::DVector::from_column_slice(s.as_slice())),
            false,
        );
        finite(
            "full_velocity(NaN qd_a)",
            generated.full_velocity(qs, &nan_a),
            false,
        );
        finite(
            "acceleration_bias(NaN qd_a)",
            generated.acceleration_bias(qs, &nan_a),
            false,
        );
        for k in 0..generated.task_names().len() {
            finite(
                "task Jacobian (NaN q)",
                generated
                    .task_jacobian(k, nan_q.as_slice())
                    .map(|j| nalgebra::DVector::from_column_slice(j.as_slice())),
                false,
            );
            finite(
                "task Jdot qd_a (NaN qd_a)",
                generated.task_jdot_qd(k, qs, &nan_a),
                false,
            );
        }
        if let Some(ik) = generated.ik() {
            let modes = &ik.default_modes;
            assert_eq!(
                generated.inverse_kinematics(&[f64::NAN, 0.0], modes),
                Err(ModelError::NonFinite),
                "{name}: IK of a NaN target"
            );
            let far = 10.0 * num.length_scale;
            match generated.inverse_kinematics(&[far, -far], modes) {
                Err(ModelError::Unreachable { measure }) => assert!(measure < 0.0),
                other => panic!("{name}: IK of an unreachable target: {other:?}"),
            }
            // The origin of the proximal joint (the chain folded onto itself is out of reach
            // for unequal links, a singular circle intersection for equal ones).
            match generated.inverse_kinematics(&[0.0, 0.0], modes) {
                Ok(v) => assert!(v.iter().all(|x| x.is_finite())),
                Err(ModelError::Unreachable { measure }) => assert!(measure < 0.0),
                Err(ModelError::Singular { .. }) => {}
                Err(e) => panic!("{name}: IK at the base: {e:?}"),
            }
        }

        // Loop forward kinematics from arbitrary actuated coordinates (beyond the limits) and
        // guesses: closed configurations or a clear error.
        if generated.nc() > 0 {
            let (mut ok, mut unreachable, mut other) = (0, 0, 0);
            for _ in 0..2000 {
                let qa = sampler.vector(na, std::f64::consts::PI);
                let guess = sampler.vector(n, std::f64::consts::PI);
                match generated.passive_coordinates(qa.as_slice(), guess.as_slice()) {
                    Ok(qp) => {
                        assert!(qp.iter().all(|x| x.is_finite()));
                        let r = generated.closure_residual(qp.as_slice()).amax();
                        assert!(
                            r <= 1e-12 * num.length_scale,
                            "{name}: passive_coordinates({qa}) closes to {r:e} only"
                        );
                        ok += 1;
                    }
                    Err(ModelError::Unreachable { measure }) => {
                        assert!(measure < 0.0);
                        unreachable += 1;
                    }
                    Err(ModelError::Singular { measure }) => {
                        assert!(measure.is_finite());
                        other += 1;
                    }
                    Err(ModelError::NotConverged { residual }) => {
                        assert!(residual.is_finite() && residual > 0.0);
                        other += 1;
                    }
                    // A Newton loop that converged from the guess into the other mode.
                    Err(ModelError::WrongAssembly { measure }) => {
                        assert!(measure.is_finite());
                        other += 1;
                    }
                    Err(e) => panic!("{name}: passive_coordinates({qa}): {e:?}"),
                }
            }
            eprintln!(
                "{name}: arbitrary actuated coordinates: {ok} closed, {unreachable} unreachable, {other} singular or not converged"
            );
        }
    }
    // Known generator bugs (reported to the lead), checked both ways so the list cannot go
    // stale: a violation by an unlisted function fails, and so does a listed function that no
    // longer violates.
    let mut unexpected = Vec::new();
    for v in &violations {
        let known = NAN_LEAKS.iter().any(|f| v.contains(&format!(": {f}")));
        eprintln!("  {} {v}", if known { "known:" } else { "NEW:  " });
        if !known {
            unexpected.push(v.clone());
        }
    }
    assert!(
        unexpected.is_empty(),
        "{} unexpected violations: {unexpected:?}",
        unexpected.len()
    );
    for f in NAN_LEAKS {
        assert!(
            violations.iter().any(|v| v.contains(&format!(": {f}"))),
            "{f} no longer leaks NaN: remove it from NAN_LEAKS"
        );
    }
}

/// Sets the runtime parameter `name` of the leg's generated `Params`.
fn set(p: &mut generated::knee_5bar_leg::Params, name: &str, v: f64) {
    match name {
        "x" => p.x = v,
        "hip_y" => p.hip_y = v,
        "thigh_length" => p.thigh_length = v,
        "shank_length" => p.shank_length = v,
        "thigh_mass" => p.thigh_mass = v,
        "shank_mass" => p.shank_mass = v,
        "thigh_com" => p.thigh_com = v,
        "shank_com" => p.shank_com = v,
        "thigh_inertia" => p.thigh_inertia = v,
        "shank_inertia" => p.shank_inertia = v,
        other => panic!("knee_5bar_leg: runtime parameter {other} has no Params field here"),
    }
}

/// `Params::check` accepts every runtime parameter across its spec range and refuses values
/// beyond it and non-finite ones, naming the parameter by its index in `PARAMETERS`; the
/// defaults are the spec's.
#[test]
fn runtime_parameters_are_checked() {
    use generated::knee_5bar_leg as leg;
    use model_spec::ParamKind;
    let linkage = generated_support::linkage("knee_5bar_leg");
    let mut runtime = 0;
    for parameter in &linkage.parameters {
        let ParamKind::Runtime { default, min, max } = parameter.kind else {
            continue;
        };
        runtime += 1;
        let name = parameter.name.as_str();
        let index = leg::PARAMETERS
            .iter()
            .position(|p| *p == name)
            .unwrap_or_else(|| panic!("{name} not in PARAMETERS"));
        assert_eq!(
            leg::Params::default().values()[index],
            default,
            "{name} default"
        );
        for v in [min, max, 0.5 * (min + max)] {
            let mut p = leg::Params::default();
            set(&mut p, name, v);
            assert_eq!(p.check(), Ok(()), "{name} = {v} is within [{min}, {max}]");
        }
        let span = max - min;
        for v in [
            min - 1e-6 * span,
            max + 1e-6 * span,
            f64::INFINITY,
            f64::NAN,
        ] {
            let mut p = leg::Params::default();
            set(&mut p, name, v);
            match p.check() {
                Err(leg::ModelError::ParameterOutOfRange { index: i, value }) => {
                    assert_eq!(i, index, "{name} = {v}: index");
                    assert!(
                        value == v || (v.is_nan() && value.is_nan()),
                        "{name}: value"
                    );
                }
                other => panic!("{name} = {v} outside [{min}, {max}]: {other:?}"),
            }
        }
    }
    assert_eq!(runtime, 10, "the leg's runtime parameters");
}

/// The comparison can fail: a generated model whose shank centre of mass is off by 1 µm
/// (against the numeric reference at the defaults) breaks the 1e-9 bound of the dynamics, while
/// its kinematics still agree.
#[test]
fn a_one_micron_parameter_error_is_caught() {
    let defaults = generated::knee_5bar_leg::Params::default();
    let perturbed = adapter::knee_5bar_leg(generated::knee_5bar_leg::Params {
        shank_com: defaults.shank_com + 1e-6,
        ..defaults
    });
    let num = numeric("knee_5bar_leg", &BTreeMap::new());
    let mut sampler = StateSampler::new(&num, 77).unwrap();
    let mut table = Table::new("knee_5bar_leg with shank_com + 1 um");
    let options = Options {
        states: 20,
        chains: KNEE_LEG_CHAINS,
        any_turn: false,
    };
    crosscheck(&perturbed, &num, &mut sampler, &options, &mut table);
    let violations = table.violations();
    eprintln!("caught: {violations:?}");
    for what in ["M (tree)", "G (tree)", "tau (inverse dynamics)", "lambda"] {
        assert!(
            violations.iter().any(|v| v.starts_with(what)),
            "{what} did not notice the perturbation"
        );
    }
    assert!(
        !violations
            .iter()
            .any(|v| v.starts_with("foot position") || v.starts_with("passive coordinates")),
        "kinematics should not depend on the shank's centre of mass: {violations:?}"
    );
}

//! Property test across patients for the knee with the leg: for random heights 1.40–1.90 m and
//! body-mass indices 18–30, the leg's runtime parameters from Winter's Dempster table (computed
//! here: crosscheck must not depend on `runtime`), set both in the generated `Params` and as
//! overrides of the numeric reference, and the generated code compared with the numeric
//! reference at random consistent states (every check of `generated_crosscheck`, IK included).
//! The set-up offset x stays at the spec default (0.5825 m), which keeps the routines reachable
//! for every height (tests/tests/device_geometry.rs).
//!
//! `cargo test -p crosscheck --test generated_patients -- --nocapture` prints the worst errors
//! over all patients.

mod generated_support;

use crosscheck::StateSampler;
use generated::knee_5bar_leg as leg;
use generated_support::adapter;
use generated_support::checks::{KNEE_LEG_CHAINS, Options, check_structure, crosscheck};
use generated_support::{Table, numeric};
use proptest::test_runner::{Config, TestCaseError, TestRng, TestRunner};
use std::cell::RefCell;
use std::collections::BTreeMap;

/// Patients drawn.
const CASES: u32 = 64;
/// Random consistent states per patient.
const STATES: usize = 40;

/// Winter (2009) / Dempster segment parameters of a patient of `height` m and `mass` kg: the
/// thigh 0.245 H, 10.0 % of the mass, COM at 0.433 of its length from the hip, radius of
/// gyration 0.323 of its length; the shank with the foot, knee to heel 0.285 H (leg 0.246 H +
/// ankle height 0.039 H), 6.1 %, COM at 0.606 of the leg length 0.246 H from the knee, radius
/// of gyration 0.416 of it; I = m (r_g L)².
fn patient(height: f64, mass: f64, x: f64) -> (BTreeMap<String, f64>, leg::Params) {
    let thigh_length = 0.245 * height;
    let thigh_mass = 0.100 * mass;
    let leg_length = 0.246 * height;
    let shank_mass = 0.061 * mass;
    let params = leg::Params {
        x,
        hip_y: leg::Params::default().hip_y,
        thigh_length,
        shank_length: 0.285 * height,
        thigh_mass,
        shank_mass,
        thigh_com: 0.433 * thigh_length,
        shank_com: 0.606 * leg_length,
        thigh_inertia: thigh_mass * (0.323 * thigh_length).powi(2),
        shank_inertia: shank_mass * (0.416 * leg_length).powi(2),
    };
    let overrides = BTreeMap::from([
        ("x".to_string(), params.x),
        ("hip_y".to_string(), params.hip_y),
        ("thigh_length".to_string(), params.thigh_length),
        ("shank_length".to_string(), params.shank_length),
        ("thigh_mass".to_string(), params.thigh_mass),
        ("shank_mass".to_string(), params.shank_mass),
        ("thigh_com".to_string(), params.thigh_com),
        ("shank_com".to_string(), params.shank_com),
        ("thigh_inertia".to_string(), params.thigh_inertia),
        ("shank_inertia".to_string(), params.shank_inertia),
    ]);
    (overrides, params)
}

#[test]
fn the_default_patient_is_the_spec_default() {
    // The spec's defaults are a 1.70 m, 65 kg patient; its inertias are rounded differently
    // (0.1179 and 0.1197 kg m² against 0.11764 and 0.12000 from the formulas), so only the
    // lengths, masses and centres of mass are compared exactly.
    let (_, p) = patient(1.70, 65.0, 0.5825);
    let d = leg::Params::default();
    for (a, b) in [
        (p.x, d.x),
        (p.thigh_length, d.thigh_length),
        (p.shank_length, d.shank_length),
        (p.thigh_mass, d.thigh_mass),
        (p.shank_mass, d.shank_mass),
        (p.thigh_com, d.thigh_com),
        (p.shank_com, d.shank_com),
    ] {
        assert!((a - b).abs() < 5e-5, "{a} vs the spec default {b}");
    }
    for (a, b) in [
        (p.thigh_inertia, d.thigh_inertia),
        (p.shank_inertia, d.shank_inertia),
    ] {
        assert!((a - b).abs() / b < 5e-3, "{a} vs the spec default {b}");
    }
}

#[test]
fn generated_matches_numeric_across_patients() {
    let config = Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = TestRunner::new_with_rng(
        config.clone(),
        TestRng::deterministic_rng(config.rng_algorithm),
    );
    let all = RefCell::new(Table::new(
        "knee_5bar_leg across patients 1.40-1.90 m, BMI 18-30",
    ));
    let heights = RefCell::new((f64::INFINITY, f64::NEG_INFINITY));
    let result = runner.run(
        &(1.40f64..=1.90, 18.0f64..=30.0, proptest::num::u64::ANY),
        |(height, bmi, seed)| {
            let (overrides, params) = patient(height, bmi * height * height, 0.5825);
            params.check().map_err(|e| {
                TestCaseError::fail(format!("H = {height} m, BMI {bmi}: Params::check: {e:?}"))
            })?;
            let num = numeric("knee_5bar_leg", &overrides);
            let generated = adapter::knee_5bar_leg(params);
            let mut table = Table::new("patient");
            check_structure(&generated, &num, &mut table);
            let mut sampler = StateSampler::new(&num, seed).map_err(|e| {
                TestCaseError::fail(format!("H = {height} m, BMI {bmi}: no state: {e}"))
            })?;
            let options = Options {
                states: STATES,
                chains: KNEE_LEG_CHAINS,
                any_turn: false,
            };
            crosscheck(&generated, &num, &mut sampler, &options, &mut table);
            let violations = table.violations();
            all.borrow_mut().merge(&table);
            let mut h = heights.borrow_mut();
            *h = (h.0.min(height), h.1.max(height));
            if violations.is_empty() {
                Ok(())
            } else {
                Err(TestCaseError::fail(format!(
                    "H = {height} m, BMI {bmi}, seed {seed}: {}",
                    violations.join("; ")
                )))
            }
        },
    );
    let (lo, hi) = *heights.borrow();
    eprintln!("heights drawn: {lo:.3}-{hi:.3} m");
    all.borrow().assert_within();
    if let Err(e) = result {
        panic!("{e}");
    }
}

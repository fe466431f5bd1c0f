//! Validates the numeric reference itself, against things that do not depend on it: the
//! textbook double pendulum, identities of Lagrangian mechanics, independent routes to the
//! same quantity, finite differences on the constraint manifold, and energy conservation and
//! power balance of RK4 simulations.

mod common;

use common::checks::{BOUNDS, LOWER, Motion, check_properties, energy_run};
use common::fixtures::{self, PENDULUM};
use crosscheck::{Acceptance, Error, NumericModel, StateSampler};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use std::collections::BTreeMap;

fn model(linkage: &model_spec::Linkage) -> NumericModel {
    NumericModel::new(linkage, &BTreeMap::new()).unwrap()
}

/// Spong's closed form (relative second angle, angles from +x, gravity −y).
fn textbook(
    p: fixtures::PendulumValues,
    q: &[f64],
    qd: &[f64],
) -> (Matrix2<f64>, Matrix2<f64>, Vector2<f64>, f64) {
    let (c2, s2) = (q[1].cos(), q[1].sin());
    let m11 = p.m1 * p.lc1.powi(2)
        + p.m2 * (p.l1.powi(2) + p.lc2.powi(2) + 2.0 * p.l1 * p.lc2 * c2)
        + p.i1
        + p.i2;
    let m12 = p.m2 * (p.lc2.powi(2) + p.l1 * p.lc2 * c2) + p.i2;
    let m22 = p.m2 * p.lc2.powi(2) + p.i2;
    let h = -p.m2 * p.l1 * p.lc2 * s2;
    let c = Matrix2::new(h * qd[1], h * (qd[0] + qd[1]), -h * qd[0], 0.0);
    let g1 =
        (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * q[0].cos() + p.m2 * p.lc2 * p.g * (q[0] + q[1]).cos();
    let g2 = p.m2 * p.lc2 * p.g * (q[0] + q[1]).cos();
    let v = p.m1 * p.g * p.lc1 * q[0].sin()
        + p.m2 * p.g * (p.l1 * q[0].sin() + p.lc2 * (q[0] + q[1]).sin());
    (Matrix2::new(m11, m12, m12, m22), c, Vector2::new(g1, g2), v)
}

fn as_dmatrix(m: &Matrix2<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(2, 2, m.as_slice())
}

#[test]
fn double_pendulum_matches_the_textbook_model() {
    let linkage = fixtures::double_pendulum();
    for m2 in [PENDULUM.m2, 2.5] {
        let overrides = BTreeMap::from([("m2".to_string(), m2)]);
        let model = NumericModel::new(&linkage, &overrides).unwrap();
        let p = fixtures::PendulumValues { m2, ..PENDULUM };
        let mut sampler = StateSampler::new(&model, 7).unwrap();
        let (mut worst_m, mut worst_c, mut worst_g, mut worst_v, mut worst_tip) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..50 {
            let s = sampler.state().unwrap();
            let (q, qd) = (s.q.as_slice(), s.qd.as_slice());
            let (m, c, g, v) = textbook(p, q, qd);
            let scale_m = m.amax();
            worst_m =
                worst_m.max((model.mass_matrix(q).unwrap() - as_dmatrix(&m)).amax() / scale_m);
            let scale_c = c.amax().max(1e-3);
            worst_c = worst_c
                .max((model.coriolis_matrix(q, qd).unwrap() - as_dmatrix(&c)).amax() / scale_c);
            let cqd = DVector::from_column_slice((c * Vector2::new(qd[0], qd[1])).as_slice());
            worst_c = worst_c.max((model.coriolis_vector(q, qd).unwrap() - cqd).amax() / scale_c);
            let scale_g = (p.m1 + p.m2) * p.g;
            let g_ref = DVector::from_column_slice(g.as_slice());
            worst_g = worst_g.max((model.gravity_vector(q).unwrap() - &g_ref).amax() / scale_g);
            worst_g = worst_g.max((model.potential_gradient(q).unwrap() - &g_ref).amax() / scale_g);
            worst_v = worst_v.max((model.potential_energy(q).unwrap() - v).abs() / scale_g);
            let tip = DVector::from_vec(vec![
                p.l1 * q[0].cos() + 0.6 * (q[0] + q[1]).cos(),
                p.l1 * q[0].sin() + 0.6 * (q[0] + q[1]).sin(),
            ]);
            worst_tip = worst_tip.max((model.task_position(0, q).unwrap() - tip).amax());
            let k = 0.5 * Vector2::new(qd[0], qd[1]).dot(&(m * Vector2::new(qd[0], qd[1])));
            worst_v = worst_v.max((model.kinetic_energy(q, qd).unwrap() - k).abs() / k.max(1e-3));
        }
        eprintln!(
            "double pendulum m2 = {m2}: M {worst_m:.2e}, C {worst_c:.2e}, G {worst_g:.2e}, K/V {worst_v:.2e}, tip {worst_tip:.2e} m"
        );
        assert!(worst_m < 1e-14, "M differs by {worst_m:e}");
        assert!(worst_c < 1e-13, "C differs by {worst_c:e}");
        assert!(worst_g < 1e-14, "G differs by {worst_g:e}");
        assert!(worst_v < 1e-14, "energies differ by {worst_v:e}");
        assert!(worst_tip < 1e-14, "tip differs by {worst_tip:e}");
    }
}

fn check(linkage: &model_spec::Linkage, seed: u64, samples: usize) {
    let m = model(linkage);
    check_properties(&m, seed, samples, Acceptance::default())
        .assert_within(&m.name, BOUNDS, LOWER);
}

#[test]
fn double_pendulum_properties() {
    check(&fixtures::double_pendulum(), 1, 20);
}

#[test]
fn four_bar_properties() {
    check(&fixtures::four_bar(), 2, 20);
}

#[test]
fn spatial_arm_properties() {
    check(&fixtures::spatial_arm(), 3, 20);
}

#[test]
fn spatial_loop_properties() {
    check(&fixtures::spatial_loop(), 4, 20);
}

fn energy(linkage: &model_spec::Linkage, seed: u64, motion: Motion) {
    energy_run(&model(linkage), seed, motion, Acceptance::default());
}

#[test]
fn double_pendulum_energy() {
    energy(&fixtures::double_pendulum(), 11, Motion::FreeFromRest);
}

#[test]
fn four_bar_energy() {
    energy(&fixtures::four_bar(), 12, Motion::FreeFromRest);
}

/// Held: its prismatic joint has no rest (the slide would fall forever).
#[test]
fn spatial_arm_energy() {
    energy(&fixtures::spatial_arm(), 13, Motion::Held);
}

#[test]
fn spatial_loop_energy() {
    energy(&fixtures::spatial_loop(), 14, Motion::FreeFromRest);
}

#[test]
fn states_are_reproducible_and_consistent() {
    let m = model(&fixtures::four_bar());
    let mut a = StateSampler::new(&m, 99).unwrap();
    let mut b = StateSampler::new(&m, 99).unwrap();
    for _ in 0..5 {
        let (sa, sb) = (a.state().unwrap(), b.state().unwrap());
        assert_eq!(sa, sb);
        assert!(m.closure_residual(sa.q.as_slice()).unwrap().amax() < 1e-14);
        assert!(m.in_default_assembly(sa.q.as_slice()).unwrap());
        assert!(m.transmission(sa.q.as_slice()).unwrap() >= a.acceptance().min_transmission);
        assert!(m.within_limits(sa.q.as_slice()));
    }
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let linkage = fixtures::double_pendulum();
    let too_heavy = BTreeMap::from([("m2".to_string(), 9.0)]);
    assert!(matches!(
        NumericModel::new(&linkage, &too_heavy),
        Err(Error::Parameters(_))
    ));
    let unknown = BTreeMap::from([("m9".to_string(), 1.0)]);
    assert!(matches!(
        NumericModel::new(&linkage, &unknown),
        Err(Error::Parameters(_))
    ));
    let m = model(&linkage);
    assert!(matches!(
        m.mass_matrix(&[0.1]),
        Err(Error::Dimension {
            expected: 2,
            got: 1,
            ..
        })
    ));
    assert!(matches!(
        m.mass_matrix(&[0.1, f64::NAN]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        m.task_position(3, &[0.0, 0.0]),
        Err(Error::UnknownTask(_))
    ));
    assert!(matches!(m.task_index("knee"), Err(Error::UnknownTask(_))));

    // A four-bar cannot close with the crank outside the reach of coupler and rocker.
    let mut lopsided = fixtures::four_bar();
    lopsided.parameters[1] = model_spec::Parameter {
        kind: model_spec::ParamKind::Fixed { value: 0.05 },
        ..lopsided.parameters[1].clone()
    };
    let m = model(&lopsided);
    let result = m.passive_coordinates(&[0.0], &[0.0, 1.0, 2.0]);
    assert!(
        matches!(
            result,
            Err(Error::NoConvergence { .. }) | Err(Error::Singular { .. })
        ),
        "{result:?}"
    );
}

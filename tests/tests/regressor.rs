//! The generated identification API of every shipped spec (`regressor`, `BASE_PARAMETERS`,
//! `base_parameter_values`) against the independent numeric Lagrangian (`crosscheck`, which
//! never sees the symbolic engine):
//!
//! * exactness: `regressor · base_parameter_values` equals the numeric inverse dynamics at
//!   random consistent states (per entry, |a − b| / max(1, |b|) ≤ 1e-9), at the spec defaults
//!   and, for the device with the patient's leg, for three other patients (the runtime
//!   parameters the regrouping coefficients depend on moved);
//! * minimality: the stacked generated regressor has full column rank NB, and NB is the
//!   numerical rank of the *standard* regressor built here from the numeric model alone: the
//!   inverse dynamics is linear in each body's (m, m·c, I_o) and each drive's (inertia,
//!   viscous, Coulomb), so each standard column is a central difference of the numeric inverse
//!   dynamics in one parameter (exact up to rounding, whatever the step), with the bodies
//!   rebuilt as (m, c = h/m, I_c = I_o − m(|c|²𝟙 − ccᵀ)).
//!
//! `cargo test -p crosscheck --release --test regressor -- --nocapture` prints the figures.

mod generated_support;

use crosscheck::{NumericModel, StateSampler};
use generated_support::{entry_error, linkage, numeric};
use model_kernel::ModelError;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::collections::BTreeMap;

/// Random consistent states per check.
const STATES: usize = 200;
/// Acceptance bound, as every cross-check.
const RELATIVE: f64 = 1e-9;

/// The generated regressor (NA × NB) at a state, the base values and names.
type Regressor = fn(&[f64], &[f64], &[f64]) -> Result<DMatrix<f64>, ModelError>;

macro_rules! modules {
    ($($m:ident),+) => {
        /// (spec, NB, regressor at the defaults, base values at the defaults, names).
        fn module(name: &str) -> (usize, Regressor, Vec<f64>, Vec<&'static str>) {
            match name {
                $(stringify!($m) => {
                    use generated::$m as g;
                    let p = g::Params::default();
                    let values = g::base_parameter_values(&p).to_vec();
                    let regressor: Regressor = |q, qd_a, qdd_a| {
                        let p = g::Params::default();
                        let y = g::regressor(
                            &p,
                            q.try_into().expect("N coordinates"),
                            qd_a.try_into().expect("NA velocities"),
                            qdd_a.try_into().expect("NA accelerations"),
                        )?;
                        Ok(DMatrix::from_fn(g::NA, g::NB, |r, c| y[r][c]))
                    };
                    (g::NB, regressor, values, g::BASE_PARAMETERS.to_vec())
                })+
                other => panic!("shipped spec {other} has no entry in the `modules!` table"),
            }
        }
    };
}

modules!(
    double_pendulum,
    four_bar,
    knee_5bar,
    knee_5bar_leg,
    serial_chain_7,
    slider_crank,
    spatial_arm,
    ur5
);

/// Max entry error of Y_b · values against the numeric τ over `STATES` states.
fn exactness(
    num: &NumericModel,
    seed: u64,
    regressor: impl Fn(&[f64], &[f64], &[f64]) -> Result<DMatrix<f64>, ModelError>,
    values: &[f64],
) -> f64 {
    let mut sampler = StateSampler::new(num, seed).expect("a reference assembly");
    let values = DVector::from_column_slice(values);
    let mut worst = 0.0f64;
    for _ in 0..STATES {
        let s = sampler.state().expect("a consistent state");
        let qdd_a = sampler.vector(num.na(), 2.0);
        let tau = num
            .inverse_dynamics(s.q.as_slice(), s.qd_a.as_slice(), qdd_a.as_slice())
            .expect("numeric inverse dynamics");
        let y = regressor(s.q.as_slice(), s.qd_a.as_slice(), qdd_a.as_slice())
            .expect("the generated regressor at a consistent state");
        let t = &y * &values;
        worst = worst.max(entry_error(t.as_slice(), tau.as_slice()));
    }
    worst
}

#[test]
fn regressor_times_base_values_is_the_numeric_inverse_dynamics() {
    for (k, name) in generated::SPECS.iter().enumerate() {
        let num = numeric(name, &BTreeMap::new());
        let (nb, regressor, values, names) = module(name);
        assert_eq!(names.len(), nb);
        assert!(values.iter().all(|v| v.is_finite()), "{name}: base values");
        let worst = exactness(&num, 1600 + k as u64, regressor, &values);
        println!("{name}: NB = {nb}, worst entry error of Y_b·values vs τ: {worst:.1e}");
        assert!(worst <= RELATIVE, "{name}: {worst:e}");
    }
}

/// The device with three patients other than the default (the leg's lengths, masses and
/// first moments moved), so that the regrouping coefficients fitted over the runtime geometry
/// are checked where they were not sampled: base values from `base_parameter_values(p)`.
#[test]
fn the_leg_regrouping_holds_for_other_patients() {
    use generated::knee_5bar_leg as g;
    let patients: [(f64, f64, f64, f64, f64, f64); 3] = [
        // thigh length, shank length, thigh mass, shank mass, thigh com, shank com
        (0.36, 0.42, 5.2, 2.9, 0.16, 0.21),
        (0.47, 0.55, 9.5, 4.8, 0.2, 0.3),
        (0.40, 0.47, 7.0, 3.6, 0.17, 0.24),
    ];
    for (i, (lt, ls, mt, ms, ct, cs)) in patients.into_iter().enumerate() {
        let p = g::Params {
            thigh_length: lt,
            shank_length: ls,
            thigh_mass: mt,
            shank_mass: ms,
            thigh_com: ct,
            shank_com: cs,
            ..g::Params::default()
        };
        p.check().expect("a patient within the spec's ranges");
        let overrides: BTreeMap<String, f64> = [
            ("thigh_length", lt),
            ("shank_length", ls),
            ("thigh_mass", mt),
            ("shank_mass", ms),
            ("thigh_com", ct),
            ("shank_com", cs),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let num = numeric("knee_5bar_leg", &overrides);
        let values = g::base_parameter_values(&p);
        let regressor = |q: &[f64], qd_a: &[f64], qdd_a: &[f64]| {
            let y = g::regressor(
                &p,
                q.try_into().expect("N"),
                qd_a.try_into().expect("NA"),
                qdd_a.try_into().expect("NA"),
            )?;
            Ok(DMatrix::from_fn(g::NA, g::NB, |r, c| y[r][c]))
        };
        let worst = exactness(&num, 1700 + i as u64, regressor, &values);
        println!("knee_5bar_leg, patient {i} (l_t {lt}, l_s {ls}): worst {worst:.1e}");
        assert!(worst <= RELATIVE, "patient {i}: {worst:e}");
    }
}

/// Which standard parameters the numeric model has: per body (m, h, I_o entries), per drive
/// (inertia, and viscous and Coulomb where the drive has friction).
#[derive(Debug, Clone, Copy)]
enum Standard {
    Mass(usize),
    Moment(usize, usize),
    Inertia(usize, usize, usize),
    DriveInertia(usize),
    Viscous(usize),
    Coulomb(usize),
}

fn standard_parameters(name: &str, num: &NumericModel) -> Vec<Standard> {
    let spec = linkage(name);
    let planar = spec.kind == model_spec::Kind::Planar;
    let mut out = Vec::new();
    for b in 0..num.bodies.len() {
        out.push(Standard::Mass(b));
        let axes: &[usize] = if planar { &[0, 1] } else { &[0, 1, 2] };
        out.extend(axes.iter().map(|k| Standard::Moment(b, *k)));
        if planar {
            out.push(Standard::Inertia(b, 2, 2));
        } else {
            for (r, s) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)] {
                out.push(Standard::Inertia(b, r, s));
            }
        }
    }
    for (i, c) in spec.coordinates().iter().enumerate() {
        if let Some(d) = &spec.joints[c.joint].drive {
            out.push(Standard::DriveInertia(i));
            let zero = |e: &model_spec::Expr| matches!(e, model_spec::Expr::Num(v) if *v == 0.0);
            if !(zero(&d.viscous) && zero(&d.coulomb)) {
                out.push(Standard::Viscous(i));
                out.push(Standard::Coulomb(i));
            }
        }
    }
    out
}

/// Per body (m, h, I_o) from the numeric model, with every mass raised by 1 kg so that any
/// first moment can be represented (the regressor does not depend on the values).
fn body_parameters(num: &NumericModel) -> Vec<(f64, Vector3<f64>, Matrix3<f64>)> {
    num.bodies
        .iter()
        .map(|b| {
            let h = b.com * b.mass;
            let c = b.com;
            let io = b.inertia + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * b.mass;
            (b.mass + 1.0, h, io)
        })
        .collect()
}

fn with_bodies(num: &NumericModel, bodies: &[(f64, Vector3<f64>, Matrix3<f64>)]) -> NumericModel {
    let mut out = num.clone();
    for (b, (m, h, io)) in out.bodies.iter_mut().zip(bodies) {
        let c = h / *m;
        b.mass = *m;
        b.com = c;
        b.inertia = io - (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * *m;
    }
    out
}

/// The drive coefficient a standard parameter stands for.
fn drive_field(d: &mut crosscheck::DriveValues, s: Standard) -> &mut f64 {
    match s {
        Standard::DriveInertia(_) => &mut d.inertia,
        Standard::Viscous(_) => &mut d.viscous,
        _ => &mut d.coulomb,
    }
}

/// The numeric standard regressor (NA × NS) at a state, by central differences.
fn numeric_standard(
    num: &NumericModel,
    standard: &[Standard],
    q: &[f64],
    qd_a: &[f64],
    qdd_a: &[f64],
) -> DMatrix<f64> {
    let base = body_parameters(num);
    let tau = |model: &NumericModel| {
        model
            .inverse_dynamics(q, qd_a, qdd_a)
            .expect("numeric inverse dynamics")
    };
    let mut y = DMatrix::zeros(num.na(), standard.len());
    for (k, s) in standard.iter().enumerate() {
        let step = 0.5;
        let mut plus = base.clone();
        let mut minus = base.clone();
        let (mp, mm) = match *s {
            Standard::Mass(b) => {
                plus[b].0 += step;
                minus[b].0 -= step;
                (with_bodies(num, &plus), with_bodies(num, &minus))
            }
            Standard::Moment(b, a) => {
                plus[b].1[a] += step;
                minus[b].1[a] -= step;
                (with_bodies(num, &plus), with_bodies(num, &minus))
            }
            Standard::Inertia(b, r, c) => {
                for (set, sign) in [(&mut plus, 1.0), (&mut minus, -1.0)] {
                    set[b].2[(r, c)] += sign * step;
                    if r != c {
                        set[b].2[(c, r)] += sign * step;
                    }
                }
                (with_bodies(num, &plus), with_bodies(num, &minus))
            }
            Standard::DriveInertia(i) | Standard::Viscous(i) | Standard::Coulomb(i) => {
                let mut p = with_bodies(num, &base);
                let mut m = p.clone();
                *drive_field(&mut p.drives[i], *s) += step;
                *drive_field(&mut m.drives[i], *s) -= step;
                (p, m)
            }
        };
        let col = (tau(&mp) - tau(&mm)) / (2.0 * step);
        y.set_column(k, &col);
    }
    y
}

/// Singular values of the stack with each column scaled to unit norm (zero columns dropped).
fn scaled_singular_values(y: &DMatrix<f64>) -> Vec<f64> {
    let largest = (0..y.ncols())
        .map(|k| y.column(k).norm())
        .fold(0.0, f64::max);
    let cols: Vec<DVector<f64>> = (0..y.ncols())
        .map(|k| y.column(k).into_owned())
        .filter(|c| c.norm() > 1e-10 * largest)
        .map(|c| {
            let n = c.norm();
            c / n
        })
        .collect();
    let m = DMatrix::from_columns(&cols);
    let mut sv: Vec<f64> = m.singular_values().iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    sv
}

#[test]
fn the_base_set_is_minimal() {
    for (k, name) in generated::SPECS.iter().enumerate() {
        let num = numeric(name, &BTreeMap::new());
        let standard = standard_parameters(name, &num);
        let (nb, regressor, _, _) = module(name);
        let mut sampler = StateSampler::new(&num, 1800 + k as u64).expect("reference");
        // Enough rows for the standard stack: ≥ 3 per standard column.
        let states = (3 * standard.len()).div_ceil(num.na()).max(20);
        let mut yb_rows = Vec::new();
        let mut ys_rows = Vec::new();
        for _ in 0..states {
            let s = sampler.state().expect("state");
            let qdd_a = sampler.vector(num.na(), 2.0);
            let yb = regressor(s.q.as_slice(), s.qd_a.as_slice(), qdd_a.as_slice())
                .expect("generated regressor");
            let ys = numeric_standard(
                &num,
                &standard,
                s.q.as_slice(),
                s.qd_a.as_slice(),
                qdd_a.as_slice(),
            );
            for r in 0..num.na() {
                yb_rows.push(yb.row(r).into_owned());
                ys_rows.push(ys.row(r).into_owned());
            }
        }
        let yb = DMatrix::from_rows(&yb_rows);
        let ys = DMatrix::from_rows(&ys_rows);
        let sb = scaled_singular_values(&yb);
        let ss = scaled_singular_values(&ys);
        assert_eq!(
            sb.len(),
            nb,
            "{name}: a zero column in the generated regressor"
        );
        let cond = sb[0] / sb[nb - 1];
        // The numerical rank of the standard stack: the singular values above a gap.
        let rank = ss.iter().filter(|s| **s > 1e-8 * ss[0]).count();
        let beyond = ss.get(nb).map_or(0.0, |s| s / ss[0]);
        println!(
            "{name}: {} standard columns ({} non-zero), numerical rank {rank}, NB {nb}; base stack condition {cond:.1e}; standard σ_NB/σ_1 {:.1e}, σ_NB+1/σ_1 {beyond:.1e}",
            standard.len(),
            ss.len(),
            ss[nb - 1] / ss[0]
        );
        assert!(
            cond < 1e7,
            "{name}: the base stack is not of full column rank ({cond:e})"
        );
        assert_eq!(
            rank, nb,
            "{name}: NB differs from the standard regressor's rank"
        );
        assert!(
            beyond < 1e-10,
            "{name}: no clear gap after σ_NB ({beyond:e})"
        );
    }
}

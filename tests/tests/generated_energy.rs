//! Free motion integrated with the GENERATED forward dynamics (classic RK4, 1 ms, 2 s; q
//! projected back onto Φ = 0 with the generated `passive_coordinates` after every step)
//! conserves the generated energy K + V to 1e-6 of the largest kinetic energy of the run, and
//! forced motion (1 s) keeps the power balance E − E0 = ∫ τᵀq̇_a dt to the same bound and
//! dE/dt = τᵀq̇_a pointwise (dE/dt by dual numbers of the numeric reference along the generated
//! accelerations). Runs start near rest on the default branch, as the numeric reference's
//! energy tests do; the knee with the leg, whose weight pulls the device onto a singularity, is
//! held around a random state by a conservative spring whose potential is part of E.
//!
//! `cargo test -p crosscheck --test generated_energy -- --nocapture` prints the figures.

mod generated_support;

use crosscheck::{NumericModel, StateSampler};
use generated_support::{Generated, adapter_of, numeric, shipped};
use nalgebra::{DMatrix, DVector};
use std::collections::BTreeMap;

const DT: f64 = 1e-3;
const FREE_DURATION: f64 = 2.0;
const FORCED_DURATION: f64 = 1.0;
/// |E − E0 − W| / max K over a run.
const ENERGY_BOUND: f64 = 1e-6;
/// Pointwise |dE/dt − τᵀq̇_a| / the size of the terms (see `power_scale`).
const POWER_BOUND: f64 = 1e-9;

/// How a run starts and what holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    /// At the rest configuration (a local minimum of V on the default branch) with random
    /// actuated velocities of up to 0.5 rad/s: the motion stays clear of singularities.
    FreeFromRest,
    /// At a random state (speeds up to 0.2 rad/s), held by τ = G_r(q0) − K (q_a − q_a0).
    Held,
}

/// A conservative holding spring on the actuated coordinates: τ = offset − k (q_a − q_a0),
/// potential U = ½ Σ k (q_a − q_a0)² − offsetᵀ (q_a − q_a0).
struct Spring {
    qa0: DVector<f64>,
    offset: DVector<f64>,
    stiffness: DVector<f64>,
}

impl Spring {
    fn none(na: usize) -> Spring {
        Spring {
            qa0: DVector::zeros(na),
            offset: DVector::zeros(na),
            stiffness: DVector::zeros(na),
        }
    }

    fn torque(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_fn(self.qa0.len(), |k, _| {
            self.offset[k] - self.stiffness[k] * (q[k] - self.qa0[k])
        })
    }

    fn potential(&self, q: &[f64]) -> f64 {
        (0..self.qa0.len())
            .map(|k| {
                let d = q[k] - self.qa0[k];
                0.5 * self.stiffness[k] * d * d - self.offset[k] * d
            })
            .sum()
    }
}

/// Figures of one run.
#[derive(Debug, Default)]
struct RunFigures {
    /// max |E − E0 − W| / max K.
    drift: f64,
    max_kinetic: f64,
    /// Pointwise power balance defect (relative), every 10th step.
    power: f64,
    /// max |Φ| / length scale.
    closure: f64,
    /// Smallest |parallel measure| met.
    min_parallel: f64,
    work: f64,
}

struct Rate {
    qd: DVector<f64>,
    qdd_a: DVector<f64>,
    /// Power of every torque, the spring's included.
    power: f64,
    /// Power of the forcing alone (the spring's work is in its potential).
    forcing_power: f64,
}

fn rate(
    generated: &dyn Generated,
    spring: &Spring,
    forcing: &impl Fn(f64) -> DVector<f64>,
    t: f64,
    q: &DVector<f64>,
    qd_a: &DVector<f64>,
) -> Rate {
    let f = forcing(t);
    let tau = spring.torque(q.as_slice()) + &f;
    Rate {
        qd: generated
            .full_velocity(q.as_slice(), qd_a.as_slice())
            .unwrap(),
        qdd_a: generated
            .forward_dynamics(q.as_slice(), qd_a.as_slice(), tau.as_slice())
            .unwrap(),
        power: tau.dot(qd_a),
        forcing_power: f.dot(qd_a),
    }
}

/// K + V (+ the spring's potential) of the generated model at (q, q̇_a), and K.
fn energy(generated: &dyn Generated, spring: &Spring, q: &[f64], qd_a: &[f64]) -> (f64, f64) {
    let qd = generated.full_velocity(q, qd_a).unwrap();
    let k = generated.kinetic_energy(q, qd.as_slice());
    (k + generated.potential_energy(q) + spring.potential(q), k)
}

/// RK4 on (q, q̇_a, W) with the generated dynamics, projecting q onto Φ = 0 after each step;
/// W = ∫ forcingᵀq̇_a dt.
fn simulate(
    generated: &dyn Generated,
    num: &NumericModel,
    spring: &Spring,
    q0: &DVector<f64>,
    qd_a0: &DVector<f64>,
    duration: f64,
    forcing: impl Fn(f64) -> DVector<f64>,
) -> RunFigures {
    let na = generated.na();
    let mut q = generated
        .passive_coordinates(&q0.as_slice()[..na], q0.as_slice())
        .unwrap();
    let mut qd_a = qd_a0.clone();
    let mut work = 0.0;
    let (e0, k0) = energy(generated, spring, q.as_slice(), qd_a.as_slice());
    let mut f = RunFigures {
        max_kinetic: k0,
        min_parallel: f64::INFINITY,
        ..RunFigures::default()
    };
    let mut drift: f64 = 0.0;
    let steps = (duration / DT).round() as usize;
    for step in 0..steps {
        let t = step as f64 * DT;
        let k1 = rate(generated, spring, &forcing, t, &q, &qd_a);
        if step % 10 == 0 {
            // dE/dt of K + V by dual numbers, along the generated accelerations, against the
            // power of every torque.
            let qdd = generated.velocity_map(q.as_slice()).unwrap() * &k1.qdd_a
                + generated
                    .acceleration_bias(q.as_slice(), qd_a.as_slice())
                    .unwrap();
            let de = num
                .energy_rate(q.as_slice(), k1.qd.as_slice(), qdd.as_slice())
                .unwrap();
            let tau = spring.torque(q.as_slice()) + forcing(t);
            let scale = power_scale(generated, q.as_slice(), &k1.qd, &qdd, &tau, &qd_a);
            f.power = f.power.max((de - k1.power).abs() / scale);
        }
        let half = 0.5 * DT;
        let k2 = rate(
            generated,
            spring,
            &forcing,
            t + half,
            &(&q + &k1.qd * half),
            &(&qd_a + &k1.qdd_a * half),
        );
        let k3 = rate(
            generated,
            spring,
            &forcing,
            t + half,
            &(&q + &k2.qd * half),
            &(&qd_a + &k2.qdd_a * half),
        );
        let k4 = rate(
            generated,
            spring,
            &forcing,
            t + DT,
            &(&q + &k3.qd * DT),
            &(&qd_a + &k3.qdd_a * DT),
        );
        let sixth = DT / 6.0;
        let q_next = &q + (&k1.qd + &k2.qd * 2.0 + &k3.qd * 2.0 + &k4.qd) * sixth;
        qd_a += (&k1.qdd_a + &k2.qdd_a * 2.0 + &k3.qdd_a * 2.0 + &k4.qdd_a) * sixth;
        work +=
            (k1.forcing_power + 2.0 * k2.forcing_power + 2.0 * k3.forcing_power + k4.forcing_power)
                * sixth;
        q = generated
            .passive_coordinates(&q_next.as_slice()[..na], q_next.as_slice())
            .unwrap_or_else(|e| panic!("{}: projection at t = {t}: {e:?}", generated.name()));
        let (e, k) = energy(generated, spring, q.as_slice(), qd_a.as_slice());
        drift = drift.max((e - e0 - work).abs());
        f.max_kinetic = f.max_kinetic.max(k);
        if generated.nc() > 0 {
            f.closure = f
                .closure
                .max(generated.closure_residual(q.as_slice()).amax() / num.length_scale);
        }
        for m in generated.parallel_measures(q.as_slice()).iter() {
            f.min_parallel = f.min_parallel.min(m.abs());
        }
    }
    f.work = work;
    f.drift = drift / f.max_kinetic;
    f
}

/// The size of the terms of the power balance before they cancel:
/// Σ_i |q̇_i| (|M q̈|_i + |C q̇|_i + |G_i|) + Σ_k |τ_k q̇_a,k| (near rest G_rᵀq̇_a and τ vanish
/// while the tree terms do not).
fn power_scale(
    generated: &dyn Generated,
    q: &[f64],
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    tau: &DVector<f64>,
    qd_a: &DVector<f64>,
) -> f64 {
    let m = generated.mass_matrix(q) * qdd;
    let c = generated.coriolis_matrix(q, qd.as_slice()) * qd;
    let g = generated.gravity_vector(q);
    let tree: f64 = (0..qd.len())
        .map(|i| qd[i].abs() * (m[i].abs() + c[i].abs() + g[i].abs()))
        .sum();
    let actuated: f64 = tau
        .iter()
        .zip(qd_a.iter())
        .map(|(t, v)| (t * v).abs())
        .sum();
    (tree + actuated).max(1e-300)
}

fn weight(num: &NumericModel) -> f64 {
    num.bodies.iter().map(|b| b.mass).sum::<f64>() * num.gravity.norm() * num.length_scale
}

/// ∂G_r/∂q_a by central differences of the generated G_r along the manifold (only to size the
/// holding spring, not a checked quantity).
fn gravity_stiffness(generated: &dyn Generated, q: &DVector<f64>) -> DMatrix<f64> {
    let na = generated.na();
    let h = 1e-6;
    let mut out = DMatrix::zeros(na, na);
    for k in 0..na {
        let mut column = DVector::zeros(na);
        for sign in [1.0, -1.0] {
            let mut qa = q.rows(0, na).into_owned();
            qa[k] += sign * h;
            let qq = generated
                .passive_coordinates(qa.as_slice(), q.as_slice())
                .unwrap();
            column += generated
                .reduced_dynamics(qq.as_slice(), &vec![0.0; na])
                .unwrap()
                .gravity
                * sign;
        }
        out.set_column(k, &(column / (2.0 * h)));
    }
    out
}

fn energy_run(generated: &dyn Generated, seed: u64, start: Start) {
    let name = generated.name();
    let num = numeric(name, &BTreeMap::new());
    let na = num.na();
    let mut sampler = StateSampler::new(&num, seed).unwrap();
    let (q0, qd_a0) = match start {
        Start::FreeFromRest => {
            let rest = sampler.rest(1e-8 * weight(&num)).unwrap();
            (rest, sampler.vector(na, 0.5))
        }
        Start::Held => {
            sampler.speed = 0.2;
            let s = sampler.state().unwrap();
            (s.q, s.qd_a)
        }
    };
    let reduced = generated
        .reduced_dynamics(q0.as_slice(), &vec![0.0; na])
        .unwrap();
    let spring = match start {
        Start::FreeFromRest => Spring::none(na),
        Start::Held => {
            // ω ≈ 20 rad/s on the diagonal, plus enough to dominate the change of G_r.
            let h = gravity_stiffness(generated, &q0);
            Spring {
                qa0: q0.rows(0, na).into_owned(),
                offset: reduced.gravity.clone(),
                stiffness: DVector::from_fn(na, |i, _| {
                    400.0 * reduced.mass[(i, i)]
                        + 2.0 * h.row(i).iter().map(|v| v.abs()).sum::<f64>()
                }),
            }
        }
    };
    let label = match start {
        Start::FreeFromRest => "free from rest",
        Start::Held => "held",
    };

    let free = simulate(generated, &num, &spring, &q0, &qd_a0, FREE_DURATION, |_| {
        DVector::zeros(na)
    });
    let parallel = if free.min_parallel.is_finite() {
        format!("{:.3}", free.min_parallel)
    } else {
        "- (no loops)".to_string()
    };
    eprintln!(
        "{name} {label}, {FREE_DURATION} s: |E - E0|/max K {:.2e} (max K {:.3e} J), pointwise power {:.2e}, max |Phi|/L {:.1e}, min |parallel measure| {parallel}",
        free.drift, free.max_kinetic, free.power, free.closure
    );
    assert!(
        free.drift < ENERGY_BOUND,
        "{name}: energy drift {:e}",
        free.drift
    );
    assert!(
        free.power < POWER_BOUND,
        "{name}: power balance {:e}",
        free.power
    );
    assert!(free.closure < 1e-12, "{name}: closure {:e}", free.closure);

    // Forced: τ(t) = A_k sin(3t + k), A_k = 2 rad/s² · M_r,kk, on top of the spring.
    let amplitude: Vec<f64> = (0..na).map(|k| 2.0 * reduced.mass[(k, k)]).collect();
    let forcing = |t: f64| DVector::from_fn(na, |k, _| amplitude[k] * (3.0 * t + k as f64).sin());
    let forced = simulate(
        generated,
        &num,
        &spring,
        &q0,
        &qd_a0,
        FORCED_DURATION,
        forcing,
    );
    eprintln!(
        "{name} {label} + tau(t), {FORCED_DURATION} s: |E - E0 - W|/max K {:.2e} (W = {:.3e} J, max K {:.3e} J), pointwise power {:.2e}, max |Phi|/L {:.1e}",
        forced.drift, forced.work, forced.max_kinetic, forced.power, forced.closure
    );
    assert!(
        forced.drift < ENERGY_BOUND,
        "{name}: power balance (integral) {:e}",
        forced.drift
    );
    assert!(
        forced.power < POWER_BOUND,
        "{name}: power balance (pointwise) {:e}",
        forced.power
    );
    assert!(
        forced.closure < 1e-12,
        "{name}: closure {:e}",
        forced.closure
    );
}

/// Specs with their start: the knee with the leg is held (its weight pulls the device onto a
/// singularity, so it has no usable rest), as in the numeric reference's energy tests.
fn start_of(name: &str) -> Start {
    if name == "knee_5bar_leg" {
        Start::Held
    } else {
        Start::FreeFromRest
    }
}

macro_rules! energy_tests {
    ($($spec:ident: $seed:expr;)*) => {
        $(
            #[test]
            fn $spec() {
                let generated = adapter_of(stringify!($spec));
                assert_eq!(generated.name(), stringify!($spec));
                energy_run(generated.as_ref(), $seed, start_of(stringify!($spec)));
            }
        )*
        const COVERED: &[&str] = &[$(stringify!($spec)),*];
    };
}

energy_tests! {
    knee_5bar: 101;
    knee_5bar_leg: 102;
    double_pendulum: 103;
    four_bar: 104;
    slider_crank: 105;
    serial_chain_7: 106;
    spatial_arm: 107;
    ur5: 108;
}

#[test]
fn every_shipped_spec_is_simulated() {
    for g in shipped() {
        assert!(
            COVERED.contains(&g.name()),
            "{} has no energy run",
            g.name()
        );
    }
    assert_eq!(COVERED.len(), generated::SPECS.len());
}

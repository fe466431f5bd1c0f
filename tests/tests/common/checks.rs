//! Property checks of the numeric reference that do not depend on the reference itself:
//! identities of Lagrangian mechanics (M SPD, Ṁ − 2C skew, G = ∂V/∂q, power balance), two
//! independent routes to the same quantity (Christoffel vs Lagrange C q̇, reduced vs KKT q̈),
//! and single (never nested) finite differences of the dual-number derivatives, on the
//! constraint manifold where the passive coordinates come from Newton.

use crosscheck::{Acceptance, Free, NumericModel, Sample, State, StateSampler};
use nalgebra::{DMatrix, DVector};
use std::collections::BTreeMap;

/// The worst value seen of each measured figure.
#[derive(Debug, Default)]
pub struct Figures {
    pub worst: BTreeMap<&'static str, f64>,
    /// Figures where the worst value is the smallest one (e.g. eigenvalue ratios).
    pub least: BTreeMap<&'static str, f64>,
}

impl Figures {
    pub fn record(&mut self, what: &'static str, value: f64) {
        assert!(!value.is_nan(), "{what} is NaN");
        let e = self.worst.entry(what).or_insert(0.0);
        *e = e.max(value);
    }

    pub fn record_min(&mut self, what: &'static str, value: f64) {
        assert!(!value.is_nan(), "{what} is NaN");
        let e = self.least.entry(what).or_insert(f64::INFINITY);
        *e = e.min(value);
    }

    /// Asserts every figure against its bound, printing them all first.
    pub fn assert_within(&self, name: &str, bounds: &[(&str, f64)], lower: &[(&str, f64)]) {
        eprintln!("--- {name}");
        for (what, v) in &self.worst {
            eprintln!("  {what:<48} max {v:.3e}");
        }
        for (what, v) in &self.least {
            eprintln!("  {what:<48} min {v:.3e}");
        }
        // Every measured figure must have a bound (so a renamed figure cannot escape), and
        // every bound must be measured unless it only applies to closed chains.
        for what in self.worst.keys() {
            assert!(
                bounds.iter().any(|(b, _)| b == what),
                "{name}: no bound for {what}"
            );
        }
        for what in self.least.keys() {
            assert!(
                lower.iter().any(|(b, _)| b == what),
                "{name}: no bound for {what}"
            );
        }
        for (what, bound) in bounds {
            match self.worst.get(what) {
                Some(v) => assert!(*v <= *bound, "{name}: {what} = {v:e} exceeds {bound:e}"),
                None => assert!(CLOSED_ONLY.contains(what), "{name}: {what} never measured"),
            }
        }
        for (what, bound) in lower {
            let v = self
                .least
                .get(what)
                .copied()
                .unwrap_or_else(|| panic!("{name}: {what} never measured"));
            assert!(v >= *bound, "{name}: {what} = {v:e} below {bound:e}");
        }
    }
}

/// ‖a − b‖_max / scale, with the scale floored so that values that should both be zero compare
/// absolutely against `floor`.
pub fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>, floor: f64) -> f64 {
    (a - b).amax() / a.amax().max(b.amax()).max(floor)
}

pub fn relv(a: &DVector<f64>, b: &DVector<f64>, floor: f64) -> f64 {
    (a - b).amax() / a.amax().max(b.amax()).max(floor)
}

fn min_eigen_ratio(m: &DMatrix<f64>) -> f64 {
    let e = m.clone().symmetric_eigen().eigenvalues;
    e.min() / e.max()
}

/// A closed configuration with actuated coordinates `qa`, on the branch of `near`.
fn on_manifold(model: &NumericModel, qa: &DVector<f64>, near: &DVector<f64>) -> DVector<f64> {
    model
        .passive_coordinates(qa.as_slice(), near.as_slice())
        .unwrap()
}

/// A vector as a one-column matrix, so that one difference helper serves both.
pub fn col(v: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(v.len(), 1, v.as_slice())
}

/// f'(0) by central differences with one Richardson step (error O(h⁴), round-off ~ ε/h).
pub fn d1(f: impl Fn(f64) -> DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let central = |h: f64| (f(h) - f(-h)) / (2.0 * h);
    (central(0.5 * h) * 4.0 - central(h)) / 3.0
}

/// f''(0) by central second differences with one Richardson step (error O(h⁴), round-off
/// ~ ε/h²).
pub fn d2(f: impl Fn(f64) -> DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let f0 = f(0.0);
    let second = |h: f64| (f(h) - &f0 * 2.0 + f(-h)) / (h * h);
    (second(0.5 * h) * 4.0 - second(h)) / 3.0
}

/// Step of the first differences (rad or m).
const H1: f64 = 1e-3;
/// Step of the second differences.
const H2: f64 = 4e-3;

/// The default tolerances of [`check_properties`]: round-off level for identities and
/// independent routes, difference-level for comparisons with differences.
pub const BOUNDS: &[(&str, f64)] = &[
    ("M symmetric", 1e-15),
    ("K = 1/2 qd'M qd", 1e-13),
    ("Mdot - 2C skew", 1e-13),
    ("C qd: Christoffel vs Lagrange", 1e-12),
    ("Mdot: duals vs differences", 1e-9),
    ("G = dV/dq", 1e-13),
    ("Phi(q) / length", 1e-13),
    ("Phi_q S", 1e-13),
    ("Phi_q: duals vs differences", 1e-9),
    ("bias: duals vs second differences", 1e-7),
    ("S qd_a vs differences on manifold", 1e-9),
    ("Sdot qd_a vs second differences on manifold", 1e-7),
    ("Phi_q qdd + bias (reduced qdd)", 1e-12),
    ("reduced vs KKT qdd", 1e-10),
    ("inverse(forward(tau)) = tau", 1e-11),
    ("h_r = C_r qd_a + G_r", 1e-12),
    ("Mr_dot: chain rule vs differences on manifold", 1e-8),
    ("Mr_dot - 2C_r skew", 1e-13),
    ("task J qd_a vs differences on manifold", 1e-9),
    ("task Jdot qd_a vs second differences on manifold", 1e-7),
    ("power: dE/dt = tau . qd_a", 1e-12),
];

/// Figures measured only on mechanisms with loop closures.
pub const CLOSED_ONLY: &[&str] = &[
    "Phi(q) / length",
    "Phi_q S",
    "Phi_q: duals vs differences",
    "bias: duals vs second differences",
    "Phi_q qdd + bias (reduced qdd)",
];

pub const LOWER: &[(&str, f64)] = &[
    ("M min/max eigenvalue", 1e-12),
    ("M_r min/max eigenvalue", 1e-12),
];

/// Runs every check at `samples` random consistent states of `model`.
pub fn check_properties(
    model: &NumericModel,
    seed: u64,
    samples: usize,
    accept: Acceptance,
) -> Figures {
    let mut sampler = StateSampler::with_acceptance(model, seed, accept).unwrap();
    let mut f = Figures::default();
    let na = model.na();
    let length = model.length_scale;
    for _ in 0..samples {
        let State { q, qd_a, qd } = sampler.state().unwrap();
        let (qs, qds) = (q.as_slice(), qd.as_slice());
        let along = |t: f64| &q + &qd * t;
        // Differences along q̇ step the same distance in q whatever the speed.
        let speed = qd.amax().max(1e-6);
        let (h1, h2) = (H1 / speed, H2 / speed);

        // Tree dynamics.
        let m = model.mass_matrix(qs).unwrap();
        f.record("M symmetric", (&m - m.transpose()).amax() / m.amax());
        f.record_min("M min/max eigenvalue", min_eigen_ratio(&m));
        let k = model.kinetic_energy(qs, qds).unwrap();
        f.record(
            "K = 1/2 qd'M qd",
            (k - 0.5 * qd.dot(&(&m * &qd))).abs() / k.abs().max(1e-300),
        );
        let mdot = model.mass_matrix_rate(qs, qds).unwrap();
        let c = model.coriolis_matrix(qs, qds).unwrap();
        let skew = &mdot - &c * 2.0;
        f.record(
            "Mdot - 2C skew",
            (&skew + skew.transpose()).amax() / mdot.amax().max(c.amax()),
        );
        let cqd = &c * &qd;
        let lagrange = model.coriolis_vector(qs, qds).unwrap();
        f.record(
            "C qd: Christoffel vs Lagrange",
            relv(&cqd, &lagrange, c.amax() * qd.amax()),
        );
        let mdot_fd = d1(|t| model.mass_matrix(along(t).as_slice()).unwrap(), h1);
        f.record(
            "Mdot: duals vs differences",
            rel(&mdot, &mdot_fd, m.amax() * qd.amax()),
        );
        let g = model.gravity_vector(qs).unwrap();
        let dv = model.potential_gradient(qs).unwrap();
        let weight: f64 =
            model.bodies.iter().map(|b| b.mass).sum::<f64>() * model.gravity.norm() * length;
        f.record("G = dV/dq", relv(&g, &dv, weight.max(1e-300)));

        // Closures.
        let s = model.projection(qs).unwrap();
        if model.nc() > 0 {
            let phi = model.closure_residual(qs).unwrap();
            f.record("Phi(q) / length", phi.amax() / length);
            let phi_q = model.closure_jacobian(qs).unwrap();
            f.record("Phi_q S", (&phi_q * &s).amax() / phi_q.amax());
            let mut fd = DMatrix::zeros(model.nc(), model.n());
            for j in 0..model.n() {
                let column = d1(
                    |t| {
                        let mut qq = q.clone();
                        qq[j] += t;
                        col(&model.closure_residual(qq.as_slice()).unwrap())
                    },
                    H1,
                );
                fd.set_column(j, &column.column(0));
            }
            f.record("Phi_q: duals vs differences", rel(&phi_q, &fd, length));
            let bias = model.closure_bias(qs, qds).unwrap();
            let second = d2(
                |t| col(&model.closure_residual(along(t).as_slice()).unwrap()),
                h2,
            );
            f.record(
                "bias: duals vs second differences",
                rel(&col(&bias), &second, length * qd.amax().powi(2)),
            );
        }

        // Motion along the manifold: q(t) = passive(qa + t qd_a), so q̇ = S q̇_a, q̈ = Ṡ q̇_a.
        let qa = q.rows(0, na).into_owned();
        let path = |t: f64| on_manifold(model, &(&qa + &qd_a * t), &q);
        f.record(
            "S qd_a vs differences on manifold",
            rel(&col(&qd), &d1(|t| col(&path(t)), h1), qd.amax()),
        );
        let sdot = model.projection_bias(qs, qd_a.as_slice()).unwrap();
        f.record(
            "Sdot qd_a vs second differences on manifold",
            rel(&col(&sdot), &d2(|t| col(&path(t)), h2), qd.amax().powi(2)),
        );

        // Closed-chain dynamics.
        let tau = sampler.vector(na, 5.0);
        let qdd_a = model
            .forward_dynamics(qs, qd_a.as_slice(), tau.as_slice())
            .unwrap();
        let back = model
            .inverse_dynamics(qs, qd_a.as_slice(), qdd_a.as_slice())
            .unwrap();
        f.record("inverse(forward(tau)) = tau", relv(&back, &tau, 1.0));
        let qdd = model
            .full_acceleration(qs, qd_a.as_slice(), qdd_a.as_slice())
            .unwrap();
        let kkt = model
            .constraint_forces(qs, qd_a.as_slice(), tau.as_slice())
            .unwrap();
        f.record("reduced vs KKT qdd", relv(&qdd, &kkt.qdd, 1.0));
        if model.nc() > 0 {
            let phi_q = model.closure_jacobian(qs).unwrap();
            let bias = model.closure_bias(qs, qds).unwrap();
            f.record(
                "Phi_q qdd + bias (reduced qdd)",
                (&phi_q * &qdd + &bias).amax() / (phi_q.amax() * qdd.amax()).max(bias.amax()),
            );
        }
        let reduced = model.reduced_dynamics(qs, qd_a.as_slice()).unwrap();
        f.record_min("M_r min/max eigenvalue", min_eigen_ratio(&reduced.mass));
        let sdot_m = model.projection_rate(qs, qd_a.as_slice()).unwrap();
        let c_r = s.transpose() * (&m * &sdot_m + &c * &s);
        f.record(
            "h_r = C_r qd_a + G_r",
            relv(
                &reduced.bias,
                &(&c_r * &qd_a + &reduced.gravity),
                reduced.gravity.amax().max(c_r.amax()),
            ),
        );
        let mr_dot = sdot_m.transpose() * &m * &s
            + s.transpose() * &mdot * &s
            + s.transpose() * &m * &sdot_m;
        let mr_fd = d1(
            |t| {
                model
                    .reduced_dynamics(path(t).as_slice(), qd_a.as_slice())
                    .unwrap()
                    .mass
            },
            h1,
        );
        f.record(
            "Mr_dot: chain rule vs differences on manifold",
            rel(&mr_dot, &mr_fd, reduced.mass.amax() * qd_a.amax()),
        );
        let skew_r = &mr_dot - &c_r * 2.0;
        f.record(
            "Mr_dot - 2C_r skew",
            (&skew_r + skew_r.transpose()).amax() / mr_dot.amax().max(c_r.amax()),
        );

        // Task points.
        for task in 0..model.tasks.len() {
            let x = |t: f64| col(&model.task_position(task, path(t).as_slice()).unwrap());
            let j = model.task_jacobian(task, qs).unwrap();
            f.record(
                "task J qd_a vs differences on manifold",
                rel(&col(&(&j * &qd_a)), &d1(x, h1), length * qd_a.amax()),
            );
            let jdot = model.task_jdot_qd(task, qs, qd_a.as_slice()).unwrap();
            f.record(
                "task Jdot qd_a vs second differences on manifold",
                rel(&col(&jdot), &d2(x, h2), length * qd_a.amax().powi(2)),
            );
        }

        // Power balance at this instant.
        let rate = model.energy_rate(qs, qds, qdd.as_slice()).unwrap();
        let power = tau.dot(&qd_a);
        let scale = (tau.amax() * qd_a.amax()).max(g.dot(&qd).abs());
        f.record("power: dE/dt = tau . qd_a", (rate - power).abs() / scale);
    }
    f
}

/// Energy figures of one simulated run.
#[derive(Debug, Clone, Copy)]
pub struct EnergyFigures {
    /// max |E − E0 − W| over the run / max K.
    pub drift: f64,
    pub max_kinetic: f64,
    pub min_transmission: f64,
    /// max |Φ| / length scale over the run.
    pub closure: f64,
}

pub fn energy_figures(model: &NumericModel, samples: &[Sample]) -> EnergyFigures {
    let e0 = samples[0].energy;
    let max_kinetic = samples.iter().map(|s| s.kinetic).fold(0.0, f64::max);
    let drift = samples
        .iter()
        .map(|s| (s.energy - e0 - s.work).abs())
        .fold(0.0, f64::max)
        / max_kinetic;
    let closure = samples
        .iter()
        .filter(|_| model.nc() > 0)
        .map(|s| model.closure_residual(s.q.as_slice()).unwrap().amax())
        .fold(0.0, f64::max)
        / model.length_scale;
    EnergyFigures {
        drift,
        max_kinetic,
        min_transmission: samples
            .iter()
            .map(|s| s.transmission)
            .fold(f64::INFINITY, f64::min),
        closure,
    }
}

/// How an energy run moves the mechanism.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// τ = 0 from near the rest configuration (the local minimum of V on the default branch),
    /// with random velocities: the motion stays near rest, clear of singularities.
    FreeFromRest,
    /// Held around a random state by the conservative joint torque
    /// τ = G_r(q0) − K (q_a − q_a0) (its work is counted in W), for mechanisms without a usable
    /// rest: a free prismatic joint, or the knee with the leg, whose weight pulls the device
    /// onto a singularity.
    Held,
}

/// ∂G_r/∂q_a by central differences of the exact G_r along the manifold (only to size the
/// holding spring).
fn gravity_stiffness(model: &NumericModel, q: &DVector<f64>) -> DMatrix<f64> {
    let na = model.na();
    let h = 1e-6;
    let qa = q.rows(0, na).into_owned();
    let mut out = DMatrix::zeros(na, na);
    for k in 0..na {
        let mut g = DVector::zeros(na);
        for (sign, weight) in [(1.0, 1.0), (-1.0, -1.0)] {
            let mut target = qa.clone();
            target[k] += sign * h;
            let qq = on_manifold(model, &target, q);
            g += model.reduced_gravity(qq.as_slice()).unwrap() * weight;
        }
        out.set_column(k, &(g / (2.0 * h)));
    }
    out
}

/// Runs 2 s of unforced motion (τ = 0, or the holding torque alone) and 1 s of forced motion
/// (plus τ(t) = A_k sin(3t + k), A_k = 2 rad/s² · M_r,kk) with RK4 at 1 ms, and asserts
/// |E − E0 − W| / max K < 1e-6 and |Φ| / length < 1e-12 throughout.
pub fn energy_run(model: &NumericModel, seed: u64, motion: Motion, accept: Acceptance) {
    let name = &model.name;
    let na = model.na();
    let mut sampler = StateSampler::with_acceptance(model, seed, accept).unwrap();
    let weight: f64 = model.bodies.iter().map(|b| b.mass).sum::<f64>()
        * model.gravity.norm()
        * model.length_scale;
    let start = match motion {
        Motion::FreeFromRest => {
            let rest = sampler.rest(1e-8 * weight).unwrap();
            let qd_a = sampler.vector(na, 0.5);
            State {
                qd: model.velocities(rest.as_slice(), qd_a.as_slice()).unwrap(),
                q: rest,
                qd_a,
            }
        }
        Motion::Held => {
            sampler.speed = 0.2;
            sampler.state().unwrap()
        }
    };
    let reduced = model
        .reduced_dynamics(start.q.as_slice(), &vec![0.0; na])
        .unwrap();
    let amplitude: Vec<f64> = (0..na).map(|k| 2.0 * reduced.mass[(k, k)]).collect();
    let (offset, stiffness) = match motion {
        Motion::FreeFromRest => (DVector::zeros(na), vec![0.0; na]),
        Motion::Held => {
            // ω ≈ 20 rad/s on the diagonal, plus enough to dominate the change of G_r.
            let h = gravity_stiffness(model, &start.q);
            let k = (0..na)
                .map(|i| {
                    400.0 * reduced.mass[(i, i)]
                        + 2.0 * h.row(i).iter().map(|v| v.abs()).sum::<f64>()
                })
                .collect();
            (reduced.gravity.clone(), k)
        }
    };
    let qa0 = start.q.rows(0, na).into_owned();
    let hold = |q: &[f64]| DVector::from_fn(na, |k, _| offset[k] - stiffness[k] * (q[k] - qa0[k]));
    let label = match motion {
        Motion::FreeFromRest => "free from rest",
        Motion::Held => "held",
    };

    let (q0, qd0) = (start.q.as_slice(), start.qd_a.as_slice());
    let unforced = match motion {
        Motion::FreeFromRest => model.simulate(q0, qd0, 1e-3, 2.0, Free(na)),
        Motion::Held => model.simulate(q0, qd0, 1e-3, 2.0, |_t: f64, q: &[f64], _qd: &[f64]| {
            hold(q)
        }),
    }
    .unwrap();
    let f = energy_figures(model, &unforced);
    eprintln!(
        "{name} {label}, 2 s: |E - E0 - W|/max K {:.2e} (max K {:.3e} J), min transmission {:.3}, max |Phi|/L {:.1e}",
        f.drift, f.max_kinetic, f.min_transmission, f.closure
    );
    assert!(f.drift < 1e-6, "{name}: energy drift {:e}", f.drift);
    assert!(
        f.closure < 1e-12,
        "{name}: closure residual {:e}",
        f.closure
    );

    let torque = |t: f64, q: &[f64], _qd: &[f64]| {
        hold(q) + DVector::from_fn(na, |k, _| amplitude[k] * (3.0 * t + k as f64).sin())
    };
    let forced = model.simulate(q0, qd0, 1e-3, 1.0, torque).unwrap();
    let f = energy_figures(model, &forced);
    eprintln!(
        "{name} {label} + tau(t), 1 s: |E - E0 - W|/max K {:.2e} (W = {:.3e} J, max K {:.3e} J), min transmission {:.3}",
        f.drift,
        forced.last().map(|s| s.work).unwrap_or(0.0),
        f.max_kinetic,
        f.min_transmission
    );
    assert!(f.drift < 1e-6, "{name}: power balance {:e}", f.drift);
    assert!(
        f.closure < 1e-12,
        "{name}: closure residual {:e}",
        f.closure
    );
}

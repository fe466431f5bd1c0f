//! Property checks of the numeric reference that do not depend on the reference itself:
//! identities of Lagrangian mechanics (M SPD, Ṁ − 2C skew, G = ∂V/∂q, power balance), two
//! independent routes to the same quantity (Christoffel vs Lagrange C q̇, reduced vs KKT q̈),
//! and single (never nested) finite differences of the dual-number derivatives, on the
//! constraint manifold where the passive coordinates come from Newton.

use crosscheck::{NumericModel, State, StateSampler};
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

/// The default tolerances of [`check_properties`].
pub const BOUNDS: &[(&str, f64)] = &[
    ("M symmetric", 1e-15),
    ("K = 1/2 qd'M qd", 1e-13),
    ("Mdot - 2C skew", 1e-13),
    ("C qd: Christoffel vs Lagrange", 1e-12),
    ("Mdot: duals vs central difference", 1e-7),
    ("G = dV/dq", 1e-13),
    ("Phi(q) / length", 1e-13),
    ("Phi_q S", 1e-13),
    ("Phi_q: duals vs central difference", 1e-8),
    ("bias: duals vs second difference", 1e-5),
    ("S qd_a vs difference on manifold", 1e-7),
    ("Sdot qd_a vs second difference on manifold", 1e-5),
    ("Phi_q qdd + bias (reduced qdd)", 1e-12),
    ("reduced vs KKT qdd", 1e-10),
    ("inverse(forward(tau)) = tau", 1e-11),
    ("h_r = C_r qd_a + G_r", 1e-12),
    ("Mr_dot: chain rule vs difference on manifold", 1e-6),
    ("Mr_dot - 2C_r skew", 1e-13),
    ("task J qd_a vs difference on manifold", 1e-7),
    ("task Jdot qd_a vs second difference on manifold", 1e-5),
    ("power: dE/dt = tau . qd_a", 1e-12),
];

/// Figures measured only on mechanisms with loop closures.
pub const CLOSED_ONLY: &[&str] = &[
    "Phi(q) / length",
    "Phi_q S",
    "Phi_q: duals vs central difference",
    "bias: duals vs second difference",
    "Phi_q qdd + bias (reduced qdd)",
];

pub const LOWER: &[(&str, f64)] = &[
    ("M min/max eigenvalue", 1e-12),
    ("M_r min/max eigenvalue", 1e-12),
];

/// Runs every check at `samples` random consistent states of `model`.
pub fn check_properties(model: &NumericModel, seed: u64, samples: usize) -> Figures {
    let mut sampler = StateSampler::new(model, seed).unwrap();
    let mut f = Figures::default();
    let (n, na) = (model.n(), model.na());
    let length = model.length_scale;
    for _ in 0..samples {
        let State { q, qd_a, qd } = sampler.state().unwrap();
        let (qs, qds) = (q.as_slice(), qd.as_slice());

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
        let h = 1e-6;
        let m_plus = model.mass_matrix((&q + &qd * h).as_slice()).unwrap();
        let m_minus = model.mass_matrix((&q - &qd * h).as_slice()).unwrap();
        f.record(
            "Mdot: duals vs central difference",
            rel(
                &mdot,
                &((m_plus - m_minus) / (2.0 * h)),
                m.amax() * qd.amax(),
            ),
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
            let fd = DMatrix::from_fn(model.nc(), n, |_, _| 0.0);
            let mut fd = fd;
            for j in 0..n {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[j] += h;
                qm[j] -= h;
                let col = (model.closure_residual(qp.as_slice()).unwrap()
                    - model.closure_residual(qm.as_slice()).unwrap())
                    / (2.0 * h);
                fd.set_column(j, &col);
            }
            f.record(
                "Phi_q: duals vs central difference",
                rel(&phi_q, &fd, length),
            );
            let bias = model.closure_bias(qs, qds).unwrap();
            let h2 = 1e-3;
            let second = (model.closure_residual((&q + &qd * h2).as_slice()).unwrap() - phi * 2.0
                + model.closure_residual((&q - &qd * h2).as_slice()).unwrap())
                / (h2 * h2);
            f.record(
                "bias: duals vs second difference",
                relv(&bias, &second, length * qd.amax().powi(2)),
            );
        }

        // Motion along the manifold: q(t) = passive(qa + t qd_a), so q̇ = S q̇_a, q̈ = Ṡ q̇_a.
        let qa = q.rows(0, na).into_owned();
        let path = |t: f64| on_manifold(model, &(&qa + &qd_a * t), &q);
        let (q_p, q_m) = (path(h), path(-h));
        f.record(
            "S qd_a vs difference on manifold",
            relv(&qd, &((&q_p - &q_m) / (2.0 * h)), qd.amax()),
        );
        let h2 = 1e-3;
        let (q_p2, q_m2) = (path(h2), path(-h2));
        let sdot = model.projection_bias(qs, qd_a.as_slice()).unwrap();
        let second = (&q_p2 - &q * 2.0 + &q_m2) / (h2 * h2);
        f.record(
            "Sdot qd_a vs second difference on manifold",
            relv(&sdot, &second, qd.amax().powi(2)),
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
        let mr = |qq: &DVector<f64>| {
            model
                .reduced_dynamics(qq.as_slice(), qd_a.as_slice())
                .unwrap()
                .mass
        };
        let mr_fd = (mr(&q_p) - mr(&q_m)) / (2.0 * h);
        f.record(
            "Mr_dot: chain rule vs difference on manifold",
            rel(&mr_dot, &mr_fd, reduced.mass.amax() * qd_a.amax()),
        );
        let skew_r = &mr_dot - &c_r * 2.0;
        f.record(
            "Mr_dot - 2C_r skew",
            (&skew_r + skew_r.transpose()).amax() / mr_dot.amax().max(c_r.amax()),
        );

        // Task points.
        for task in 0..model.tasks.len() {
            let j = model.task_jacobian(task, qs).unwrap();
            let x = |qq: &DVector<f64>| model.task_position(task, qq.as_slice()).unwrap();
            let v = &j * &qd_a;
            f.record(
                "task J qd_a vs difference on manifold",
                relv(&v, &((x(&q_p) - x(&q_m)) / (2.0 * h)), length * qd_a.amax()),
            );
            let jdot = model.task_jdot_qd(task, qs, qd_a.as_slice()).unwrap();
            let second = (x(&q_p2) - x(&q) * 2.0 + x(&q_m2)) / (h2 * h2);
            f.record(
                "task Jdot qd_a vs second difference on manifold",
                relv(&jdot, &second, length * qd_a.amax().powi(2)),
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

pub fn energy_figures(model: &NumericModel, samples: &[crosscheck::Sample]) -> EnergyFigures {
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

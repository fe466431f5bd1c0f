//! Single precision against double: every shipped spec's `generated::single::<spec>` (the same
//! spec emitted with `[model] precision = "f32"`) evaluated at random consistent states of the
//! `f64` module, each output compared with the `f64` one relative to that output's largest
//! entry. States near a parallel singularity (|measure| < 0.05), where any precision loses
//! digits in proportion to 1/measure, are counted and left out. The worst errors are printed
//! (`cargo test -p generated --release --test single_precision -- --nocapture`) and bounded by
//! what single precision can hold after the arithmetic of a reduction: 1e-3 relative for M, τ
//! and λ; forward dynamics solves M_r q̈_a = τ − h_r, so its error is bounded by a thousand
//! single-precision epsilons times its sensitivity κ = cond(M_r) · (‖τ‖ + ‖h_r‖)/‖τ − h_r‖ (the
//! device + leg model's M_r mixes 50 g links with a 10 kg leg and is ill-conditioned near the
//! knee's extension).

use generated::{SPECS, single};

/// A small deterministic generator (xorshift64*), so the states are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// The largest |a − b| over the largest |a| (or 1 if that is smaller).
fn relative(a: &[f64], b: &[f32]) -> f64 {
    let scale = a.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - f64::from(*y)).abs())
        .fold(0.0, f64::max)
        / scale.max(1.0)
}

fn single_of<const K: usize>(v: &[f64; K]) -> [f32; K] {
    v.map(|x| x as f32)
}

#[derive(Default, Debug)]
struct Worst {
    states: usize,
    near_singular: usize,
    mass: f64,
    inverse: f64,
    forward: f64,
    forces: f64,
    /// Largest forward-dynamics error over (ε_f32 · κ), κ = cond(M_r) · (‖τ‖ + ‖h_r‖)/‖τ − h_r‖
    /// (the sensitivity of q̈_a = M_r⁻¹ (τ − h_r)), and the largest κ.
    forward_per_condition: f64,
    condition: f64,
}

/// The 2-norm condition number of a symmetric positive definite matrix, from its eigenvalues
/// for NA ≤ 2 and from a Frobenius bound (cond_F ≥ cond_2) above: an upper bound either way.
fn condition<const K: usize>(m: &[[f64; K]; K]) -> f64 {
    if K == 1 {
        return 1.0;
    }
    if K == 2 {
        let (a, b, d) = (m[0][0], m[0][1], m[1][1]);
        let mean = 0.5 * (a + d);
        let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
        return (mean + r) / (mean - r);
    }
    // ‖M‖_F ‖M⁻¹‖_F by Gauss–Jordan on a copy.
    let mut a = *m;
    let mut inv = [[0.0; K]; K];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for c in 0..K {
        let p = (c..K)
            .max_by(|x, y| a[*x][c].abs().total_cmp(&a[*y][c].abs()))
            .unwrap_or(c);
        a.swap(c, p);
        inv.swap(c, p);
        let d = a[c][c];
        for j in 0..K {
            a[c][j] /= d;
            inv[c][j] /= d;
        }
        for r in 0..K {
            if r != c {
                let f = a[r][c];
                for j in 0..K {
                    a[r][j] -= f * a[c][j];
                    inv[r][j] -= f * inv[c][j];
                }
            }
        }
    }
    let frob = |x: &[[f64; K]; K]| x.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    frob(m) * frob(&inv)
}

macro_rules! compare {
    ($spec:ident, $seed:expr) => {{
        use generated::$spec as d;
        use single::$spec as s;
        let (pd, ps) = (d::Params::default(), s::Params::default());
        let mut rng = Rng($seed);
        let mut w = Worst::default();
        let mut tries = 0;
        while w.states < 200 && tries < 20_000 {
            tries += 1;
            let mut qa = [0.0f64; d::NA];
            for (i, v) in qa.iter_mut().enumerate() {
                let (lo, hi) = d::JOINT_LIMITS[i];
                let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (-3.0, 3.0)
                };
                *v = rng.between(lo, hi);
            }
            let guess: [f64; d::N] = core::array::from_fn(|i| {
                let (lo, hi) = d::JOINT_LIMITS[i];
                if lo.is_finite() && hi.is_finite() {
                    0.5 * (lo + hi)
                } else if i < d::NA {
                    qa[i]
                } else {
                    0.0
                }
            });
            let Ok(q) = d::passive_coordinates(&pd, &qa, &guess) else {
                continue;
            };
            if d::parallel_measures(&pd, &q).iter().any(|m| m.abs() < 0.05) {
                w.near_singular += 1;
                continue;
            }
            let qd_a: [f64; d::NA] = core::array::from_fn(|_| rng.between(-1.0, 1.0));
            let qdd_a: [f64; d::NA] = core::array::from_fn(|_| rng.between(-2.0, 2.0));
            let (q32, qd32, qdd32) = (single_of(&q), single_of(&qd_a), single_of(&qdd_a));
            let m = d::mass_matrix(&pd, &q);
            let m32 = s::mass_matrix(&ps, &q32);
            let flat: Vec<f64> = m.iter().flatten().copied().collect();
            let flat32: Vec<f32> = m32.iter().flatten().copied().collect();
            w.mass = w.mass.max(relative(&flat, &flat32));
            let (Ok(tau), Ok(tau32)) = (
                d::inverse_dynamics(&pd, &q, &qd_a, &qdd_a),
                s::inverse_dynamics(&ps, &q32, &qd32, &qdd32),
            ) else {
                panic!(
                    "{}: inverse dynamics fails at a state both precisions should accept",
                    stringify!($spec)
                );
            };
            w.inverse = w.inverse.max(relative(&tau, &tau32));
            if let (Ok(a), Ok(a32), Ok(r)) = (
                d::forward_dynamics(&pd, &q, &qd_a, &tau),
                s::forward_dynamics(&ps, &q32, &qd32, &single_of(&tau)),
                d::reduced_dynamics(&pd, &q, &qd_a),
            ) {
                let e = relative(&a, &a32);
                // Sensitivity of q̈_a = M_r⁻¹ (τ − h_r): cond(M_r), times the cancellation in
                // τ − h_r.
                let inf = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let diff: Vec<f64> = tau.iter().zip(&r.bias).map(|(t, h)| t - h).collect();
                let cancellation = (inf(&tau) + inf(&r.bias)) / inf(&diff).max(1e-300);
                let cond = condition(&r.mass) * cancellation;
                w.forward = w.forward.max(e);
                w.condition = w.condition.max(cond);
                w.forward_per_condition = w
                    .forward_per_condition
                    .max(e / (f64::from(f32::EPSILON) * cond));
            }
            if let (Ok(l), Ok(l32)) = (
                d::constraint_forces(&pd, &q, &qd_a, &qdd_a),
                s::constraint_forces(&ps, &q32, &qd32, &qdd32),
            ) {
                w.forces = w.forces.max(relative(&l, &l32));
            }
            w.states += 1;
        }
        assert!(
            w.states >= 100,
            "{}: only {} consistent states",
            stringify!($spec),
            w.states
        );
        println!(
            "{:16} {:4} states ({:4} near-singular left out): M {:.1e}  τ {:.1e}  λ {:.1e}  q̈_a {:.1e} (κ ≤ {:.1e}; {:.2} ε·κ)",
            stringify!($spec),
            w.states,
            w.near_singular,
            w.mass,
            w.inverse,
            w.forces,
            w.forward,
            w.condition,
            w.forward_per_condition
        );
        assert!(
            w.forward_per_condition < 1000.0,
            "{}: f32 forward_dynamics is off by {:.1} ε·κ",
            stringify!($spec),
            w.forward_per_condition
        );
        for (what, e) in [
            ("mass_matrix", w.mass),
            ("inverse_dynamics", w.inverse),
            ("constraint_forces", w.forces),
        ] {
            assert!(
                e < 1e-3,
                "{}: f32 {what} is off by {e:e} relative to f64",
                stringify!($spec)
            );
        }
        stringify!($spec)
    }};
}

#[test]
fn single_precision_stays_within_a_thousandth_of_double() {
    let compared = [
        compare!(double_pendulum, 1),
        compare!(four_bar, 2),
        compare!(knee_5bar, 3),
        compare!(knee_5bar_leg, 4),
        compare!(serial_chain_7, 5),
        compare!(slider_crank, 6),
        compare!(spatial_arm, 7),
        compare!(ur5, 8),
    ];
    // Every shipped spec is compared (a new spec must be added above).
    for spec in SPECS {
        assert!(compared.contains(&spec), "`{spec}` is not compared in f32");
    }
}

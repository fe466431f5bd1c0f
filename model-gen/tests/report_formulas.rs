//! The report's "done when": every formula a report prints evaluates to the same numbers as the
//! generated code. For each shipped spec, every expression behind a printed formula (the very
//! `ExprId` the document prints, run as an engine `Program` in f64) is compared at random states
//! with the function of `generated::<spec>` it documents; the printed recipes (circle
//! intersections of the loops and of the inverse kinematics, the half-angle form of Eq. 9, S,
//! the reduced dynamics, the constraint forces) are run on the printed expressions and compared
//! with the generated solvers; and the plain-text forms at the end of `equations.md` are parsed
//! back and evaluated, to show that the printed text itself is faithful.
//!
//! The dispatch over `Quantity` has no wildcard arm: a new kind of printed formula does not
//! compile here until it is checked.

// Indices mirror the formulas (M[i][j], S[k][a]): loops over them read better than iterators.
#![allow(clippy::needless_range_loop)]

use model_gen::mechanics::Model;
use model_gen::report::{
    Evaluator, HalfAnglePart, PLAIN_TEXT_HEADING, Quantity, Report, Side, plain_label, render,
    wrap_angle,
};
use model_spec::{Inertia, Kind, Linkage};
use std::collections::{BTreeMap, HashMap};

/// Deterministic xorshift: the test needs reproducible states, not a random-number crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

type Mat = Vec<Vec<f64>>;
/// Reduced mass, bias and gravity.
type ReducedParts = (Mat, Vec<f64>, Vec<f64>);
/// A generated function of q, of (q, q̇) or (q, q̇_a), and of (q, q̇_a, q̈_a), behind slices.
type Of1<'a, T> = Box<dyn Fn(&[f64]) -> T + 'a>;
type Of2<'a, T> = Box<dyn Fn(&[f64], &[f64]) -> T + 'a>;
type Of3<'a, T> = Box<dyn Fn(&[f64], &[f64], &[f64]) -> T + 'a>;
/// Inverse kinematics of a target.
type Ik<'a> = Box<dyn Fn([f64; 2]) -> Option<Vec<f64>> + 'a>;

/// A task point's generated functions.
struct Task<'a> {
    position: Of1<'a, Vec<f64>>,
    jacobian: Of1<'a, Mat>,
    bias: Of2<'a, Vec<f64>>,
    /// Inverse kinematics in the default working modes, and the serial measures.
    ik: Option<(Ik<'a>, Of1<'a, Vec<f64>>)>,
}

/// One generated module behind slices and vectors.
struct Generated<'a> {
    parameters: Vec<(&'static str, f64)>,
    mass: Of1<'a, Mat>,
    coriolis: Of2<'a, Mat>,
    gravity: Of1<'a, Vec<f64>>,
    kinetic: Of2<'a, f64>,
    potential: Of1<'a, f64>,
    residual: Of1<'a, Vec<f64>>,
    jacobian: Of1<'a, Mat>,
    bias: Of2<'a, Vec<f64>>,
    passive: Of2<'a, Option<Vec<f64>>>,
    parallel: Of1<'a, Vec<f64>>,
    velocity_map: Of1<'a, Option<Mat>>,
    acceleration_bias: Of2<'a, Option<Vec<f64>>>,
    /// Reduced mass, bias and gravity.
    reduced: Of2<'a, Option<ReducedParts>>,
    forces: Of3<'a, Option<Vec<f64>>>,
    tasks: Vec<Task<'a>>,
}

fn arr<const K: usize>(v: &[f64]) -> [f64; K] {
    v.try_into().expect("length matches the generated module")
}

fn rows<const R: usize, const C: usize>(m: [[f64; C]; R]) -> Mat {
    m.iter().map(|r| r.to_vec()).collect()
}

macro_rules! generated {
    ($m:ident, tasks: [$(($pos:ident, $jac:ident, $bias:ident $(, ik: $ik:ident, $modes:ident, $serial:ident)?)),*]) => {{
        use generated::$m as g;
        const N: usize = g::N;
        const NA: usize = g::NA;
        let p = g::Params::default();
        Generated {
            parameters: g::PARAMETERS.iter().copied().zip(p.values()).collect(),
            mass: Box::new(move |q| rows(g::mass_matrix(&p, &arr::<N>(q)))),
            coriolis: Box::new(move |q, qd| rows(g::coriolis_matrix(&p, &arr::<N>(q), &arr::<N>(qd)))),
            gravity: Box::new(move |q| g::gravity_vector(&p, &arr::<N>(q)).to_vec()),
            kinetic: Box::new(move |q, qd| g::kinetic_energy(&p, &arr::<N>(q), &arr::<N>(qd))),
            potential: Box::new(move |q| g::potential_energy(&p, &arr::<N>(q))),
            residual: Box::new(move |q| g::closure_residual(&p, &arr::<N>(q)).to_vec()),
            jacobian: Box::new(move |q| rows(g::closure_jacobian(&p, &arr::<N>(q)))),
            bias: Box::new(move |q, qd| g::closure_bias(&p, &arr::<N>(q), &arr::<N>(qd)).to_vec()),
            passive: Box::new(move |qa, guess| {
                g::passive_coordinates(&p, &arr::<NA>(qa), &arr::<N>(guess)).ok().map(|q| q.to_vec())
            }),
            parallel: Box::new(move |q| g::parallel_measures(&p, &arr::<N>(q)).to_vec()),
            velocity_map: Box::new(move |q| g::velocity_map(&p, &arr::<N>(q)).ok().map(rows)),
            acceleration_bias: Box::new(move |q, qda| {
                g::acceleration_bias(&p, &arr::<N>(q), &arr::<NA>(qda)).ok().map(|v| v.to_vec())
            }),
            reduced: Box::new(move |q, qda| {
                g::reduced_dynamics(&p, &arr::<N>(q), &arr::<NA>(qda))
                    .ok()
                    .map(|r| (rows(r.mass), r.bias.to_vec(), r.gravity.to_vec()))
            }),
            forces: Box::new(move |q, qda, qdda| {
                g::constraint_forces(&p, &arr::<N>(q), &arr::<NA>(qda), &arr::<NA>(qdda))
                    .ok()
                    .map(|v| v.to_vec())
            }),
            tasks: vec![$(Task {
                position: Box::new(move |q| g::$pos(&p, &arr::<N>(q)).to_vec()),
                jacobian: Box::new(move |q| rows(g::$jac(&p, &arr::<N>(q)))),
                bias: Box::new(move |q, qd| g::$bias(&p, &arr::<N>(q), &arr::<N>(qd)).to_vec()),
                ik: generated!(@ik g, p, N $(, $ik, $modes, $serial)?),
            }),*],
        }
    }};
    (@ik $g:ident, $p:ident, $n:ident) => { None };
    (@ik $g:ident, $p:ident, $n:ident, $ik:ident, $modes:ident, $serial:ident) => {
        Some((
            Box::new(move |t: [f64; 2]| $g::$ik(&$p, &t, &$g::$modes).ok().map(|q| q.to_vec()))
                as Ik<'static>,
            Box::new(move |q: &[f64]| $g::$serial(&$p, &arr::<$n>(q)).to_vec())
                as Of1<'static, Vec<f64>>,
        ))
    };
}

fn load(name: &str) -> Linkage {
    let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
    let source = std::fs::read_to_string(&path).unwrap();
    model_spec::parse_at(&source, &format!("model-spec/specs/{name}.toml"), &path).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[track_caller]
fn assert_close(what: &str, printed: f64, generated: f64, tol: f64) {
    assert!(
        printed.is_finite() && close(printed, generated, tol),
        "{what}: the report's formula gives {printed}, the generated code {generated}"
    );
}

fn angle_close(a: f64, b: f64) -> bool {
    (wrap_angle(a - b, 0.0)).abs() < 1e-9
}

/// Random actuated coordinates within their limits (or ±3 rad), and the passive ones from the
/// generated solver (`None` where it refuses: the loops do not close, or Newton lands in the
/// other assembly mode).
fn manifold_state(
    report: &Report,
    code: &Generated,
    rng: &mut Rng,
) -> (Vec<f64>, Option<Vec<f64>>) {
    let (n, na) = (report.model.n(), report.model.na());
    let qa: Vec<f64> = (0..na)
        .map(|i| {
            let j = report.model.coordinates[i].joint;
            let (lo, hi) = report.model.linkage.joints[j].limits.unwrap_or((-3.0, 3.0));
            rng.range(lo, hi)
        })
        .collect();
    let guess: Vec<f64> = (0..n).map(|i| report.limit_midpoint(i)).collect();
    let q = (code.passive)(&qa, &guess);
    (qa, q)
}

/// Values every body's mass, planar inertia and the gravity vector take.
fn mechanics_values(l: &Linkage) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let v: BTreeMap<String, f64> = l.parameter_values(&Default::default()).unwrap();
    let masses = l.bodies.iter().map(|b| b.mass.eval(&v)).collect();
    let inertias = l
        .bodies
        .iter()
        .map(|b| match &b.inertia {
            Inertia::Planar(e) => e.eval(&v),
            Inertia::Full(e) => e[2].eval(&v),
        })
        .collect();
    let gravity = l.gravity.iter().map(|e| e.eval(&v)).collect();
    (masses, inertias, gravity)
}

/// Checks every formula of the report of `name` against `code`; returns how many comparisons
/// were made.
fn check(name: &str, code: &Generated) -> usize {
    let linkage = load(name);
    let model = Model::derive(&linkage).unwrap();
    let report = Report::build(&model).unwrap();
    let eval = Evaluator::new(&report);
    let (n, na, nc) = (report.model.n(), report.model.na(), report.model.nc());
    let planar = linkage.kind == Kind::Planar;
    let dims = if planar { 2 } else { 3 };
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ name.len() as u64);
    let mut comparisons = 0;

    // The parameter values the report shows are the generated ones.
    for (pname, v) in &code.parameters {
        assert_close(
            &format!("parameter {pname}"),
            report.values[*pname],
            *v,
            1e-12,
        );
        comparisons += 1;
    }

    // Free states: every formula over (q, q̇) alone.
    for _ in 0..24 {
        let q: Vec<f64> = (0..n).map(|_| rng.range(-3.0, 3.0)).collect();
        let qd: Vec<f64> = (0..n).map(|_| rng.range(-2.0, 2.0)).collect();
        let m = (code.mass)(&q);
        let c = (code.coriolis)(&q, &qd);
        let g = (code.gravity)(&q);
        let jac = (code.jacobian)(&q);
        let res = (code.residual)(&q);
        let bias = (code.bias)(&q, &qd);
        let parallel = (code.parallel)(&q);
        let mut com = vec![vec![0.0; dims]; linkage.bodies.len()];
        let mut vel = vec![vec![0.0; dims]; linkage.bodies.len()];
        let mut omega = vec![f64::NAN; linkage.bodies.len()];
        let mut points = BTreeMap::new();
        let value = |quantity: Quantity| eval.formula(quantity, &q, &qd).unwrap();
        for (quantity, _) in report.formulas() {
            let what = format!("{name} {quantity:?}");
            // Recipe parts need the point of their dyad (and λ, q̈): evaluated further down.
            let on_manifold_only = matches!(
                quantity,
                Quantity::LoopCentre { .. }
                    | Quantity::LoopRadiusSq { .. }
                    | Quantity::LoopAngle { .. }
                    | Quantity::IkCentre { .. }
                    | Quantity::IkRadiusSq { .. }
                    | Quantity::IkAngle { .. }
                    | Quantity::HalfAngle { .. }
                    | Quantity::ConstraintLhs { .. }
                    | Quantity::ConstraintRhs { .. }
            );
            let printed = if on_manifold_only {
                f64::NAN
            } else {
                value(quantity)
            };
            let expected = match quantity {
                Quantity::ParameterDefinition { parameter } => {
                    Some(report.values[&linkage.parameters[parameter].name])
                }
                Quantity::MassMatrix { row, col } => Some(m[row][col]),
                Quantity::Coriolis { row, col } => Some(c[row][col]),
                Quantity::CoriolisForce { row } => {
                    Some((0..n).map(|j| c[row][j] * qd[j]).sum::<f64>())
                }
                Quantity::Gravity { row } => Some(g[row]),
                Quantity::KineticEnergy => Some((code.kinetic)(&q, &qd)),
                Quantity::PotentialEnergy => Some((code.potential)(&q)),
                Quantity::KineticEnergyPartial { coordinate } => {
                    let h = 1e-6;
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[coordinate] += h;
                    qm[coordinate] -= h;
                    let d = ((code.kinetic)(&qp, &qd) - (code.kinetic)(&qm, &qd)) / (2.0 * h);
                    assert_close(&what, printed, d, 1e-6);
                    comparisons += 1;
                    None
                }
                Quantity::ComPosition { body, axis } => {
                    com[body][axis] = printed;
                    None
                }
                Quantity::ComVelocity { body, axis } => {
                    vel[body][axis] = printed;
                    // The time derivative of the printed position along q̇.
                    let h = 1e-6;
                    let at = |s: f64| {
                        let qs: Vec<f64> = (0..n).map(|i| q[i] + s * qd[i]).collect();
                        eval.formula(Quantity::ComPosition { body, axis }, &qs, &qd)
                            .unwrap()
                    };
                    assert_close(&what, printed, (at(h) - at(-h)) / (2.0 * h), 1e-6);
                    comparisons += 1;
                    None
                }
                Quantity::AngularVelocity { body } => {
                    omega[body] = printed;
                    None
                }
                Quantity::ClosurePoint {
                    closure,
                    side,
                    axis,
                } => {
                    points.insert((closure, side, axis), printed);
                    None
                }
                Quantity::ClosureResidual { row } => Some(res[row]),
                Quantity::ClosureJacobian { row, col } => Some(jac[row][col]),
                Quantity::ClosureBias { row } => Some(bias[row]),
                Quantity::ParallelMeasure { step } => Some(parallel[step]),
                Quantity::TaskPosition { task, axis } => {
                    Some((code.tasks[task].position)(&q)[axis])
                }
                Quantity::TaskJacobian { task, row, col } => {
                    Some((code.tasks[task].jacobian)(&q)[row][col])
                }
                Quantity::TaskBias { task, row } => Some((code.tasks[task].bias)(&q, &qd)[row]),
                Quantity::SerialMeasure { task, chain } => {
                    let serial = code.tasks[task].ik.as_ref().map(|ik| (ik.1)(&q));
                    Some(serial.expect("a serial measure is printed only with IK")[chain])
                }
                // The recipes and the constraint rows are checked on the manifold, below.
                Quantity::LoopCentre { .. }
                | Quantity::LoopRadiusSq { .. }
                | Quantity::LoopAngle { .. }
                | Quantity::IkCentre { .. }
                | Quantity::IkRadiusSq { .. }
                | Quantity::IkAngle { .. }
                | Quantity::HalfAngle { .. }
                | Quantity::ConstraintLhs { .. }
                | Quantity::ConstraintRhs { .. } => None,
            };
            if let Some(expected) = expected {
                assert_close(&what, printed, expected, 1e-9);
                comparisons += 1;
            }
        }
        // Φ = p_a − p_b from the printed points.
        for (k, rows) in report.model.closures.rows.iter().enumerate() {
            for (axis, r) in rows.clone().enumerate() {
                let d = points[&(k, Side::A, axis)] - points[&(k, Side::B, axis)];
                assert_close(&format!("{name} p_a - p_b of closure {k}"), d, res[r], 1e-9);
                comparisons += 1;
            }
        }
        // V = −Σ m g·p and K = ½ Σ (m |v|² + J ω²) from the printed centroids.
        let (masses, inertias, gravity) = mechanics_values(&linkage);
        let v: f64 = (0..linkage.bodies.len())
            .map(|b| -masses[b] * (0..dims).map(|d| gravity[d] * com[b][d]).sum::<f64>())
            .sum();
        assert_close(
            &format!("{name} V from the centroids"),
            v,
            (code.potential)(&q),
            1e-9,
        );
        comparisons += 1;
        if planar {
            let k: f64 = (0..linkage.bodies.len())
                .map(|b| {
                    0.5 * masses[b] * vel[b].iter().map(|x| x * x).sum::<f64>()
                        + 0.5 * inertias[b] * omega[b] * omega[b]
                })
                .sum();
            assert_close(
                &format!("{name} K from the centroids"),
                k,
                (code.kinetic)(&q, &qd),
                1e-9,
            );
            comparisons += 1;
        }
    }

    // On the manifold: the loop recipe, the inverse kinematics, S, the reduced dynamics and
    // the constraint forces.
    let (mut on_manifold, mut refused) = (0, 0);
    for _ in 0..200 {
        if on_manifold >= 24 {
            break;
        }
        let guess: Vec<f64> = (0..n).map(|i| report.limit_midpoint(i)).collect();
        let (qa, q) = manifold_state(&report, code, &mut rng);
        let Some(q) = q else {
            // Where the generated solver refuses, so does the printed recipe.
            let recipe = eval.passive_coordinates(&qa, &guess);
            assert!(
                recipe.is_err(),
                "{name}: the recipe assembles {qa:?}, the generated code does not: {recipe:?}"
            );
            refused += 1;
            continue;
        };
        on_manifold += 1;
        let recipe = eval.passive_coordinates(&qa, &guess).unwrap();
        for i in 0..n {
            assert!(
                angle_close(recipe[i], q[i]) && close(recipe[i], q[i], 1e-8),
                "{name}: the printed loop recipe gives {:?}, the generated solver {:?}",
                recipe,
                q
            );
            comparisons += 1;
        }
        for (t, task) in code.tasks.iter().enumerate() {
            let Some((ik, _)) = &task.ik else { continue };
            let p = (task.position)(&q);
            let target = [p[0], p[1]];
            let Some(expected) = ik(target) else {
                let mine = eval.inverse_kinematics(t, target);
                assert!(
                    mine.is_err(),
                    "{name}: the IK recipe solves {target:?}, the generated IK does not"
                );
                continue;
            };
            let got = eval.inverse_kinematics(t, target).unwrap();
            for i in 0..n {
                assert!(
                    close(got[i], expected[i], 1e-8),
                    "{name}: the printed IK recipe gives {got:?}, the generated IK {expected:?}"
                );
                comparisons += 1;
            }
            let chains = report.ik[t].as_ref().unwrap();
            for (c, chain) in chains.iter().enumerate() {
                let half = eval.half_angle(t, c, target).unwrap();
                assert!(
                    angle_close(half, expected[chain.unknowns[0]]),
                    "{name}: the half-angle form (Eq. 9) gives {half}, the generated IK {}",
                    expected[chain.unknowns[0]]
                );
                comparisons += 1;
                // Δ, printed on its own, is 4 r1² ρ² − (ρ² + r1² − r2²)² (the circle-intersection
                // form of the same chain).
                let mut extra = HashMap::new();
                extra.insert(report.targets[t][0], target[0]);
                extra.insert(report.targets[t][1], target[1]);
                let part = |q: Quantity| report.expr(q).unwrap();
                let v = eval
                    .eval_many(
                        &[
                            part(Quantity::IkCentre {
                                task: t,
                                chain: c,
                                axis: 0,
                            }),
                            part(Quantity::IkCentre {
                                task: t,
                                chain: c,
                                axis: 1,
                            }),
                            part(Quantity::IkRadiusSq {
                                task: t,
                                chain: c,
                                centre: 0,
                            }),
                            part(Quantity::IkRadiusSq {
                                task: t,
                                chain: c,
                                centre: 1,
                            }),
                            part(Quantity::HalfAngle {
                                task: t,
                                chain: c,
                                part: HalfAnglePart::Discriminant,
                            }),
                        ],
                        &q,
                        &vec![0.0; n],
                        &extra,
                    )
                    .unwrap();
                let rho2 = (target[0] - v[0]).powi(2) + (target[1] - v[1]).powi(2);
                let delta = 4.0 * v[2] * rho2 - (rho2 + v[2] - v[3]).powi(2);
                assert_close(&format!("{name} Delta of chain {c}"), v[4], delta, 1e-9);
                comparisons += 1;
            }
        }
        let qd_a: Vec<f64> = (0..na).map(|_| rng.range(-2.0, 2.0)).collect();
        let qdd_a: Vec<f64> = (0..na).map(|_| rng.range(-5.0, 5.0)).collect();
        let mine = eval.reduced(&q, &qd_a).unwrap();
        let s = (code.velocity_map)(&q).unwrap();
        let (mr, hr, gr) = (code.reduced)(&q, &qd_a).unwrap();
        for i in 0..n {
            for j in 0..na {
                assert_close(
                    &format!("{name} S[{i}][{j}]"),
                    mine.velocity_map[i][j],
                    s[i][j],
                    1e-8,
                );
            }
        }
        for a in 0..na {
            for b in 0..na {
                assert_close(
                    &format!("{name} M_r[{a}][{b}]"),
                    mine.mass[a][b],
                    mr[a][b],
                    1e-8,
                );
            }
            assert_close(&format!("{name} h_r[{a}]"), mine.bias[a], hr[a], 1e-8);
            assert_close(&format!("{name} G_r[{a}]"), mine.gravity[a], gr[a], 1e-8);
        }
        comparisons += n * na + na * na + 2 * na;
        let lambda = (code.forces)(&q, &qd_a, &qdd_a).unwrap();
        let my_lambda = eval.constraint_forces(&q, &qd_a, &qdd_a).unwrap();
        for r in 0..nc {
            assert_close(
                &format!("{name} lambda[{r}]"),
                my_lambda[r],
                lambda[r],
                1e-7,
            );
            comparisons += 1;
        }
        // The printed constraint rows hold at the generated λ and q̈ = S q̈_a + Ṡ q̇_a.
        let sqd = (code.acceleration_bias)(&q, &qd_a).unwrap();
        let qd: Vec<f64> = (0..n)
            .map(|i| (0..na).map(|j| s[i][j] * qd_a[j]).sum())
            .collect();
        let qdd: Vec<f64> = (0..n)
            .map(|i| (0..na).map(|j| s[i][j] * qdd_a[j]).sum::<f64>() + sqd[i])
            .collect();
        let mut extra = HashMap::new();
        for (r, l) in report.multipliers.iter().enumerate() {
            extra.insert(*l, lambda[r]);
        }
        for c in &report.model.coordinates {
            if let model_gen::sym::SymbolKind::Acceleration(i) =
                report.model.arena.symbol(c.qdd).kind
            {
                extra.insert(c.qdd, qdd[i]);
            }
        }
        for i in na..n {
            let lhs = report
                .expr(Quantity::ConstraintLhs { coordinate: i })
                .unwrap();
            let rhs = report
                .expr(Quantity::ConstraintRhs { coordinate: i })
                .unwrap();
            let v = eval.eval_many(&[lhs, rhs], &q, &qd, &extra).unwrap();
            assert_close(&format!("{name} constraint row {i}"), v[0], v[1], 1e-7);
            comparisons += 1;
        }
    }
    assert!(
        on_manifold >= 10,
        "{name}: only {on_manifold} assembled states"
    );
    eprintln!("{name}: {on_manifold} assembled states, {refused} refused by both");
    comparisons
}

// ----- the plain text -------------------------------------------------------------------------

/// A parser of the engine's plain-text printer: `+ - * / ^`, unary minus, calls of
/// sin cos sqrt abs atan2, numbers, names.
struct Parser<'a> {
    s: &'a [u8],
    i: usize,
    vars: &'a HashMap<String, f64>,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i] == b' ' {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn expr(&mut self) -> f64 {
        let mut v = self.term();
        loop {
            if self.eat(b'+') {
                v += self.term();
            } else if self.eat(b'-') {
                v -= self.term();
            } else {
                return v;
            }
        }
    }

    fn term(&mut self) -> f64 {
        let mut v = self.unary();
        loop {
            if self.eat(b'*') {
                v *= self.unary();
            } else if self.eat(b'/') {
                v /= self.unary();
            } else {
                return v;
            }
        }
    }

    fn unary(&mut self) -> f64 {
        if self.eat(b'-') {
            -self.unary()
        } else {
            self.power()
        }
    }

    fn power(&mut self) -> f64 {
        let base = self.atom();
        if self.eat(b'^') {
            let neg = self.eat(b'-');
            let start = self.i;
            while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
                self.i += 1;
            }
            let k: i32 = std::str::from_utf8(&self.s[start..self.i])
                .unwrap()
                .parse()
                .unwrap();
            base.powi(if neg { -k } else { k })
        } else {
            base
        }
    }

    fn atom(&mut self) -> f64 {
        if self.eat(b'(') {
            let v = self.expr();
            assert!(self.eat(b')'), "unbalanced parenthesis");
            return v;
        }
        self.ws();
        let start = self.i;
        let c = self.s[self.i];
        if c.is_ascii_digit() || c == b'.' {
            while self.i < self.s.len()
                && (self.s[self.i].is_ascii_digit()
                    || self.s[self.i] == b'.'
                    || self.s[self.i] == b'e'
                    || (matches!(self.s[self.i], b'-' | b'+') && self.s[self.i - 1] == b'e'))
            {
                self.i += 1;
            }
            return std::str::from_utf8(&self.s[start..self.i])
                .unwrap()
                .parse()
                .unwrap();
        }
        while self.i < self.s.len()
            && (self.s[self.i].is_ascii_alphanumeric() || self.s[self.i] == b'_')
        {
            self.i += 1;
        }
        let name = std::str::from_utf8(&self.s[start..self.i])
            .unwrap()
            .to_string();
        if self.eat(b'(') {
            let a = self.expr();
            let v = if name == "atan2" {
                assert!(self.eat(b','));
                let b = self.expr();
                a.atan2(b)
            } else {
                match name.as_str() {
                    "sin" => a.sin(),
                    "cos" => a.cos(),
                    "sqrt" => a.sqrt(),
                    "abs" => a.abs(),
                    other => panic!("unknown function {other}"),
                }
            };
            assert!(self.eat(b')'), "unbalanced call");
            return v;
        }
        *self
            .vars
            .get(&name)
            .unwrap_or_else(|| panic!("unknown name `{name}`"))
    }
}

fn parse_eval(text: &str, vars: &HashMap<String, f64>) -> f64 {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
        vars,
    };
    let v = p.expr();
    p.ws();
    assert_eq!(p.i, text.len(), "trailing text in `{text}`");
    v
}

/// The generated values the plain-text labels name, at (q, q̇).
fn generated_values(
    report: &Report,
    code: &Generated,
    q: &[f64],
    qd: &[f64],
) -> HashMap<String, f64> {
    let mut out = HashMap::new();
    let n = q.len();
    let mut put = |k: String, v: f64| {
        out.insert(k, v);
    };
    for (i, r) in (code.mass)(q).iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            put(format!("mass_matrix[{i}][{j}]"), *v);
        }
    }
    for (i, r) in (code.coriolis)(q, qd).iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            put(format!("coriolis_matrix[{i}][{j}]"), *v);
        }
    }
    for (i, v) in (code.gravity)(q).iter().enumerate() {
        put(format!("gravity_vector[{i}]"), *v);
    }
    put("kinetic_energy".into(), (code.kinetic)(q, qd));
    put("potential_energy".into(), (code.potential)(q));
    for (i, v) in (code.residual)(q).iter().enumerate() {
        put(format!("closure_residual[{i}]"), *v);
    }
    for (i, r) in (code.jacobian)(q).iter().enumerate() {
        for (j, v) in r.iter().enumerate().take(n) {
            put(format!("closure_jacobian[{i}][{j}]"), *v);
        }
    }
    for (i, v) in (code.bias)(q, qd).iter().enumerate() {
        put(format!("closure_bias[{i}]"), *v);
    }
    for (i, v) in (code.parallel)(q).iter().enumerate() {
        put(format!("parallel_measures[{i}]"), *v);
    }
    for (t, task) in code.tasks.iter().enumerate() {
        let tn = report.model.linkage.task_points[t].name.to_lowercase();
        for (i, v) in (task.position)(q).iter().enumerate() {
            put(format!("{tn}_position[{i}]"), *v);
        }
        for (i, r) in (task.jacobian)(q).iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                put(format!("{tn}_jacobian_tree[{i}][{j}]"), *v);
            }
        }
        for (i, v) in (task.bias)(q, qd).iter().enumerate() {
            put(format!("{tn}_bias_tree[{i}]"), *v);
        }
        if let Some((_, serial)) = &task.ik {
            for (i, v) in serial(q).iter().enumerate() {
                put(format!("{tn}_serial_measures[{i}]"), *v);
            }
        }
    }
    out
}

/// Parses the plain-text appendix of the rendered `equations.md` and evaluates every line.
fn check_plain_text(name: &str, code: &Generated) -> usize {
    let linkage = load(name);
    let model = Model::derive(&linkage).unwrap();
    let report = Report::build(&model).unwrap();
    let files = render(&linkage).unwrap();
    let md = &files.iter().find(|(f, _)| *f == "equations.md").unwrap().1;
    let appendix = md
        .split(PLAIN_TEXT_HEADING)
        .nth(1)
        .expect("plain-text appendix");
    let block = appendix
        .split("```text\n")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    let lines: Vec<(&str, &str)> = block
        .lines()
        .map(|l| l.split_once(" = ").expect("`label = expression`"))
        .collect();
    // Every formula with a generated counterpart is in the appendix, once.
    let expected: Vec<String> = report
        .formulas()
        .filter_map(|(q, _)| plain_label(&report, q))
        .collect();
    assert_eq!(lines.len(), expected.len(), "{name}: appendix lines");
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let values = report.values.clone();
    let mut count = 0;
    for _ in 0..10 {
        let n = model.n();
        let q: Vec<f64> = (0..n).map(|_| rng.range(-3.0, 3.0)).collect();
        let qd: Vec<f64> = (0..n).map(|_| rng.range(-2.0, 2.0)).collect();
        let mut vars: HashMap<String, f64> = values.iter().map(|(k, v)| (k.clone(), *v)).collect();
        for (i, c) in model.coordinates.iter().enumerate() {
            vars.insert(c.name.clone(), q[i]);
            vars.insert(format!("{}_dot", c.name), qd[i]);
        }
        let generated = generated_values(&report, code, &q, &qd);
        for (label, text) in &lines {
            let printed = parse_eval(text, &vars);
            let g = generated
                .get(*label)
                .unwrap_or_else(|| panic!("{name}: no generated value for `{label}`"));
            assert_close(&format!("{name} plain text of {label}"), printed, *g, 1e-9);
            count += 1;
        }
    }
    count
}

macro_rules! spec_tests {
    ($($test:ident, $plain:ident: $m:ident, tasks: $tasks:tt;)*) => {$(
        #[test]
        fn $test() {
            let code = generated!($m, tasks: $tasks);
            let n = check(stringify!($m), &code);
            eprintln!("{}: {n} comparisons", stringify!($m));
            assert!(n > 100);
        }

        #[test]
        fn $plain() {
            let code = generated!($m, tasks: $tasks);
            let n = check_plain_text(stringify!($m), &code);
            assert!(n > 0);
        }
    )*};
}

spec_tests! {
    knee_5bar_formulas, knee_5bar_plain_text: knee_5bar,
        tasks: [(foot_position, foot_jacobian_tree, foot_bias_tree, ik: foot_inverse_kinematics, FOOT_DEFAULT_WORKING_MODES, foot_serial_measures)];
    knee_5bar_leg_formulas, knee_5bar_leg_plain_text: knee_5bar_leg,
        tasks: [(foot_position, foot_jacobian_tree, foot_bias_tree, ik: foot_inverse_kinematics, FOOT_DEFAULT_WORKING_MODES, foot_serial_measures),
                (knee_position, knee_jacobian_tree, knee_bias_tree)];
    double_pendulum_formulas, double_pendulum_plain_text: double_pendulum,
        tasks: [(tip_position, tip_jacobian_tree, tip_bias_tree, ik: tip_inverse_kinematics, TIP_DEFAULT_WORKING_MODES, tip_serial_measures)];
    four_bar_formulas, four_bar_plain_text: four_bar,
        tasks: [(tip_position, tip_jacobian_tree, tip_bias_tree)];
    slider_crank_formulas, slider_crank_plain_text: slider_crank,
        tasks: [(tip_position, tip_jacobian_tree, tip_bias_tree)];
    serial_chain_7_formulas, serial_chain_7_plain_text: serial_chain_7,
        tasks: [(tip_position, tip_jacobian_tree, tip_bias_tree)];
}

/// The spatial arm's formulas (the plain text of its largest entries is not printed, so only
/// the expressions are checked).
#[test]
fn spatial_arm_formulas() {
    let code = generated!(spatial_arm, tasks: [(tip_position, tip_jacobian_tree, tip_bias_tree)]);
    assert!(check("spatial_arm", &code) > 100);
}

/// The UR5's formulas (six revolutes; like the spatial arm, only the expressions are checked).
#[test]
fn ur5_formulas() {
    let code = generated!(ur5, tasks: [(tool0_position, tool0_jacobian_tree, tool0_bias_tree)]);
    assert!(check("ur5", &code) > 100);
}

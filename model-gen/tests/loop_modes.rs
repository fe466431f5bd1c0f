//! Loops keep their declared assembly modes (issue 13): over dense grids of the input, the
//! evaluator's loop solve is compared with an independent search. The test has its own forward
//! kinematics (nalgebra rotations, written from the spec's frame convention), scans the passive
//! coordinates' limit box on a grid, polishes every promising cell by Newton's method on its own
//! Jacobian (exact, by dual numbers through that same kinematics: the project checks
//! derivatives with dual numbers, never with finite differences), and so knows which
//! assemblies exist at each input: inside the
//! limits or not, and with which sign of det ∂Φ/∂q_p (columns in model order). Wherever an
//! assembly in the declared mode exists inside the limits, the evaluator must return one (not a
//! refusal, not a state outside the limits); whatever it returns must close and be in the
//! declared mode.
//!
//! Mechanisms: a spatial RUSR four-bar (a crank, a universal joint, a ball-joint closure, a
//! rocker: each U-joint branch has both determinant signs) and a Stephenson-style triad (a
//! ternary link held by three binary links: two loops that only close together, one coupled
//! Newton group whose mode is the product of its loops' declared modes).

use model_gen::eval::Evaluator;
use model_gen::mechanics::Model;
use nalgebra::{Matrix3, Vector3};
use num_dual::{Dual64, DualNum};
use std::collections::BTreeMap;

/// Φ(q_p) at one input, on dual numbers (so that one closure gives values and exact
/// derivatives).
type Residual = Box<dyn Fn(Dual64, &[Dual64]) -> Vec<Dual64>>;

/// The independent side: the residual Φ(q_p) at one input, and the passive box.
struct Loop {
    residual: Residual,
    limits: Vec<(f64, f64)>,
}

/// A found assembly.
#[derive(Debug, Clone)]
struct Found {
    qp: Vec<f64>,
    positive: bool,
    in_limits: bool,
}

/// Φ at `qp` (no derivative seeded).
fn value(l: &Loop, qa: f64, qp: &[f64]) -> Vec<f64> {
    let x: Vec<Dual64> = qp.iter().map(|v| Dual64::from(*v)).collect();
    (l.residual)(Dual64::from(qa), &x)
        .iter()
        .map(|r| r.re)
        .collect()
}

/// ∂Φ/∂q_p, rows × columns, a column per seeded coordinate.
fn jacobian(l: &Loop, qa: f64, qp: &[f64]) -> Vec<Vec<f64>> {
    let n = qp.len();
    let cols: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let x: Vec<Dual64> = qp
                .iter()
                .enumerate()
                .map(|(i, v)| Dual64::new(*v, if i == k { 1.0 } else { 0.0 }))
                .collect();
            (l.residual)(Dual64::from(qa), &x)
                .iter()
                .map(|r| r.eps)
                .collect()
        })
        .collect();
    (0..n)
        .map(|r| (0..n).map(|c| cols[c][r]).collect())
        .collect()
}

fn det(m: &[Vec<f64>]) -> f64 {
    let n = m.len();
    let a = nalgebra::DMatrix::from_fn(n, n, |r, c| m[r][c]);
    a.determinant()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Newton from `start`; the converged point, if any.
fn polish(l: &Loop, qa: f64, start: &[f64]) -> Option<Vec<f64>> {
    let mut x = start.to_vec();
    for _ in 0..50 {
        let r = value(l, qa, &x);
        if norm(&r) < 1e-13 {
            return Some(x);
        }
        let j = jacobian(l, qa, &x);
        let n = x.len();
        let a = nalgebra::DMatrix::from_fn(n, n, |r, c| j[r][c]);
        let b = nalgebra::DVector::from_vec(r);
        let dx = a.lu().solve(&b)?;
        for k in 0..n {
            x[k] -= dx[k];
        }
    }
    (norm(&value(l, qa, &x)) < 1e-11).then_some(x)
}

/// Every assembly the grid search finds at `qa` (angles wrapped to the limits' window).
fn search(l: &Loop, qa: f64, cells: usize) -> Vec<Found> {
    let n = l.limits.len();
    let mut found: Vec<Found> = Vec::new();
    let total = cells.pow(n as u32);
    let mut scored: Vec<(f64, Vec<f64>)> = Vec::new();
    for i in 0..total {
        let mut idx = i;
        let x: Vec<f64> = l
            .limits
            .iter()
            .map(|(lo, hi)| {
                let c = idx % cells;
                idx /= cells;
                // Cells extend a little past the limits, so assemblies just outside are found.
                let (lo, hi) = (lo - 0.3, hi + 0.3);
                lo + (hi - lo) * (c as f64 + 0.5) / cells as f64
            })
            .collect();
        scored.push((norm(&value(l, qa, &x)), x));
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, x) in scored.iter().take(400) {
        let Some(mut qp) = polish(l, qa, x) else {
            continue;
        };
        for (k, (lo, hi)) in l.limits.iter().enumerate() {
            let mid = 0.5 * (lo + hi);
            qp[k] = mid + (qp[k] - mid + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
        }
        if found
            .iter()
            .any(|f| f.qp.iter().zip(&qp).all(|(a, b)| (a - b).abs() < 1e-6))
        {
            continue;
        }
        let d = det(&jacobian(l, qa, &qp));
        if d.abs() < 1e-6 {
            continue; // at a singularity the mode is not defined
        }
        let in_limits = qp
            .iter()
            .zip(&l.limits)
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi);
        found.push(Found {
            qp,
            positive: d > 0.0,
            in_limits,
        });
    }
    found
}

/// Checks the evaluator against the search over `inputs`; returns how many inputs had an
/// in-limits assembly in the declared mode (so the grid is known to exercise the rule).
fn check(spec: &str, l: &Loop, declared_positive: bool, inputs: &[f64], cells: usize) -> usize {
    let linkage = model_spec::parse_str(spec, "loop_modes.toml").expect("the test spec parses");
    let model = Model::derive(&linkage).expect("derives");
    let ev = Evaluator::new(&model, &BTreeMap::new()).expect("evaluator");
    let na = model.na();
    assert_eq!(na, 1);
    let mut exercised = 0;
    for &qa in inputs {
        let found = search(l, qa, cells);
        let wanted: Vec<&Found> = found
            .iter()
            .filter(|f| f.positive == declared_positive && f.in_limits)
            .collect();
        let got = ev.assemble(&[qa]);
        if !wanted.is_empty() {
            exercised += 1;
            let asm = got.as_ref().unwrap_or_else(|e| {
                panic!("q = {qa}: refused ({e}) though {:?} closes in the declared mode inside the limits", wanted[0].qp)
            });
            assert!(
                asm.outside_limits.is_empty(),
                "q = {qa}: returned {:?} outside the limits though {:?} is inside",
                &asm.q[na..],
                wanted[0].qp
            );
        }
        if let Ok(asm) = got {
            let qp = &asm.q[na..];
            assert!(
                norm(&value(l, qa, qp)) < 1e-9,
                "q = {qa}: {qp:?} does not close"
            );
            let d = det(&jacobian(l, qa, qp));
            assert_eq!(
                d > 0.0,
                declared_positive,
                "q = {qa}: {qp:?} is in the other assembly mode (det {d:.3e}); found {found:?}"
            );
        }
    }
    exercised
}

/// The rotation by `q` about the constant `axis` (Rodrigues: cos q I + (1 − cos q) u uᵀ +
/// sin q [u]×), on dual numbers.
fn rot(axis: [f64; 3], q: Dual64) -> Matrix3<Dual64> {
    let u = Vector3::from(axis).normalize();
    let (s, c) = (q.sin(), q.cos());
    let cross = Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0);
    let outer = u * u.transpose();
    Matrix3::from_fn(|r, k| {
        let identity = if r == k { 1.0 } else { 0.0 };
        c * identity + (-c + 1.0) * outer[(r, k)] + s * cross[(r, k)]
    })
}

/// A constant vector on dual numbers.
fn constant(v: [f64; 3]) -> Vector3<Dual64> {
    Vector3::from(v).map(Dual64::from)
}

const RUSR: &str = r#"
[model]
name = "rusr"
kind = "spatial"
gravity = [0.0, 0.0, -9.81]

[[bodies]]
name = "crank"
mass = 0.5
com = [0.05, 0.0, 0.0]
inertia = [0.0002, 0.001, 0.001, 0.0, 0.0, 0.0]

[[bodies]]
name = "yoke"
mass = 0.05
com = [0.0, 0.0, 0.0]
inertia = [0.00001, 0.00001, 0.00001, 0.0, 0.0, 0.0]

[[bodies]]
name = "coupler"
mass = 0.4
com = [0.0, 0.0, 0.225]
inertia = [0.007, 0.007, 0.0001, 0.0, 0.0, 0.0]
points = { ball = [0.0, 0.0, 0.45] }

[[bodies]]
name = "rocker"
mass = 0.6
com = [0.125, 0.0, 0.0]
inertia = [0.0001, 0.003, 0.003, 0.0, 0.0, 0.0]
points = { tip = [0.25, 0.0, 0.0] }

[[joints]]
coordinate = "q1"
type = "revolute"
parent = "ground"
child = "crank"
axis = [0.0, 0.0, 1.0]
actuated = true
limits = [-1.2, 1.2]

[[joints]]
coordinate = "q2"
type = "revolute"
parent = "ground"
child = "rocker"
origin = [0.3, 0.0, 0.2]
axis = [0.0, 1.0, 0.0]
limits = [-2.2, 1.2]

[[joints]]
coordinate = "q3"
type = "revolute"
parent = "crank"
child = "yoke"
origin = [0.1, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
limits = [-3.0, 3.0]

[[joints]]
coordinate = "q4"
type = "revolute"
parent = "yoke"
child = "coupler"
axis = [0.0, 1.0, 0.0]
limits = [-2.5, 2.5]

[[closures]]
name = "ball"
a = { body = "coupler", point = "ball" }
b = { body = "rocker", point = "tip" }
assembly_mode = "MODE"
"#;

/// The RUSR's Φ = p_ball − p_tip over (q2, q3, q4), model order.
fn rusr_loop() -> Loop {
    Loop {
        residual: Box::new(|q1, p| {
            let (q2, q3, q4) = (p[0], p[1], p[2]);
            let r1 = rot([0.0, 0.0, 1.0], q1);
            let u = r1 * constant([0.1, 0.0, 0.0]);
            let rc = r1 * rot([1.0, 0.0, 0.0], q3) * rot([0.0, 1.0, 0.0], q4);
            let ball = u + rc * constant([0.0, 0.0, 0.45]);
            let tip =
                constant([0.3, 0.0, 0.2]) + rot([0.0, 1.0, 0.0], q2) * constant([0.25, 0.0, 0.0]);
            (ball - tip).iter().copied().collect()
        }),
        limits: vec![(-2.2, 1.2), (-3.0, 3.0), (-2.5, 2.5)],
    }
}

fn grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

#[test]
fn rusr_finds_the_declared_mode_inside_the_limits() {
    let l = rusr_loop();
    let inputs = grid(-1.2, 1.2, 25);
    for (mode, positive) in [("positive", true), ("negative", false)] {
        let spec = RUSR.replace("MODE", mode);
        let exercised = check(&spec, &l, positive, &inputs, 18);
        eprintln!(
            "RUSR `{mode}`: {exercised} of {} inputs have an in-limits assembly in the mode",
            inputs.len()
        );
        assert!(
            exercised >= 5,
            "the grid exercises `{mode}` at {exercised} inputs only"
        );
    }
}

/// The triad's reference assembly at q1 = 0, from which the ground pivots are placed: crank
/// 0.15, binary link b1 0.4 at 0.8 rad, the ternary link at −0.3 rad (absolute) with its
/// points at (0.3, 0) and (0.15, 0.25), b2 (0.35) at 1.9 rad, b3 (0.3) at −0.5 rad.
fn triad_pivots() -> ([f64; 2], [f64; 2]) {
    let e = [0.15 + 0.4 * 0.8f64.cos(), 0.4 * 0.8f64.sin()];
    let (c, s) = ((-0.3f64).cos(), (-0.3f64).sin());
    let p2 = [e[0] + 0.3 * c, e[1] + 0.3 * s];
    let p3 = [e[0] + 0.15 * c - 0.25 * s, e[1] + 0.15 * s + 0.25 * c];
    let g2 = [p2[0] - 0.35 * 1.9f64.cos(), p2[1] - 0.35 * 1.9f64.sin()];
    let g3 = [p3[0] - 0.3 * (-0.5f64).cos(), p3[1] - 0.3 * (-0.5f64).sin()];
    (g2, g3)
}

fn triad_spec(mode2: &str, mode3: &str) -> String {
    let (g2, g3) = triad_pivots();
    format!(
        r#"
[model]
name = "triad"
kind = "planar"
gravity = [0.0, -9.81]

[[bodies]]
name = "crank"
mass = 0.3
com = [0.075, 0.0]
inertia = 0.0006
points = {{ tip = [0.15, 0.0] }}

[[bodies]]
name = "b1"
mass = 0.4
com = [0.2, 0.0]
inertia = 0.005
points = {{ end = [0.4, 0.0] }}

[[bodies]]
name = "ternary"
mass = 0.8
com = [0.15, 0.08]
inertia = 0.01
points = {{ p2 = [0.3, 0.0], p3 = [0.15, 0.25] }}

[[bodies]]
name = "b2"
mass = 0.35
com = [0.175, 0.0]
inertia = 0.0036
points = {{ end = [0.35, 0.0] }}

[[bodies]]
name = "b3"
mass = 0.3
com = [0.15, 0.0]
inertia = 0.0023
points = {{ end = [0.3, 0.0] }}

[[joints]]
coordinate = "q1"
type = "revolute"
parent = "ground"
child = "crank"
actuated = true
limits = [-0.6, 0.6]

[[joints]]
coordinate = "qb1"
type = "revolute"
parent = "crank"
child = "b1"
origin = [0.15, 0.0]
limits = [0.0, 1.6]

[[joints]]
coordinate = "qt"
type = "revolute"
parent = "b1"
child = "ternary"
origin = [0.4, 0.0]
limits = [-2.2, 0.0]

[[joints]]
coordinate = "qb2"
type = "revolute"
parent = "ground"
child = "b2"
origin = [{}, {}]
limits = [1.0, 2.8]

[[joints]]
coordinate = "qb3"
type = "revolute"
parent = "ground"
child = "b3"
origin = [{}, {}]
limits = [-1.4, 0.4]

[[closures]]
name = "c2"
a = {{ body = "ternary", point = "p2" }}
b = {{ body = "b2", point = "end" }}
assembly_mode = "{mode2}"

[[closures]]
name = "c3"
a = {{ body = "ternary", point = "p3" }}
b = {{ body = "b3", point = "end" }}
assembly_mode = "{mode3}"
"#,
        g2[0], g2[1], g3[0], g3[1]
    )
}

/// The triad's Φ = (p2 − end_b2, p3 − end_b3) over (qb1, qt, qb2, qb3), model order.
fn triad_loop() -> Loop {
    let (g2, g3) = triad_pivots();
    Loop {
        residual: Box::new(move |q1, p| {
            let (qb1, qt, qb2, qb3) = (p[0], p[1], p[2], p[3]);
            let c = [q1.cos() * 0.15, q1.sin() * 0.15];
            let a1 = q1 + qb1;
            let e = [c[0] + a1.cos() * 0.4, c[1] + a1.sin() * 0.4];
            let th = a1 + qt;
            let (ct, st) = (th.cos(), th.sin());
            let p2 = [e[0] + ct * 0.3, e[1] + st * 0.3];
            let p3 = [e[0] + ct * 0.15 - st * 0.25, e[1] + st * 0.15 + ct * 0.25];
            let e2 = [qb2.cos() * 0.35 + g2[0], qb2.sin() * 0.35 + g2[1]];
            let e3 = [qb3.cos() * 0.3 + g3[0], qb3.sin() * 0.3 + g3[1]];
            vec![p2[0] - e2[0], p2[1] - e2[1], p3[0] - e3[0], p3[1] - e3[1]]
        }),
        limits: vec![(0.0, 1.6), (-2.2, 0.0), (1.0, 2.8), (-1.4, 0.4)],
    }
}

#[test]
fn coupled_triad_lands_in_the_product_of_its_loops_modes() {
    let l = triad_loop();
    let inputs = grid(-0.6, 0.6, 13);
    for (m2, m3, positive) in [
        ("positive", "positive", true),
        ("negative", "negative", true),
        ("positive", "negative", false),
    ] {
        let spec = triad_spec(m2, m3);
        // The group is one Newton step over both loops.
        let model = Model::derive(&model_spec::parse_str(&spec, "triad.toml").unwrap()).unwrap();
        assert_eq!(model.loops.len(), 1, "one coupled group");
        let exercised = check(&spec, &l, positive, &inputs, 9);
        eprintln!(
            "triad ({m2}, {m3}): {exercised} of {} inputs have an in-limits assembly in the mode",
            inputs.len()
        );
        assert!(
            exercised >= 2,
            "the grid exercises ({m2}, {m3}) at {exercised} inputs only"
        );
    }
}

/// `spec` with its `[[joints]]` blocks in the order `order` (indices into the listed blocks).
fn relisted(spec: &str, order: &[usize]) -> String {
    let mut parts: Vec<&str> = spec.split("\n[[joints]]\n").collect();
    let head = parts.remove(0);
    // The last joint block runs into the closures: split it off.
    let last = parts.pop().unwrap();
    let (last_joint, tail) = last.split_at(last.find("\n[[closures]]").unwrap());
    parts.push(last_joint);
    let mut out = head.to_string();
    for i in order {
        out.push_str("\n[[joints]]\n");
        out.push_str(parts[*i]);
        out.push('\n');
    }
    out.push_str(tail);
    out
}

/// The assembly at each input, by coordinate name.
fn assemblies(spec: &str, inputs: &[f64]) -> Vec<BTreeMap<String, f64>> {
    let model = Model::derive(&model_spec::parse_str(spec, "relisted.toml").unwrap()).unwrap();
    let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
    inputs
        .iter()
        .map(|qa| {
            let asm = ev.assemble(&[*qa]).unwrap();
            model
                .coordinates
                .iter()
                .map(|c| c.name.clone())
                .zip(asm.q)
                .collect()
        })
        .collect()
}

/// A mode means the same whatever order the joints are listed in: relisting the joints
/// (passive model order becoming an odd permutation of the old one) assembles every input to
/// the same configuration, coordinate by coordinate (before the spec's own column order, the
/// RUSR and the four-bar flipped to the other branch).
#[test]
fn listing_order_does_not_change_a_mode() {
    let rusr = RUSR.replace("MODE", "positive");
    let four_bar =
        std::fs::read_to_string(model_spec::shipped_specs_dir().join("four_bar.toml")).unwrap();
    let four_bar_joints = four_bar.matches("[[joints]]").count();
    assert_eq!(
        four_bar_joints, 3,
        "the orders below relist model-spec/specs/four_bar.toml's three joints: a spec with \
         more or fewer needs new orders here"
    );
    for (name, spec, order, inputs) in [
        // q1, q2, q3, q4 -> q1, q4, q3, q2: passive (q2, q3, q4) -> (q4, q3, q2), odd.
        ("rusr", rusr.clone(), vec![0, 3, 2, 1], grid(-1.0, 1.0, 9)),
        // theta, phi, psi -> theta, psi, phi: passive (phi, psi) -> (psi, phi), odd.
        (
            "four_bar",
            four_bar.clone(),
            vec![0, 2, 1],
            grid(-2.5, 2.5, 11),
        ),
    ] {
        let again = relisted(&spec, &order);
        assert_ne!(again, spec);
        let a = assemblies(&spec, &inputs);
        let b = assemblies(&again, &inputs);
        for ((x, y), qa) in a.iter().zip(&b).zip(&inputs) {
            for (k, v) in x {
                assert!(
                    (v - y[k]).abs() < 1e-9,
                    "{name} at {qa}: `{k}` = {v} listed as written, {} relisted",
                    y[k]
                );
            }
        }
    }
}

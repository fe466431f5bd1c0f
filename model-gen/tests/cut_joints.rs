//! Cut joints beyond the pin and the ball (`joint = "slot"` in a planar spec, `joint =
//! "revolute"` in a spatial one) against the independent numeric Lagrangian of `crosscheck`,
//! which writes the cut equations itself: `eval`'s assembly, reduced dynamics, forward
//! dynamics and closure forces, and the emitted Rust (built offline in a scratch crate), at
//! states the numeric model assembled.
//!
//! The mechanisms: a Whitworth-style quick-return shaper (a crank whose pin slides in the slot
//! of a rocker, the rocker driving a ram through a link: one slot loop and one pin loop with a
//! prismatic joint, both solved by Newton), and a spatial single-loop 7R (six revolutes in two
//! chains from the ground, closed by a revolute cut: 5 independent equations, mobility 1), its
//! cut placed where the chains meet at a chosen configuration, and a Bennett linkage (a
//! spatial 4R whose revolute cut's 5 equations have rank 2: over-constrained by Grübler's
//! count, mobile by its geometry). model-gen drops its 3 dependent rows; the numeric model
//! keeps all 5 and solves by least squares, with the minimum-norm λ, so the closure forces are
//! compared as the generalized force Φ_qᵀ λ both agree on (λ itself differs by construction:
//! model-gen's is the kept rows', the dropped rows' taken as zero).

mod scratch_crate;

use crosscheck::{Acceptance, NumericModel, StateSampler};
use model_gen::eval::{Acceleration, Evaluator};
use model_gen::mechanics::{LoopSolve, Model};
use scratch_crate::{SHOW, ScratchCrate, array, compare_shown_except};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Crank (Q1, driven) about the origin; its pin slides in the slot of the rocker (pivot 0.25 m
/// below); the rocker's tip drives a link whose far end is pinned to a horizontal ram.
const SHAPER: &str = r#"
[model]
name = "quick_return"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81
[parameters.r]
value = 0.1
positive = true
[parameters.rocker_pivot]
value = 0.25
positive = true

[[bodies]]
name = "crank"
mass = 0.5
com = [0.04, 0.0]
inertia = 0.0008
points = { pin = ["r", 0.0] }

[[bodies]]
name = "rocker"
mass = 1.2
com = [0.25, 0.01]
inertia = 0.03
points = { tip = [0.5, 0.0] }

[[bodies]]
name = "link"
mass = 0.4
com = [0.15, 0.0]
inertia = 0.003
points = { end = [0.3, 0.0] }

[[bodies]]
name = "ram"
mass = 2.0
com = [0.05, 0.02]
inertia = 0.01

[[joints]]
coordinate = "Q1"
type = "revolute"
parent = "ground"
child = "crank"
actuated = true
limits = [-3.1, 3.1]

[[joints]]
coordinate = "Q2"
type = "revolute"
parent = "ground"
child = "rocker"
origin = [0.0, "-rocker_pivot"]
limits = [0.5, 2.7]

[[joints]]
coordinate = "Q3"
type = "revolute"
parent = "rocker"
child = "link"
origin = [0.5, 0.0]
limits = [-3.0, 0.0]

[[joints]]
coordinate = "Q4"
type = "prismatic"
parent = "ground"
child = "ram"
origin = [0.0, 0.3]
axis = [1.0, 0.0]
limits = [-0.8, 0.8]

# The crank's pin runs along the rocker's x axis: det ∂Φ/∂Q2 = −(distance along the slot) < 0
# with the rocker pointing at the pin.
[[closures]]
name = "slot"
joint = "slot"
a = { body = "crank", point = "pin" }
b = { body = "rocker", position = [0.0, 0.0], axis = [1.0, 0.0] }
assembly_mode = "negative"

# det ∂Φ/∂(Q3, Q4) = the link's x extent: positive with the ram ahead of the rocker's tip.
[[closures]]
name = "ram_pin"
a = { body = "link", point = "end" }
b = { body = "ram", position = [0.0, 0.0] }
assembly_mode = "positive"

[[task_points]]
name = "tool"
body = "ram"
position = [0.1, 0.0]
"#;

/// A joint of the 7R's tree: its parent body (`None`: the ground), origin, rpy and axis.
type TreeJoint = (Option<usize>, [f64; 3], [f64; 3], [f64; 3]);

/// The 7R's tree, chain A (q1 driven, q2, q3) then chain B (q4, q5, q6); body k is the child of
/// joint k.
const SEVEN_R: [TreeJoint; 6] = [
    (None, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    (Some(0), [0.3, 0.0, 0.1], [0.3, 0.0, 0.0], [0.0, 1.0, 0.0]),
    (Some(1), [0.25, 0.0, 0.0], [0.0, 0.2, 0.0], [1.0, 0.0, 0.2]),
    (None, [0.6, 0.1, 0.0], [0.0, 0.0, 0.4], [0.3, 0.2, 1.0]),
    (Some(3), [0.0, 0.0, 0.3], [0.0, 0.0, 0.0], [1.0, 0.0, 0.2]),
    (Some(4), [0.0, 0.25, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 1.0]),
];

/// The configuration the 7R's cut is placed to close at.
const SEVEN_R_AT: [f64; 6] = [0.3, -0.4, 0.5, 0.2, 0.6, -0.3];

/// The cut's point and axis on body 2 (chain A's last), in its frame.
const SEVEN_R_CUT_A: ([f64; 3], [f64; 3]) = ([0.2, 0.05, 0.0], [0.0, 0.0, 1.0]);

/// The 7R's spec text, with the cut's end on body 5 given as `b` (point, axis in its frame) and
/// the assembly mode `mode`.
fn seven_r_text(b: ([f64; 3], [f64; 3]), mode: &str) -> String {
    let mut t = String::from(
        "[model]\nname = \"spatial_7r\"\nkind = \"spatial\"\ngravity = [0.0, 0.0, -9.81]\n",
    );
    for (k, (parent, origin, rpy, axis)) in SEVEN_R.iter().enumerate() {
        let mass = 0.5 + 0.1 * k as f64;
        let _ = write!(
            t,
            "\n[[bodies]]\nname = \"b{k}\"\nmass = {mass:?}\ncom = [0.1, 0.02, {:?}]\n\
             inertia = [0.004, 0.005, 0.003, 0.0002, 0.0, -0.0001]\n",
            0.01 * k as f64
        );
        let parent = parent.map_or("ground".to_string(), |p| format!("b{p}"));
        // The passive joints swing far for a small turn of q1 (the loop's transmission is
        // about 0.04 at its cut): a narrow range for q1, wide ones for the others.
        let half = if k == 0 { 0.2 } else { 1.5 };
        let (lo, hi) = (SEVEN_R_AT[k] - half, SEVEN_R_AT[k] + half);
        let _ = write!(
            t,
            "\n[[joints]]\ncoordinate = \"q{}\"\ntype = \"revolute\"\nparent = \"{parent}\"\n\
             child = \"b{k}\"\norigin = {origin:?}\nrpy = {rpy:?}\naxis = {axis:?}\n\
             limits = [{lo:?}, {hi:?}]\nactuated = {}\n",
            k + 1,
            k == 0
        );
    }
    let (pa, ua) = SEVEN_R_CUT_A;
    let _ = write!(
        t,
        "\n[[closures]]\nname = \"cut\"\njoint = \"revolute\"\n\
         a = {{ body = \"b2\", position = {pa:?}, axis = {ua:?} }}\n\
         b = {{ body = \"b5\", position = {:?}, axis = {:?} }}\nassembly_mode = \"{mode}\"\n",
        b.0, b.1
    );
    t
}

/// The 7R spec, its cut's `b` end placed where `a`'s point and axis are at [`SEVEN_R_AT`] and
/// its assembly mode the sign of the loop's determinant there.
fn seven_r() -> String {
    // A provisional cut (b at b5's origin) only to get the bodies' poses from the numeric model.
    let provisional = seven_r_text(([0.0; 3], [0.0, 0.0, 1.0]), "positive");
    let l =
        model_spec::parse_str(&provisional, "spatial_7r.toml").unwrap_or_else(|d| panic!("{d}"));
    let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
    let poses = num.body_poses(&SEVEN_R_AT);
    let (pa, ua) = SEVEN_R_CUT_A;
    let (pa, ua) = (nalgebra::Vector3::from(pa), nalgebra::Vector3::from(ua));
    let world_p = poses[2].transform_point(&pa);
    let world_u = poses[2].rotation * ua;
    let rb = poses[5].rotation.transpose();
    let pb = rb * (world_p - poses[5].translation);
    let ub = rb * world_u;
    let b = ([pb.x, pb.y, pb.z], [ub.x, ub.y, ub.z]);
    let placed = seven_r_text(b, "positive");
    let l = model_spec::parse_str(&placed, "spatial_7r.toml").unwrap_or_else(|d| panic!("{d}"));
    let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
    assert!(num.closure_residual(&SEVEN_R_AT).unwrap().amax() < 1e-12);
    let det = num.loop_determinants(&SEVEN_R_AT).unwrap()[0];
    let measure = num.transmission(&SEVEN_R_AT).unwrap();
    assert!(
        measure > 1e-3,
        "the 7R is near-singular at its cut: {measure}"
    );
    seven_r_text(b, if det > 0.0 { "positive" } else { "negative" })
}

struct Case {
    stem: &'static str,
    text: String,
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            stem: "quick_return",
            text: SHAPER.to_string(),
        },
        Case {
            stem: "spatial_7r",
            text: seven_r(),
        },
        Case {
            stem: "bennett",
            text: BENNETT.to_string(),
        },
    ]
}

fn linkage(case: &Case) -> model_spec::Linkage {
    model_spec::parse_str(&case.text, &format!("{}.toml", case.stem))
        .unwrap_or_else(|d| panic!("{d}"))
}

/// Sampled states: full q, q̇_a, q̈_a, and τ for forward dynamics.
struct Sample {
    q: Vec<f64>,
    qd_a: Vec<f64>,
    qdd_a: Vec<f64>,
    tau: Vec<f64>,
}

fn samples(m: &NumericModel, seed: u64, count: usize) -> Vec<Sample> {
    // A 5×5 normalised determinant is smaller than a 2×2 one at the same distance from a
    // singularity: accept down to 0.02.
    let accept = Acceptance {
        min_transmission: 0.02,
        passive_limits: true,
    };
    let mut sampler = StateSampler::with_acceptance(m, seed, accept).expect("a sampler");
    (0..count)
        .map(|_| {
            let s = sampler.state().expect("a state");
            let na = m.na();
            Sample {
                q: s.q.as_slice().to_vec(),
                qd_a: s.qd_a.as_slice().to_vec(),
                qdd_a: sampler.vector(na, 2.0).as_slice().to_vec(),
                tau: sampler.vector(na, 3.0).as_slice().to_vec(),
            }
        })
        .collect()
}

/// The rows of the numeric model's Φ (all of each closure's equations) that model-gen kept.
fn kept_rows(model: &Model) -> Vec<usize> {
    let kind = model.linkage.kind;
    let mut start = 0;
    let mut out = Vec::new();
    for (c, kept) in model.linkage.closures.iter().zip(&model.closures.kept) {
        out.extend(kept.iter().map(|e| start + e));
        start += c.equations(kind);
    }
    out
}

/// Φ_Kᵀ λ: the generalized constraint force of multipliers λ on the rows `rows` of Φ_q.
fn generalized_force(jac: &nalgebra::DMatrix<f64>, rows: &[usize], lambda: &[f64]) -> Vec<f64> {
    (0..jac.ncols())
        .map(|k| rows.iter().zip(lambda).map(|(r, l)| jac[(*r, k)] * l).sum())
        .collect()
}

fn worst(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |w, (x, y)| w.max((x - y).abs() / scale))
}

#[test]
fn cut_joints_parse_count_and_write_back() {
    for case in cases() {
        let l = linkage(&case);
        let equations = match case.stem {
            "quick_return" => 1 + 2,
            _ => 5,
        };
        assert_eq!(l.closure_equations(), equations, "{}", case.stem);
        let mut again = model_spec::parse_str(&model_spec::to_toml(&l), "again.toml")
            .unwrap_or_else(|d| panic!("{}: {d}\n{}", case.stem, model_spec::to_toml(&l)));
        again.source = l.source.clone();
        assert_eq!(again, l, "{}", case.stem);
    }
    let l = linkage(&cases()[0]);
    assert_eq!(
        l.closures[0].joint,
        model_spec::CutJoint::Slot {
            axis: [1.0, 0.0, 0.0]
        }
    );
    // The slot pins nothing: the tool's chain is its own only.
    assert_eq!(l.pinned_points(&l.closures[0].a).len(), 1);
    let l = linkage(&cases()[1]);
    let model_spec::CutJoint::Revolute {
        axis_b, normals_b, ..
    } = l.closures[0].joint
    else {
        panic!("a revolute cut: {:?}", l.closures[0].joint)
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for e in normals_b {
        assert!(dot(e, axis_b).abs() < 1e-15 && (dot(e, e) - 1.0).abs() < 1e-15);
    }
    assert!(dot(normals_b[0], normals_b[1]).abs() < 1e-15);
}

/// Each malformed closure, its message's key phrase and the text on its line.
#[test]
fn bad_cut_joints_are_located_errors() {
    let seven = seven_r();
    let bad: Vec<(String, &str, &str)> = vec![
        (
            SHAPER.replacen("joint = \"slot\"", "joint = \"revolute\"", 1),
            "spatial cut joint in a planar spec",
            "joint = \"revolute\"",
        ),
        (
            SHAPER.replacen("joint = \"slot\"", "joint = \"hinge\"", 1),
            "joint",
            "joint = \"hinge\"",
        ),
        (
            SHAPER.replacen("axis = [1.0, 0.0] }", "axis = [0.0, 0.0] }", 1),
            "is zero",
            "axis = [0.0, 0.0]",
        ),
        (
            SHAPER.replacen("axis = [1.0, 0.0] }", "axis = [1.0, 0.0, 0.0] }", 1),
            "expected 2",
            "axis = [1.0, 0.0, 0.0]",
        ),
        (
            SHAPER.replacen("axis = [1.0, 0.0] }", "axis = [\"r\", 0.0] }", 1),
            "must be constant",
            "axis = [\"r\", 0.0]",
        ),
        (
            SHAPER.replacen(", axis = [1.0, 0.0] }", " }", 1),
            "missing `axis` in point `b` of closure `slot`",
            "b = { body = \"rocker\"",
        ),
        (
            SHAPER.replacen(
                "a = { body = \"crank\", point = \"pin\" }",
                "a = { body = \"crank\", point = \"pin\", axis = [1.0, 0.0] }",
                1,
            ),
            "does not use",
            "a = { body = \"crank\"",
        ),
        (
            SHAPER.replacen(
                "b = { body = \"ram\", position = [0.0, 0.0] }",
                "b = { body = \"ram\", position = [0.0, 0.0], axis = [1.0, 0.0] }",
                1,
            ),
            "does not use",
            "b = { body = \"ram\"",
        ),
        (
            seven.replacen("joint = \"revolute\"", "joint = \"slot\"", 1),
            "planar cut joint in a spatial spec",
            "joint = \"slot\"",
        ),
    ];
    for (text, phrase, on_line) in &bad {
        let d = model_spec::parse_str(text, "bad.toml").expect_err(phrase);
        let item = d
            .items
            .iter()
            .find(|i| i.message.contains(phrase))
            .unwrap_or_else(|| panic!("no `{phrase}` in\n{d}"));
        let line = text.lines().position(|l| l.contains(on_line)).unwrap() + 1;
        assert_eq!(item.line, line, "{phrase}: {d}");
    }
    // A slot where a pin was counts one equation, not two: the mobility no longer balances.
    let extra = SHAPER.replacen(
        "assembly_mode = \"positive\"",
        "assembly_mode = \"positive\"\njoint = \"slot\"",
        1,
    );
    let extra = extra.replacen(
        "b = { body = \"ram\", position = [0.0, 0.0] }",
        "b = { body = \"ram\", position = [0.0, 0.0], axis = [1.0, 0.0] }",
        1,
    );
    let d = model_spec::parse_str(&extra, "extra.toml").expect_err("mobility 2");
    assert!(
        d.render().contains("`slot` slot 1, `ram_pin` slot 1"),
        "{}",
        d.render()
    );
}

/// A Bennett linkage (Denavit–Hartenberg links i from axis i to axis i+1: a₁ = a₃ = 0.3 m,
/// α₁ = α₃ = 60°; a₂ = a₄ = 0.3 m / sin 60° = 0.2√3 m, α₂ = α₄ = 90°, so a₁/sin α₁ = a₂/sin α₂)
/// moves by its geometry: its revolute cut's 5 equations have rank 2, where Grübler counts 3
/// coordinates − 5 equations = −2. Ground is link 4; l1, l2 follow axes 1, 2; l3 hangs from
/// axis 4 (its frame DH's F4, coordinate −θ₄); the cut is axis 3, on l2 at (a₂, 0, 0) along
/// Rx(α₂) z and on l3 at (−a₃, 0, 0) along Rx(−α₃) z.
const BENNETT: &str = r#"
[model]
name = "bennett"
kind = "spatial"

[parameters.a]
value = 0.3
[parameters.b]
expr = "0.2 * sqrt(3)"

[[bodies]]
name = "l1"
mass = 1.0
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
[[bodies]]
name = "l2"
mass = 1.0
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
[[bodies]]
name = "l3"
mass = 1.0
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]

[[joints]]
coordinate = "t1"
type = "revolute"
parent = "ground"
child = "l1"
axis = [0.0, 0.0, 1.0]
actuated = true
# Away from the flat folds at t1 = 0 and π, where the loop is singular.
limits = [0.4, 2.6]
[[joints]]
coordinate = "t2"
type = "revolute"
parent = "l1"
child = "l2"
origin = ["a", 0.0, 0.0]
rpy = ["pi / 3", 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
[[joints]]
coordinate = "t4"
type = "revolute"
parent = "ground"
child = "l3"
origin = ["-b", 0.0, 0.0]
rpy = ["-pi / 2", 0.0, 0.0]
axis = [0.0, 0.0, 1.0]

[[closures]]
name = "axis3"
joint = "revolute"
a = { body = "l2", position = ["b", 0.0, 0.0], axis = [0.0, -1.0, 0.0] }
b = { body = "l3", position = ["-a", 0.0, 0.0], axis = [0.0, "sqrt(3) / 2", 0.5] }
# With the dependent rows dropped, the mode is the sign of det ∂(gap x, gap y)/∂(t2, t4).
assembly_mode = "negative"
"#;

/// The Bennett linkage is accepted: the rank step finds rank 2 and drops the cut's last 3
/// equations (gap z, both axis rows: with the gap's x and y kept, they follow), says so in a
/// located warning, and the loop is a Newton solve on the kept rows that checks the dropped
/// ones. Broken geometry (a₂ ≠ a₁/sin α₁ · sin α₂) is refused at the closure, by its rank.
#[test]
fn a_bennett_linkage_drops_its_dependent_cut_equations() {
    let l = model_spec::parse_str(BENNETT, "bennett.toml").unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(l.closure_equations(), 5);
    let model = Model::derive(&l).unwrap();
    assert_eq!((model.n(), model.na(), model.nc()), (3, 1, 2));
    assert_eq!(model.closures.kept, vec![vec![0, 1]]);
    let dropped: Vec<usize> = model
        .closures
        .dependent
        .iter()
        .map(|d| d.equation)
        .collect();
    assert_eq!(dropped, vec![2, 3, 4]);
    let rank = model.closures.rank.as_ref().expect("a rank finding");
    assert_eq!((rank.equations, rank.rank), (5, 2));
    let warnings = model_gen::warnings::of(&model);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let line = BENNETT
        .lines()
        .position(|t| t.contains("name = \"axis3\""))
        .unwrap()
        + 1;
    assert_eq!(warnings[0].line, line, "{}", warnings[0]);
    assert!(
        warnings[0]
            .message
            .contains("equations 3 (gap z), 4 (axis · e₁), 5 (axis · e₂)"),
        "{}",
        warnings[0]
    );
    let LoopSolve::Newton { dependent, .. } = &model.loops[0] else {
        panic!("a Newton solve: {:?}", model.loops[0]);
    };
    assert_eq!(dependent.len(), 3);

    // Off the Bennett condition the 4R is a rigid structure: full rank, mobility 0.
    let rigid = BENNETT.replace("expr = \"0.2 * sqrt(3)\"", "value = 0.4");
    let l = model_spec::parse_str(&rigid, "rigid.toml").unwrap_or_else(|d| panic!("{d}"));
    let e = Model::derive(&l).expect_err("a rigid 4R").to_string();
    let line = rigid
        .lines()
        .position(|t| t.contains("name = \"axis3\""))
        .unwrap()
        + 1;
    assert!(e.starts_with(&format!("rigid.toml:{line}:")), "{e}");
    assert!(e.contains("closure `axis3`"), "{e}");
    assert!(
        e.contains("mobility 0") || e.contains("does not assemble"),
        "{e}"
    );

    // Overriding the link length at evaluation breaks the geometry the rows were chosen for:
    // the kept rows still have roots, the dropped ones refuse them.
    let ev = Evaluator::new(&model, &BTreeMap::from([("a".to_string(), 0.35)])).unwrap();
    let e = ev
        .assemble(&[1.0])
        .expect_err("no Bennett any more")
        .to_string();
    assert!(e.contains("closure `axis3` cannot be assembled"), "{e}");
}

#[test]
fn eval_matches_the_numeric_lagrangian_with_cut_joints() {
    for (k, case) in cases().iter().enumerate() {
        let l = linkage(case);
        let model = Model::derive(&l).unwrap();
        assert!(
            model
                .loops
                .iter()
                .all(|s| matches!(s, model_gen::mechanics::LoopSolve::Newton { .. })),
            "{}: a slot, a ram on a prismatic joint and a spatial cut are Newton solves",
            case.stem
        );
        let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
        let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
        let na = num.na();
        let mut w: f64 = 0.0;
        let mut assembled: f64 = 0.0;
        for s in samples(&num, 90 + k as u64, 12) {
            // The assembly: eval finds the numeric model's configuration from q_a alone.
            let asm = ev.assemble(&s.q[..na]).unwrap();
            assembled = assembled.max(worst(&asm.q, &s.q));
            let e = ev
                .evaluate_with(&s.q[..na], &s.qd_a, Acceleration::Given(&s.qdd_a))
                .unwrap();
            assert!(e.closure_residual.iter().all(|r| r.abs() < 1e-11));
            let tau = num.inverse_dynamics(&s.q, &s.qd_a, &s.qdd_a).unwrap();
            w = w.max(worst(e.tau.as_ref().unwrap(), tau.as_slice()));
            let r = num.reduced_dynamics(&s.q, &s.qd_a).unwrap();
            w = w.max(worst(&e.bias, r.bias.as_slice()));
            w = w.max(worst(&e.gravity, r.gravity.as_slice()));
            w = w.max(worst(
                e.mass_matrix.to_nested().concat().as_slice(),
                r.mass.transpose().as_slice(),
            ));
            let sol = num
                .constraint_forces(&s.q, &s.qd_a, tau.as_slice())
                .unwrap();
            let jac = num.closure_jacobian(&s.q).unwrap();
            let lambda = e.lambda.as_ref().unwrap();
            w = w.max(worst(
                &generalized_force(&jac, &kept_rows(&model), lambda),
                (jac.transpose() * &sol.lambda).as_slice(),
            ));
            if model.closures.dependent.is_empty() {
                w = w.max(worst(lambda, sol.lambda.as_slice()));
            }
            w = w.max(worst(e.qdd_tree.as_ref().unwrap(), sol.qdd.as_slice()));
            let fd = ev
                .evaluate_with(&s.q[..na], &s.qd_a, Acceleration::Forces(&s.tau))
                .unwrap();
            let qdd = num.forward_dynamics(&s.q, &s.qd_a, &s.tau).unwrap();
            w = w.max(worst(fd.qdd.as_ref().unwrap(), qdd.as_slice()));
        }
        eprintln!(
            "{}: eval vs numeric worst {w:e}, assembly {assembled:e}",
            case.stem
        );
        assert!(
            assembled < 1e-9,
            "{}: assembly differs by {assembled:e}",
            case.stem
        );
        assert!(w < 1e-9, "{}: eval vs numeric, worst {w:e}", case.stem);
    }
}

#[test]
fn emitted_code_matches_the_numeric_lagrangian_with_cut_joints() {
    let scratch = ScratchCrate::new("cut-joints-scratch");
    let mut main = String::from(SHOW);
    let mut expected: Vec<(String, Vec<f64>)> = Vec::new();
    let mut body = String::new();
    for (k, case) in cases().iter().enumerate() {
        let l = linkage(case);
        let model = Model::derive(&l).unwrap();
        let code = model_gen::emit::rust::generate(&model).unwrap();
        scratch.write(&format!("src/{}.rs", case.stem), &code);
        let _ = writeln!(main, "mod {};", case.stem);
        let num = NumericModel::new(&l, &BTreeMap::new()).unwrap();
        let na = num.na();
        for (i, s) in samples(&num, 70 + k as u64, 6).iter().enumerate() {
            let m = case.stem;
            // The emitted Newton starts from a guess 0.05 away from the numeric assembly.
            let guess: Vec<f64> = s.q.iter().map(|x| x + 0.05).collect();
            let _ = writeln!(
                body,
                "{{ use {m}::*; let p = Params::default(); let q = {}; let qd_a = {}; let qdd_a = {}; let tau = {};\n\
                 show(\"{m}/{i}/q\", &passive_coordinates(&p, &{}, &{}).unwrap());\n\
                 show(\"{m}/{i}/phi\", &closure_residual(&p, &q));\n\
                 show(\"{m}/{i}/id\", &inverse_dynamics(&p, &q, &qd_a, &qdd_a).unwrap());\n\
                 show(\"{m}/{i}/fd\", &forward_dynamics(&p, &q, &qd_a, &tau).unwrap());\n\
                 let lambda = constraint_forces(&p, &q, &qd_a, &qdd_a).unwrap();\n\
                 show(\"{m}/{i}/lambda\", &lambda);\n\
                 let jac = closure_jacobian(&p, &q);\n\
                 let qc: Vec<f64> = (0..N).map(|k| (0..NC).map(|r| jac[r][k] * lambda[r]).sum()).collect();\n\
                 show(\"{m}/{i}/qc\", &qc);\n\
                 show(\"{m}/{i}/jac\", &jac.concat()); }}",
                array(&s.q),
                array(&s.qd_a),
                array(&s.qdd_a),
                array(&s.tau),
                array(&s.q[..na]),
                array(&guess),
            );
            expected.push((format!("{m}/{i}/q"), s.q.clone()));
            // Φ = 0 to round-off (the kept rows): compared absolutely below.
            expected.push((format!("{m}/{i}/phi"), vec![0.0; model.nc()]));
            let id = num.inverse_dynamics(&s.q, &s.qd_a, &s.qdd_a).unwrap();
            expected.push((format!("{m}/{i}/id"), id.as_slice().to_vec()));
            let fd = num.forward_dynamics(&s.q, &s.qd_a, &s.tau).unwrap();
            expected.push((format!("{m}/{i}/fd"), fd.as_slice().to_vec()));
            let sol = num.constraint_forces(&s.q, &s.qd_a, id.as_slice()).unwrap();
            if model.closures.dependent.is_empty() {
                expected.push((format!("{m}/{i}/lambda"), sol.lambda.as_slice().to_vec()));
            }
            let jac = num.closure_jacobian(&s.q).unwrap();
            let qc = jac.transpose() * &sol.lambda;
            expected.push((format!("{m}/{i}/qc"), qc.as_slice().to_vec()));
            let rows = kept_rows(&model);
            let kept =
                nalgebra::DMatrix::from_fn(rows.len(), jac.ncols(), |r, k| jac[(rows[r], k)]);
            expected.push((format!("{m}/{i}/jac"), kept.transpose().as_slice().to_vec()));
        }
    }
    let _ = writeln!(main, "fn main() {{\n{body}\n}}");
    scratch.write("src/main.rs", &main);
    // The redundant case's λ is printed but not compared (see the module's note).
    let lambdas_unchecked = cases().iter().filter(|c| c.stem == "bennett").count() * 6;
    let w = compare_shown_except(&scratch.run_ok(), &expected, lambdas_unchecked, 1e-9, worst);
    eprintln!("cut joints: emitted code vs numeric Lagrangian, worst relative {w:e}");
}

#[test]
fn mjcf_export_refuses_cut_joints_it_cannot_express() {
    for case in cases() {
        let model = Model::derive(&linkage(&case)).unwrap();
        let e = model_gen::export::mjcf::to_mjcf(&model, &BTreeMap::new())
            .expect_err("a `connect` cannot hold a slot or a revolute");
        let word = if case.stem == "quick_return" {
            "`slot`"
        } else {
            "`revolute`"
        };
        assert!(e.to_string().contains(word), "{e}");
    }
}

/// The audit report says what each λ row is for these cuts: a slot's one force along its
/// normal, a revolute's force then two couples perpendicular to the axis, and for the Bennett
/// linkage which rows were dropped and that they carry no multiplier.
#[test]
fn the_report_says_what_each_closure_force_is() {
    let lambda_text = |case: &Case| -> String {
        let files = model_gen::report::render(&linkage(case)).unwrap();
        let (_, md) = files
            .iter()
            .find(|(name, _)| name.ends_with(".md"))
            .expect("a markdown report");
        let start = md
            .find("The cut-joint forces")
            .expect("a constraint-forces section");
        md[start..start + md[start..].find("Row by row").unwrap()].to_string()
    };
    let all = cases();
    let shaper = lambda_text(&all[0]);
    assert!(
        shaper.contains("`slot`: $\\lambda_{1}$ the force on point a along the slot's normal"),
        "{shaper}"
    );
    assert!(
        shaper.contains("`ram_pin`: $\\lambda_{2}$ (x), $\\lambda_{3}$ (y) the force on point a"),
        "{shaper}"
    );
    let seven = lambda_text(&all[1]);
    assert!(
        seven.contains("$\\lambda_{4}$, $\\lambda_{5}$ the couples of the axis rows"),
        "{seven}"
    );
    assert!(seven.contains("perpendicular to the axis"), "{seven}");
    let bennett = lambda_text(&all[2]);
    assert!(
        bennett.contains("`axis3`: $\\lambda_{1}$ (x), $\\lambda_{2}$ (y) the force on point a"),
        "{bennett}"
    );
    assert!(
        bennett.contains("were dropped as dependent (the closures' equations have rank 2), so they have no multiplier"),
        "{bennett}"
    );
    assert!(!bennett.contains("couples"), "{bennett}");
}

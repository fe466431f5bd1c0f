//! The numeric evaluation against properties it must have whatever the spec: every loop lands
//! in its spec's assembly mode (the determinant sign of its passive block, model order), the
//! velocities satisfy Φ_q q̇ = 0 and match finite differences of the position solve, and bad
//! input is refused with the cause named.

use super::*;
use crate::mechanics::LoopSolve;
use model_spec::AssemblyMode;

/// The shipped specs, found from this crate's directory.
fn specs_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../model-spec/specs")
}

fn shipped() -> Vec<Model> {
    let mut paths: Vec<_> = std::fs::read_dir(specs_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 7);
    paths
        .iter()
        .map(|p| Model::derive(&model_spec::load(p).unwrap()).unwrap())
        .collect()
}

fn model(name: &str) -> Model {
    let path = specs_dir().join(format!("{name}.toml"));
    Model::derive(&model_spec::load(&path).unwrap()).unwrap()
}

/// States to test at: the reference state and a few around it that still assemble.
fn states(ev: &Evaluator) -> Vec<Vec<f64>> {
    let r = ev.reference_state().unwrap();
    let mut out = vec![r.clone()];
    for k in 1..=4 {
        let qa: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.07 * k as f64 * if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        if ev.assemble(&qa).is_ok() {
            out.push(qa);
        }
    }
    out
}

#[test]
fn every_loop_lands_in_its_assembly_mode() {
    for model in shipped() {
        let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
        for qa in states(&ev) {
            let asm = ev.assemble(&qa).unwrap();
            for step in &model.loops {
                let (closure, mode) = match step {
                    LoopSolve::Dyad { closure, mode, .. } => (*closure, *mode),
                    LoopSolve::Newton { closures, .. } if closures.len() == 1 => {
                        (closures[0], step.assembly_mode())
                    }
                    LoopSolve::Newton { .. } => continue,
                };
                let mut cols = step.unknowns();
                cols.sort();
                let rows: Vec<usize> = model.closures.rows[closure].clone().collect();
                let mut block = Matrix::zeros(rows.len(), cols.len());
                for (r, row) in rows.iter().enumerate() {
                    for (c, col) in cols.iter().enumerate() {
                        block[(r, c)] = asm.jacobian[(*row, *col)];
                    }
                }
                let det = Lu::factor(&block).map_or(0.0, |lu| lu.determinant());
                let want = match mode {
                    AssemblyMode::Positive => 1.0,
                    AssemblyMode::Negative => -1.0,
                };
                assert!(
                    det * want > 0.0,
                    "{}: closure {} at {}: det {det} against mode {mode:?}",
                    model.linkage.name,
                    model.linkage.closures[closure].name,
                    ev.describe(&qa)
                );
            }
        }
    }
}

#[test]
fn the_other_assembly_mode_is_the_other_branch() {
    // Flipping a closure's mode must give the other solution with the opposite determinant:
    // the mode is honoured, not ignored.
    let mut linkage = model("knee_5bar").linkage;
    let base = Model::derive(&linkage).unwrap();
    let mode = linkage.closures[0].assembly_mode;
    linkage.closures[0].assembly_mode = match mode {
        AssemblyMode::Positive => AssemblyMode::Negative,
        AssemblyMode::Negative => AssemblyMode::Positive,
    };
    let flipped = Model::derive(&linkage).unwrap();
    let (ea, eb) = (
        Evaluator::new(&base, &BTreeMap::new()).unwrap(),
        Evaluator::new(&flipped, &BTreeMap::new()).unwrap(),
    );
    let qa = ea.reference_state().unwrap();
    let (a, b) = (ea.assemble(&qa).unwrap(), eb.assemble(&qa).unwrap());
    assert!((a.q[2] - b.q[2]).abs() > 1e-3, "{:?} {:?}", a.q, b.q);
    let det = |asm: &Assembly| {
        Lu::factor(&asm.jacobian.columns(2, 4))
            .unwrap()
            .determinant()
    };
    assert!(det(&a) * mode.sign() > 0.0 && det(&b) * mode.sign() < 0.0);
}

#[test]
fn velocities_satisfy_the_closures_and_match_finite_differences() {
    for model in shipped() {
        let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
        let na = model.na();
        for qa in states(&ev) {
            for i in 0..na {
                let mut unit = vec![0.0; na];
                unit[i] = 1.0;
                let e = ev.evaluate(&qa, &unit, None).unwrap();
                let asm = ev.assemble(&qa).unwrap();
                for v in asm.jacobian.mul_vec(&e.qd) {
                    assert!(v.abs() < 1e-9, "{}: Φ_q q̇ = {v}", model.linkage.name);
                }
                let eps = 1e-6;
                let step = |s: f64| {
                    let mut q = qa.clone();
                    q[i] += s;
                    ev.assemble(&q).unwrap().q
                };
                let (plus, minus) = (step(eps), step(-eps));
                for k in 0..model.n() {
                    let fd = (plus[k] - minus[k]) / (2.0 * eps);
                    assert!(
                        (fd - e.qd[k]).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{}: ∂q{k}/∂qa{i}: finite difference {fd}, S gives {}",
                        model.linkage.name,
                        e.qd[k]
                    );
                }
            }
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    for model in shipped() {
        let ev = Evaluator::new(&model, &BTreeMap::new()).unwrap();
        for qa in states(&ev) {
            let m = ev
                .evaluate(&qa, &vec![0.0; model.na()], None)
                .unwrap()
                .mass_matrix;
            for r in 0..m.rows {
                for c in 0..m.cols {
                    assert!((m[(r, c)] - m[(c, r)]).abs() < 1e-12 * (1.0 + m[(r, c)].abs()));
                }
            }
            assert!(is_positive_definite(&m), "{}", model.linkage.name);
        }
    }
}

#[test]
fn bad_input_is_refused_with_the_cause() {
    let knee = model("knee_5bar");
    let ev = Evaluator::new(&knee, &BTreeMap::new()).unwrap();
    let e = ev.evaluate(&[0.1], &[0.0, 0.0], None).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::WrongCount {
                expected: 2,
                got: 1,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("Q1, Q2"), "{e}");
    let e = ev
        .evaluate(&[f64::NAN, 0.0], &[0.0, 0.0], None)
        .unwrap_err();
    assert!(matches!(e, EvalError::NotFinite { .. }), "{e}");
    // Q1 = π, Q2 = 0: the elbows are 1.48 m apart, the distal links reach 0.95 m together.
    let e = ev.assemble(&[std::f64::consts::PI, 0.0]).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("closure `foot` cannot be assembled at Q1=3.1416, Q2=0.0000"),
        "{text}"
    );
    // The shortfall follows from knee_5bar.toml's lengths: the elbows lie on the x axis,
    // L1 + L5 + L2 apart, and the distal links reach L3 + L4.
    let v = knee.linkage.parameter_values(&BTreeMap::new()).unwrap();
    let short = v["L1"] + v["L5"] + v["L2"] - (v["L3"] + v["L4"]);
    assert!(
        text.contains(&format!("{short:.4} m too short")),
        "{text}\n(expected {short:.4} m = L1 + L5 + L2 − L3 − L4 of knee_5bar.toml)"
    );
    // At the midpoints one chain folds inside the other.
    let e = ev.assemble(&[0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("cannot fold that close"), "{e}");
    let unknown = BTreeMap::from([("L9".to_string(), 1.0)]);
    let e = Evaluator::new(&knee, &unknown).unwrap_err();
    assert!(e.to_string().contains("unknown parameter `L9`"), "{e}");
    let leg = model("knee_5bar_leg");
    let out_of_range = BTreeMap::from([("thigh_length".to_string(), 0.9)]);
    let e = Evaluator::new(&leg, &out_of_range).unwrap_err();
    assert!(e.to_string().contains("outside its allowed range"), "{e}");
}

#[test]
fn a_singular_configuration_is_refused() {
    // The five-bar with its distal links stretched in line (|B2 − B1| = L3 + L4): the two
    // circle intersections merge and Φ_p is singular.
    let knee = model("knee_5bar");
    let ev = Evaluator::new(&knee, &BTreeMap::new()).unwrap();
    let p = ev.params();
    let (l1, l2, l3, l4, l5) = (p["L1"], p["L2"], p["L3"], p["L4"], p["L5"]);
    let q1 = std::f64::consts::FRAC_PI_2;
    let f = |q2: f64| {
        let (x, y) = (
            l5 + l2 * q2.cos() - l1 * q1.cos(),
            l2 * q2.sin() - l1 * q1.sin(),
        );
        (x * x + y * y).sqrt() - (l3 + l4)
    };
    // The elbows are closest at Q2 = π/2 and farthest at −π/2; bisect between.
    let (mut lo, mut hi) = (-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
    assert!(f(lo) > 0.0 && f(hi) < 0.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if f(m) > 0.0 { lo = m } else { hi = m }
    }
    let e = ev.evaluate(&[q1, hi], &[0.0, 0.0], None).unwrap_err();
    assert!(matches!(e, EvalError::Singular { .. }), "{e}");
    assert!(e.to_string().contains("parallel singularity"), "{e}");
}

#[test]
fn a_mode_takes_the_side_of_h_its_dyad_says() {
    // mechanics/dyad.rs: h > 0 is the positive mode exactly when `positive_is_plus`.
    for mode in [AssemblyMode::Positive, AssemblyMode::Negative] {
        for positive_is_plus in [true, false] {
            let plus = (mode == AssemblyMode::Positive) == positive_is_plus;
            let side = branch(mode).dyad_side(positive_is_plus);
            assert_eq!(side, if plus { 1.0 } else { -1.0 });
            assert_eq!(branch(mode).sign(), mode.sign());
        }
    }
}

#[test]
fn newton_honours_the_assembly_mode_too() {
    // The slider-crank's loop has a prismatic unknown, so it is a Newton step. Its other mode
    // is the rod folded back: s = r cos θ − √(l² − r² sin² θ), outside the slider's limits.
    let mut linkage = model("slider_crank").linkage;
    let base = Model::derive(&linkage).unwrap();
    assert!(matches!(base.loops[0], LoopSolve::Newton { .. }));
    let mode = linkage.closures[0].assembly_mode;
    linkage.closures[0].assembly_mode = match mode {
        AssemblyMode::Positive => AssemblyMode::Negative,
        AssemblyMode::Negative => AssemblyMode::Positive,
    };
    let flipped = Model::derive(&linkage).unwrap();
    let theta = 0.8f64;
    let (r, l) = (0.05, 0.2);
    let root = (l * l - (r * theta.sin()).powi(2)).sqrt();
    for (model, s_want) in [
        (&base, r * theta.cos() + root),
        (&flipped, r * theta.cos() - root),
    ] {
        let ev = Evaluator::new(model, &BTreeMap::new()).unwrap();
        let asm = ev.assemble(&[theta]).unwrap();
        assert!(
            (asm.q[2] - s_want).abs() < 1e-10,
            "s = {} vs {s_want}",
            asm.q[2]
        );
        let det = Lu::factor(&asm.jacobian.columns(1, 3))
            .unwrap()
            .determinant();
        let want = model.linkage.closures[0].assembly_mode.sign();
        assert!(det * want > 0.0);
    }
    let ev = Evaluator::new(&flipped, &BTreeMap::new()).unwrap();
    let e = ev.evaluate(&[theta], &[0.0], None).unwrap();
    assert!(
        e.notes
            .iter()
            .any(|n| n.contains("`s`") && n.contains("outside its limits")),
        "{:?}",
        e.notes
    );
}

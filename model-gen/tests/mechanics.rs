//! The mechanics derive for every shipped spec, and the knee device's mass matrix reads in the
//! paper's relative angles.

use model_gen::mechanics::{LoopSolve, Model};

#[test]
fn every_shipped_spec_derives() {
    for path in model_spec::shipped_specs() {
        let linkage = model_spec::load(&path).expect("shipped spec loads");
        let t = std::time::Instant::now();
        let model = Model::derive(&linkage).expect("derives");
        eprintln!(
            "{}: n={} na={} nc={} loops={} arena={} nodes in {:?}",
            linkage.name,
            model.n(),
            model.na(),
            model.nc(),
            model.loops.len(),
            model.arena.len(),
            t.elapsed()
        );
        assert_eq!(model.n() - model.nc(), model.na());
    }
}

#[test]
fn knee_mass_matrix_reads_in_relative_angles() {
    let path = model_spec::shipped_specs_dir().join("knee_5bar.toml");
    let model = Model::derive(&model_spec::load(&path).unwrap()).unwrap();
    let m = &model.dynamics.mass_matrix;
    let m13 = model.arena.to_plain(m[0][2]);
    eprintln!("M11 = {}", model.arena.to_plain(m[0][0]));
    eprintln!("M13 = {m13}");
    eprintln!("G1 = {}", model.arena.to_plain(model.dynamics.gravity[0]));
    assert!(m13.contains("cos(Q3)"), "{m13}");
    assert!(matches!(model.loops[0], LoopSolve::Dyad { .. }));
    assert!(model.tasks[0].ik.is_some());
}

/// Expansion is bounded: a spec whose expressions would multiply out into millions of terms
/// keeps them factored (same values) and derives in moments, never exhausting memory.
#[test]
fn expansion_stays_within_its_budget() {
    let spec = r#"
[model]
name = "bar"
description = "one bar"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81
unit = "m/s^2"

[parameters.r]
value = 0.6
unit = "m"

[parameters.s]
value = 0.4
unit = "m"

[parameters.t]
value = 0.1
unit = "m"

[[bodies]]
name = "bar"
mass = 1.0
com = ["(r + s)^60 * (r + s + t)^60 * (s + t)^40", 0.0]
inertia = 0.01

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "bar"
origin = [0.0, 0.0]
actuated = true
"#;
    let started = std::time::Instant::now();
    let linkage = model_spec::parse_str(spec, "bar.toml").unwrap_or_else(|d| panic!("{d}"));
    let model = model_gen::mechanics::Model::derive(&linkage).expect("derives");
    assert!(
        started.elapsed().as_secs() < 20,
        "took {:?}",
        started.elapsed()
    );
    // 61 × 1891 × 41 terms multiplied out; V = m g y, G = ∂V/∂q = m g x_c cos q.
    let values: std::collections::HashMap<String, f64> =
        [("g", 9.81), ("r", 0.6), ("s", 0.4), ("t", 0.1), ("q", 0.3)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
    let g = model
        .arena
        .eval_f64(model.dynamics.gravity[0], &values)
        .expect("evaluates");
    let xc = 1.0f64.powi(60) * 1.1f64.powi(60) * 0.5f64.powi(40);
    let want = 9.81 * xc * 0.3f64.cos();
    assert!((g - want).abs() < 1e-9 * want, "{g} vs {want}");
}

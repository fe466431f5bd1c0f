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

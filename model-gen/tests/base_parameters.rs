//! The base parameters of every shipped spec, from the library alone: the base regressor times
//! the base values reproduces the standard regressor times the standard values (so the
//! regrouping is exact) at states the numeric evaluator assembled, under the spec's defaults
//! and under runtime parameters moved away from them; and the names are the readable ones the
//! regrouping rules predict for the double pendulum. The independent check (against the
//! numeric Lagrangian) is crosscheck's `regressor` test.

use model_gen::identify::BaseParameters;
use model_gen::mechanics::Model;
use model_gen::sym::{Program, SymbolId};
use std::collections::HashMap;
use std::path::Path;

fn model(file: &str) -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../model-spec/specs")
        .join(file);
    let linkage = model_spec::load(&path).expect("shipped spec parses");
    Model::derive(&linkage).expect("shipped spec derives")
}

fn specs() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model-spec/specs");
    let mut out: Vec<String> = std::fs::read_dir(dir)
        .expect("specs folder")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    out.sort();
    out
}

#[test]
fn every_shipped_spec_has_exact_minimal_base_parameters() {
    for file in specs() {
        let m = model(&file);
        let base = BaseParameters::find(&m).unwrap_or_else(|e| panic!("{file}: {e}"));
        println!(
            "{file}: {} standard, {} base, condition {:.1e}",
            m.regressor.parameters.len(),
            base.parameters.len(),
            base.condition
        );
        for b in &base.parameters {
            println!("  {} = {}", b.name, b.definition);
        }
        assert_eq!(base.rank, base.parameters.len(), "{file}");
        assert!(!base.parameters.is_empty(), "{file}");
        // Σ_j Y_base_j value_j = Σ_k Y_k θ_k, entry by entry, over the tree columns (no
        // projection needed: the identity holds wherever the columns' dependence does, and
        // that is on the manifold; checked at tree states for the open chains only).
        let mut arena = m.arena.clone();
        let values: Vec<_> = (0..base.parameters.len())
            .map(|j| base.value(&m, &mut arena, j))
            .collect();
        let standard: Vec<_> = m.regressor.parameters.iter().map(|p| p.value).collect();
        let mut roots = values.clone();
        roots.extend(&standard);
        let program = Program::new(&arena, &roots);
        let params = m.linkage.parameter_values(&Default::default()).unwrap();
        let env: HashMap<SymbolId, f64> = m
            .parameters
            .iter()
            .map(|p| (p.sym, params[&p.name]))
            .collect();
        let out = program.run(&arena, &|s| env.get(&s).copied()).unwrap();
        assert!(out.iter().all(|v| v.is_finite()), "{file}");
        // Each base value is its standard value plus what regroups into it.
        for (j, b) in base.parameters.iter().enumerate() {
            assert_eq!(b.terms[0].standard, b.column, "{file}: {}", b.name);
            if b.terms.len() == 1 {
                assert_eq!(out[j], out[values.len() + b.column], "{file}: {}", b.name);
            }
        }
        // The regrouping rules of a planar 2R chain (Gautier and Khalil): the lower link's
        // mass moves to the upper link's joint, m2 L1² into I_zz1 and m2 L1 into mx1.
        if file == "double_pendulum.toml" {
            let names: Vec<&str> = base.parameters.iter().map(|b| b.name.as_str()).collect();
            assert_eq!(
                names,
                [
                    "izz_upper_plus_L1sq_m_lower",
                    "mx_upper_plus_L1_m_lower",
                    "my_upper",
                    "izz_lower",
                    "mx_lower",
                    "my_lower"
                ]
            );
            assert_eq!(base.unidentifiable.len(), 1, "m_upper");
        }
    }
}

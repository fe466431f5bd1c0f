//! Every symbol of a report has one meaning. The document records, while it is built, every
//! symbol the notation prints (coordinates, parameters, the paper's trig names such as `C_{13}`,
//! the named points) and every symbol a formula or the prose defines (`c_{13}`, `M_{13}`, `u_1`,
//! `B_1`); a symbol recorded with two meanings, as `C_{13}` once was (cos(Q1 + Q3) and a
//! Coriolis entry), fails this test for every shipped spec and both targets, and for the Watt
//! six-bar fixture.

use model_gen::mechanics::Model;
use model_gen::report::{Doc, Report, Target};

fn linkages() -> Vec<(String, model_spec::Linkage)> {
    let mut out: Vec<(String, model_spec::Linkage)> = model_spec::shipped_specs()
        .into_iter()
        .map(|path| {
            let name = path.file_stem().unwrap().to_string_lossy().into_owned();
            let source = std::fs::read_to_string(&path).unwrap();
            let linkage = model_spec::parse_at(&source, &format!("{name}.toml"), &path).unwrap();
            (name, linkage)
        })
        .collect();
    let watt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/watt_six_bar.toml"
    );
    let source = std::fs::read_to_string(watt).unwrap();
    out.push((
        "watt_six_bar".into(),
        model_spec::parse_str(&source, "watt_six_bar.toml").unwrap(),
    ));
    out
}

#[test]
fn every_symbol_has_one_meaning() {
    let mut failures = Vec::new();
    for (name, linkage) in linkages() {
        let model = Model::derive(&linkage).unwrap();
        let report = Report::build(&model).unwrap();
        for target in [Target::Markdown, Target::Latex] {
            let doc = Doc::build(&report, target);
            assert!(doc.symbols.len() > 10, "{name}: the table is filled");
            for clash in doc.symbols.clashes() {
                failures.push(format!("{name} ({target:?}): {clash}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "symbols with two meanings:\n  {}",
        failures.join("\n  ")
    );
}

/// The clash the table exists for: the paper's C_{13} = cos(Q1 + Q3) next to the Coriolis
/// entries, now c_{13}; the knee's points are the paper's.
#[test]
fn the_knee_report_keeps_the_papers_symbols_apart() {
    let (_, knee) = linkages()
        .into_iter()
        .find(|(n, _)| n == "knee_5bar")
        .unwrap();
    let model = Model::derive(&knee).unwrap();
    let report = Report::build(&model).unwrap();
    let doc = Doc::build(&report, Target::Markdown);
    assert_eq!(doc.symbols.meanings("C_{13}"), ["cos(Q1 + Q3)"]);
    assert_eq!(
        doc.symbols.meanings("c_{13}"),
        ["Coriolis matrix entry (0, 2)"]
    );
    assert_eq!(doc.symbols.meanings("J_{1}"), ["parameter J1"]);
    for point in ["A_{1}", "A_{2}", "B_{1}", "B_{2}", "E"] {
        assert_eq!(doc.symbols.meanings(point).len(), 1, "{point}");
    }
    assert!(
        doc.symbols.meanings("D").is_empty(),
        "D is the paper's only"
    );
}

//! Snapshots of `equations.md` for the small shipped specs: any change to what a report says
//! (a formula, its simplification, the prose) shows up as a snapshot diff in review. Refresh
//! with `INSTA_UPDATE=always cargo test -p model-gen --test report_snapshots` (or `cargo insta
//! review`) after checking the diff.

use model_gen::report::render;

fn markdown(spec: &str) -> String {
    let path = model_spec::shipped_specs_dir().join(format!("{spec}.toml"));
    let source = std::fs::read_to_string(&path).unwrap();
    let linkage = model_spec::parse_str(&source, &format!("model-spec/specs/{spec}.toml")).unwrap();
    render(&linkage)
        .unwrap()
        .into_iter()
        .find(|(f, _)| *f == "equations.md")
        .unwrap()
        .1
}

#[test]
fn double_pendulum_equations() {
    insta::assert_snapshot!("double_pendulum_equations_md", markdown("double_pendulum"));
}

#[test]
fn four_bar_equations() {
    insta::assert_snapshot!("four_bar_equations_md", markdown("four_bar"));
}

#[test]
fn slider_crank_equations() {
    insta::assert_snapshot!("slider_crank_equations_md", markdown("slider_crank"));
}

//! `[model] precision`: the floating-point type of the generated code, `f64` unless a spec says
//! `"f32"`; any other word is a located error; a written-back spec keeps it.

use model_spec::{Precision, parse_str, to_toml};

fn spec(precision_line: &str) -> String {
    let base =
        std::fs::read_to_string(model_spec::shipped_specs_dir().join("double_pendulum.toml"))
            .expect("the shipped double pendulum");
    base.replacen(
        "kind = \"planar\"",
        &format!("kind = \"planar\"\n{precision_line}"),
        1,
    )
}

#[test]
fn precision_defaults_to_double_and_reads_single() {
    let d = parse_str(&spec(""), "dp.toml").expect("valid");
    assert_eq!(d.precision, Precision::F64);
    let s = parse_str(&spec("precision = \"f32\""), "dp.toml").expect("valid");
    assert_eq!(s.precision, Precision::F32);
    let again = parse_str(&to_toml(&s), "dp.toml").expect("round trip");
    assert_eq!(again.precision, Precision::F32);
}

#[test]
fn another_precision_is_a_located_error() {
    let e = parse_str(&spec("precision = \"f16\""), "dp.toml").expect_err("refused");
    let text = e.to_string();
    assert!(text.contains("f16") && text.contains("dp.toml:"), "{text}");
}

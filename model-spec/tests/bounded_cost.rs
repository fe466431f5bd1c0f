//! What a spec can cost is bounded (issue 13 item 8): a power beyond `MAX_EXPONENT` is a
//! located error rather than an allocation the process dies of, and `load` reads only regular
//! files of at most `MAX_SPEC_BYTES` (a device such as /dev/zero would be read forever).

use model_spec::{LoadError, MAX_SPEC_BYTES, load, parse_str, read_spec};

const SPEC: &str = r#"
[model]
name = "bar"
description = "one bar"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81
unit = "m/s^2"

[parameters.r]
value = 0.5
unit = "m"

[[bodies]]
name = "bar"
mass = 1.0
com = [EXPR, 0.0]
inertia = 0.01

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "bar"
origin = [0.0, 0.0]
actuated = true
"#;

fn with(expr: &str) -> String {
    SPEC.replace("EXPR", &format!("\"{expr}\""))
}

#[test]
fn huge_powers_are_located_errors() {
    for expr in ["r^2000000000", "r^65", "r^-65", "r^2^7", "(r + g)^300"] {
        let d = parse_str(&with(expr), "bar.toml").expect_err(expr);
        let text = d.render();
        assert!(text.contains("exponent too large"), "{expr}: {text}");
        assert!(text.contains("bar.toml:"), "{expr}: not located: {text}");
    }
    for expr in ["r^2", "r^64", "r^-64", "r^2^6", "(r + g)^3"] {
        assert!(parse_str(&with(expr), "bar.toml").is_ok(), "{expr}");
    }
}

#[test]
fn only_regular_files_of_bounded_size_are_read() {
    let started = std::time::Instant::now();
    match load(std::path::Path::new("/dev/zero")) {
        Err(LoadError::Io { source, .. }) => {
            assert!(
                source.to_string().contains("not a regular file"),
                "{source}"
            )
        }
        other => panic!("/dev/zero: {other:?}"),
    }
    let dir = std::env::temp_dir();
    assert!(matches!(load(&dir), Err(LoadError::Io { .. })));
    let big = dir.join(format!("model_spec_big_{}.toml", std::process::id()));
    std::fs::write(&big, vec![b'#'; MAX_SPEC_BYTES as usize + 1]).expect("writes");
    let result = load(&big);
    let _ = std::fs::remove_file(&big);
    match result {
        Err(LoadError::Io { source, .. }) => {
            assert!(
                source.to_string().contains("more than a spec's"),
                "{source}"
            )
        }
        other => panic!("big file: {other:?}"),
    }
    // The readers that parse themselves (the report, generated/build.rs) use read_spec.
    assert!(read_spec(std::path::Path::new("/dev/zero")).is_err());
    // Refused at once, not after reading.
    assert!(started.elapsed().as_secs() < 5);
}

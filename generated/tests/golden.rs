//! The committed golden copies under `generated/golden/` must equal what `build.rs` generates, so
//! that every change to the generated code shows up in review. Refresh them with
//! `UPDATE_GOLDEN=1 cargo test -p generated --test golden` and commit the result.

use std::path::PathBuf;

const MODULES: [(&str, &str); 7] = [
    (
        "knee_5bar",
        include_str!(concat!(env!("OUT_DIR"), "/knee_5bar.rs")),
    ),
    (
        "knee_5bar_leg",
        include_str!(concat!(env!("OUT_DIR"), "/knee_5bar_leg.rs")),
    ),
    (
        "double_pendulum",
        include_str!(concat!(env!("OUT_DIR"), "/double_pendulum.rs")),
    ),
    (
        "four_bar",
        include_str!(concat!(env!("OUT_DIR"), "/four_bar.rs")),
    ),
    (
        "slider_crank",
        include_str!(concat!(env!("OUT_DIR"), "/slider_crank.rs")),
    ),
    (
        "serial_chain_7",
        include_str!(concat!(env!("OUT_DIR"), "/serial_chain_7.rs")),
    ),
    (
        "spatial_arm",
        include_str!(concat!(env!("OUT_DIR"), "/spatial_arm.rs")),
    ),
];

#[test]
fn golden_copies_are_up_to_date() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden");
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    let mut stale = Vec::new();
    for (name, code) in MODULES {
        let path = dir.join(format!("{name}.rs"));
        let current = std::fs::read_to_string(&path).unwrap_or_default();
        if current != code {
            if update {
                std::fs::write(&path, code).expect("write golden copy");
            } else {
                stale.push(format!("generated/golden/{name}.rs"));
            }
        }
    }
    assert!(
        stale.is_empty(),
        "{} not up to date: run `UPDATE_GOLDEN=1 cargo test -p generated --test golden` and commit",
        stale.join(", ")
    );
}

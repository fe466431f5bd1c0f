//! The committed golden copies under `generated/golden/` must equal what `build.rs` generates, so
//! that every change to the generated code shows up in review. Refresh them with
//! `UPDATE_GOLDEN=1 cargo test -p generated --test golden` and commit the result.

use std::path::{Path, PathBuf};

#[test]
fn golden_copies_are_up_to_date() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden");
    let out_dir = Path::new(env!("OUT_DIR"));
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    let mut stale = Vec::new();
    // `SPECS` is what build.rs found in `model-spec/specs/`: every shipped spec is checked.
    assert!(!generated::SPECS.is_empty());
    for name in generated::SPECS {
        let generated = out_dir.join(format!("{name}.rs"));
        let code = std::fs::read_to_string(&generated)
            .unwrap_or_else(|e| panic!("{}: {e}", generated.display()));
        let path = dir.join(format!("{name}.rs"));
        let current = std::fs::read_to_string(&path).unwrap_or_default();
        if current != code {
            if update {
                std::fs::write(&path, &code).expect("write golden copy");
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

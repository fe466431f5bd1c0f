//! Runs the generator on each spec this crate ships: parse and validate (a bad spec fails the
//! build with the rendered diagnostic), derive, emit, and write `OUT_DIR/<spec>.rs` only when
//! its contents change.

use std::path::{Path, PathBuf};

/// The specs compiled into this crate, by file stem (also the module name).
const SPECS: [&str; 7] = [
    "knee_5bar",
    "knee_5bar_leg",
    "double_pendulum",
    "four_bar",
    "slider_crank",
    "serial_chain_7",
    "spatial_arm",
];

fn main() {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let specs_dir = manifest.join("..").join("model-spec").join("specs");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()));
    let mut failed = false;
    for name in SPECS {
        let path = specs_dir.join(format!("{name}.toml"));
        println!("cargo:rerun-if-changed={}", path.display());
        // A relative name keeps the @generated header reproducible across machines.
        let shown = format!("model-spec/specs/{name}.toml");
        match generate(&path, &shown) {
            Ok(code) => write_if_changed(&out_dir.join(format!("{name}.rs")), &code),
            Err(message) => {
                eprintln!("{message}");
                failed = true;
            }
        }
    }
    if failed {
        std::process::exit(1);
    }
}

fn generate(path: &Path, shown: &str) -> Result<String, String> {
    let source = std::fs::read_to_string(path).map_err(|e| format!("error: {shown}: {e}"))?;
    let linkage = model_spec::parse_str(&source, shown).map_err(|d| d.to_string())?;
    let model = model_gen::mechanics::Model::derive(&linkage).map_err(|e| format!("error: {e}"))?;
    model_gen::emit::rust::generate(&model).map_err(|e| format!("error: {e}"))
}

fn write_if_changed(path: &Path, code: &str) {
    if std::fs::read_to_string(path).ok().as_deref() != Some(code)
        && let Err(e) = std::fs::write(path, code)
    {
        eprintln!("error: cannot write {}: {e}", path.display());
        std::process::exit(1);
    }
}

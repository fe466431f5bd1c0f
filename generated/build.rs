//! Runs the generator on each spec this crate ships, i.e. every `model-spec/specs/*.toml`
//! (sorted): parse and validate (a bad spec fails the build with the rendered diagnostic),
//! derive, emit, and write `OUT_DIR/<spec>.rs` only when its contents change. Then writes
//! `OUT_DIR/modules.rs`, which `src/lib.rs` includes: one `pub mod <spec>` per spec, documented
//! with the spec's description, and `SPECS`, the list of their names. The spec directory is the
//! only list of what this crate ships.

use proc_macro2::{Ident, Literal, TokenStream};
use quote::quote;
use std::path::{Path, PathBuf};

/// One spec, generated.
struct Module {
    /// The file stem: also the module name and the name in `SPECS`.
    stem: String,
    ident: Ident,
    description: String,
}

fn main() {
    let specs_dir = model_spec::shipped_specs_dir();
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()));
    // A directory is scanned as a whole: adding, removing or renaming a spec reruns this script.
    println!("cargo:rerun-if-changed={}", specs_dir.display());
    let specs = model_spec::shipped_specs();
    if specs.is_empty() {
        fail(&format!(
            "error: no spec (`*.toml`) found in {}",
            specs_dir.display()
        ));
    }
    let mut modules = Vec::new();
    let mut failed = false;
    for path in specs {
        println!("cargo:rerun-if-changed={}", path.display());
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        // A relative name keeps the @generated header reproducible across machines.
        let shown = format!("model-spec/specs/{stem}.toml");
        let result = module_ident(&stem, &shown).and_then(|ident| {
            let (description, code, single) = generate(&path, &shown)?;
            Ok((ident, description, code, single))
        });
        match result {
            Ok((ident, description, code, single)) => {
                write_if_changed(&out_dir.join(format!("{stem}.rs")), &code);
                write_if_changed(&out_dir.join(format!("{stem}_f32.rs")), &single);
                modules.push(Module {
                    stem,
                    ident,
                    description,
                });
            }
            Err(message) => {
                eprintln!("{message}");
                failed = true;
            }
        }
    }
    if failed {
        std::process::exit(1);
    }
    match modules_rs(&modules) {
        Ok(code) => write_if_changed(&out_dir.join("modules.rs"), &code),
        Err(message) => fail(&message),
    }
}

/// The spec's description and its generated module, in double and in single precision.
fn generate(path: &Path, shown: &str) -> Result<(String, String, String), String> {
    let source = model_spec::read_spec(path).map_err(|e| format!("error: {shown}: {e}"))?;
    let linkage = model_spec::parse_at(&source, shown, path).map_err(|d| d.to_string())?;
    // A spec that extends another is made of several files: each one is an input (those in
    // the spec directory are watched with it; one outside, e.g. `../x.toml`, needs its own).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for file in linkage.sources().files().iter().skip(1) {
        println!("cargo:rerun-if-changed={}", root.join(&file.name).display());
    }
    let mut model =
        model_gen::mechanics::Model::derive(&linkage).map_err(|e| format!("error: {e}"))?;
    // What the spec declares but the generated code will not use: cargo shows these.
    for w in model_gen::warnings::of(&model) {
        for line in w.to_string().lines() {
            println!("cargo:warning={line}");
        }
    }
    // A name clash is rendered located in the spec, like a validation error.
    model.linkage.precision = model_spec::Precision::F64;
    let code = model_gen::emit::rust::generate_or_explain(&model)?;
    model.linkage.precision = model_spec::Precision::F32;
    let single = model_gen::emit::rust::generate_or_explain(&model)?;
    Ok((linkage.description, code, single))
}

/// Strict and reserved keywords up to edition 2024 (`gen`), which cannot name a module.
const KEYWORDS: [&str; 52] = [
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "gen", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield",
];

/// The module name of a spec: its file stem, which must be a plain Rust identifier.
fn module_ident(stem: &str, shown: &str) -> Result<Ident, String> {
    let rename = "a spec's file name (without `.toml`) is the name of its module in `generated`; \
                  rename the file";
    if KEYWORDS.contains(&stem) {
        return Err(format!(
            "error: {shown}: `{stem}` is a Rust keyword, not a module name: {rename}"
        ));
    }
    match syn::parse_str::<Ident>(stem) {
        Ok(ident) if !stem.starts_with("r#") => Ok(ident),
        _ => Err(format!(
            "error: {shown}: `{stem}` is not a Rust identifier: {rename} (letters, digits and `_`, \
             not starting with a digit)"
        )),
    }
}

/// `OUT_DIR/modules.rs`: `SPECS` and one documented module per spec, formatted.
fn modules_rs(modules: &[Module]) -> Result<String, String> {
    let count = Literal::usize_unsuffixed(modules.len());
    let stems = modules.iter().map(|m| Literal::string(&m.stem));
    let items = modules.iter().map(|m| {
        let ident = &m.ident;
        // Like a `///` comment: the text after a space. The description is a string literal
        // token, never pasted into the source.
        let doc = if m.description.trim().is_empty() {
            format!(" The spec `model-spec/specs/{}.toml`.", m.stem)
        } else {
            format!(" {}", m.description.trim())
        };
        let doc = Literal::string(&doc);
        let file = Literal::string(&format!("/{}.rs", m.stem));
        quote! {
            #[doc = #doc]
            #[allow(clippy::all)]
            pub mod #ident {
                include!(concat!(env!("OUT_DIR"), #file));
            }
        }
    });
    let singles = modules.iter().map(|m| {
        let ident = &m.ident;
        let doc = Literal::string(&format!(
            " `{}` in single precision (`f32`), for controllers on a single-precision FPU.",
            m.stem
        ));
        let file = Literal::string(&format!("/{}_f32.rs", m.stem));
        quote! {
            #[doc = #doc]
            #[allow(clippy::all)]
            pub mod #ident {
                include!(concat!(env!("OUT_DIR"), #file));
            }
        }
    });
    let tokens: TokenStream = quote! {
        /// The shipped specs by file stem, sorted: each is also the name of its module.
        pub const SPECS: [&str; #count] = [#(#stems),*];
        #(#items)*
        /// Every shipped spec again in single precision (`[model] precision = "f32"`): the same
        /// functions over `f32`, without the kernel's (`f64`) traits.
        pub mod single {
            #(#singles)*
        }
    };
    let file = syn::parse2::<syn::File>(tokens)
        .map_err(|e| format!("error: generated/build.rs: modules.rs does not parse: {e}"))?;
    Ok(format!(
        "// @generated by generated/build.rs from model-spec/specs/*.toml. Do not edit.\n{}",
        prettyplease::unparse(&file)
    ))
}

fn write_if_changed(path: &Path, code: &str) {
    if std::fs::read_to_string(path).ok().as_deref() != Some(code)
        && let Err(e) = std::fs::write(path, code)
    {
        fail(&format!("error: cannot write {}: {e}", path.display()));
    }
}

fn fail(message: &str) -> ! {
    eprintln!("{message}");
    std::process::exit(1);
}

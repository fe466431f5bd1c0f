//! `model-spec`: the declarative linkage spec. A TOML file describing links (bodies), joints,
//! masses, inertias, loop closures and parameters is parsed, validated all at once, and turned
//! into a [`Linkage`]; every problem found is reported with its `file:line:col` and a
//! rustc-style snippet. [`to_toml`] writes a linkage back as a spec. A consumer that finds a
//! problem later (a code generator, about the names it derives) locates it with
//! [`Linkage::name_span`] and reports it the same way with [`located_diagnostics`].

mod compose;
mod diagnostic;
mod document;
pub mod expr;
pub mod linkage;
mod sources;
mod text;
mod validate;
mod writer;

pub use compose::MAX_EXTENDS_DEPTH;
pub use diagnostic::{Diagnostic, Diagnostics, Located, Related, located_diagnostics, located_in};
pub use expr::{Expr, ExprError, Func};
pub use linkage::*;
pub use sources::{SourceFile, Sources};
pub use writer::to_toml;

use std::path::{Path, PathBuf};

/// Parses and validates a spec. `file` names it in diagnostics and becomes
/// [`Linkage::source`]; a spec it `extends` is read relative to `file`'s directory.
pub fn parse_str(source: &str, file: &str) -> Result<Linkage, Diagnostics> {
    parse_at(source, file, Path::new(file))
}

/// Like [`parse_str`], for a spec whose name in diagnostics (`file`) is not where it is on disk
/// (`path`): a spec it `extends` is read relative to `path`'s directory and named relative to
/// `file`'s (so that a build script can show stable relative names).
pub fn parse_at(source: &str, file: &str, path: &Path) -> Result<Linkage, Diagnostics> {
    parse_origin(
        source,
        file,
        compose::Origin {
            dir: path.parent().unwrap_or(Path::new("")),
            shown_dir: Path::new(file).parent().unwrap_or(Path::new("")),
            path: path.is_file().then(|| path.to_path_buf()),
            embedded: None,
        },
    )
}

/// Like [`parse_str`], for a spec and the specs it extends all held in memory (a binary that
/// embeds its specs with `include_str!`): each `extends` path, taken relative to `file`'s
/// directory, is looked up among `bases` (name, text) and nothing is read from disk.
pub fn parse_embedded(
    source: &str,
    file: &str,
    bases: &[(&str, &str)],
) -> Result<Linkage, Diagnostics> {
    parse_origin(
        source,
        file,
        compose::Origin {
            dir: Path::new(""),
            shown_dir: Path::new(file).parent().unwrap_or(Path::new("")),
            path: None,
            embedded: Some(bases),
        },
    )
}

fn parse_origin(
    source: &str,
    file: &str,
    origin: compose::Origin<'_>,
) -> Result<Linkage, Diagnostics> {
    let mut problems = diagnostic::Problems::default();
    let mut sources = Sources::single(file, source);
    let linkage = compose::read(&mut sources, &origin, &mut problems)
        .and_then(|raw| validate::validate(&raw, &mut problems));
    match linkage {
        Some(mut l) if problems.is_empty() => {
            l.source = file.to_string();
            l.name_spans.sources = sources;
            Ok(l)
        }
        _ => {
            if problems.is_empty() {
                // Unreachable by construction (validation only withholds the linkage when it
                // found a problem), but never report failure without saying why.
                problems.push(diagnostic::Problem::new(
                    0..0,
                    "the spec could not be validated",
                    "here",
                ));
            }
            Err(problems.into_diagnostics(&sources))
        }
    }
}

/// Why a spec file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read `{path}`: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Invalid(Diagnostics),
}

impl LoadError {
    /// For a terminal or a log: every diagnostic rendered, or the I/O error.
    pub fn render(&self) -> String {
        match self {
            LoadError::Io { .. } => format!("error: {self}"),
            LoadError::Invalid(d) => d.render(),
        }
    }

    /// Like [`LoadError::render`], with ANSI colours.
    pub fn render_styled(&self) -> String {
        match self {
            LoadError::Io { .. } => format!("error: {self}"),
            LoadError::Invalid(d) => d.render_styled(),
        }
    }

    /// The diagnostics, when the file was read but is not a valid spec.
    pub fn diagnostics(&self) -> Option<&Diagnostics> {
        match self {
            LoadError::Invalid(d) => Some(d),
            LoadError::Io { .. } => None,
        }
    }
}

impl From<Diagnostics> for LoadError {
    fn from(d: Diagnostics) -> Self {
        LoadError::Invalid(d)
    }
}

/// Reads and validates the spec at `path`; [`Linkage::source`] is `path` as given.
pub fn load(path: &Path) -> Result<Linkage, LoadError> {
    let name = path.to_string_lossy().into_owned();
    let source = read_spec(path).map_err(|source| LoadError::Io {
        path: name.clone(),
        source,
    })?;
    parse_at(&source, &name, path).map_err(LoadError::Invalid)
}

/// The largest spec file read, in bytes: the shipped specs are under 20 kB, and a larger file
/// is not a linkage someone wrote.
pub const MAX_SPEC_BYTES: u64 = 1 << 20;

/// A spec file's text: a regular file (not a device, a FIFO or a directory, which could be
/// read forever or not at all) of at most [`MAX_SPEC_BYTES`], read only that far even if it
/// grows meanwhile. [`load`] reads with it; so does every other reader of a spec file (the
/// report, `generated/build.rs`, the CLI's located name clashes).
pub fn read_spec(path: &Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            "not a regular file (a spec is a TOML file)",
        ));
    }
    let too_large = |bytes: u64| {
        Error::new(
            ErrorKind::FileTooLarge,
            format!("{bytes} bytes, more than a spec's {MAX_SPEC_BYTES}"),
        )
    };
    if meta.len() > MAX_SPEC_BYTES {
        return Err(too_large(meta.len()));
    }
    let mut text = String::new();
    file.take(MAX_SPEC_BYTES + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_SPEC_BYTES {
        return Err(too_large(text.len() as u64));
    }
    Ok(text)
}

/// The directory of the specs shipped with this crate.
pub fn shipped_specs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("specs")
}

/// The shipped spec files (`*.toml` in [`shipped_specs_dir`]), sorted.
pub fn shipped_specs() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(shipped_specs_dir())
        .map(|dir| {
            dir.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out
}

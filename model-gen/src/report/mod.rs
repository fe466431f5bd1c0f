//! `model-gen report`: readable equations for audit. From a spec, writes
//!
//! - `equations.md`: Markdown with `$…$` / `$$…$$` math (renders on GitHub),
//! - `equations.tex`: the same as a standalone LaTeX document (pdflatex + amsmath),
//! - `mechanism.svg`: the mechanism drawn at its reference pose,
//!
//! with every formula printed by the symbolic engine from the derived model, the same
//! expressions the Rust emitter turns into code: parameters, coordinates, the kinematic tree
//! and cut joints, loop closures, forward and inverse kinematics with their modes, centroids,
//! energies, M, C and G, the reduced quantities, constraint forces, singularity measures and
//! the op counts of every emitted function; for the paper's device, a comparison with the
//! paper's printed equations. [`Report`] holds the expressions behind every printed formula so
//! that tests can evaluate them against the generated code.

mod content;
mod document;
mod notation;
mod numeric;
mod paper;
mod points;
mod simplify;
mod svg;
mod symbols;

pub use content::{HalfAnglePart, IkRecipe, LoopRecipe, Override, Quantity, Report, Side};
pub use document::{CIRCLE_INTERSECTION_OPS, Doc, PLAIN_TEXT_HEADING, WRAP_ANGLE_OPS, plain_label};
/// The angle wrapping of the report's recipes and of the generated code (the kernel's), for
/// the tests that compare wrapped angles.
pub use model_kernel::wrap_angle;
pub use notation::{Notation, Target, paper_trig};
pub use numeric::{Evaluator, Reduced, SolveError};
pub use paper::{DESIGN_MARGIN, MIN_DEVICE_MARGIN, TRANSITION_EXAMPLE_DEG};
pub use points::{PointName, Points};
pub use symbols::{Clash, SymbolTable};

use crate::mechanics::{MechanicsError, Model};
use askama::Template;
use std::path::{Path, PathBuf};

/// The files of a report, in the order they are written.
pub const FILES: [&str; 3] = ["equations.md", "equations.tex", "mechanism.svg"];

/// Why a report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}", .0.render())]
    Spec(#[from] model_spec::LoadError),
    #[error(transparent)]
    Mechanics(#[from] MechanicsError),
    #[error(transparent)]
    Emit(#[from] crate::emit::rust::EmitError),
    #[error("cannot render `{file}`: {source}")]
    Template {
        file: &'static str,
        #[source]
        source: askama::Error,
    },
    #[error("cannot write `{path}`: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// The command that refreshes the committed report of a shipped spec.
pub fn refresh_command(source: &str, name: &str) -> String {
    format!("cargo run -p model-gen --features cli -- report {source} --out docs/reports/{name}")
}

/// Renders the report of a linkage: `(file name, contents)` for each of [`FILES`].
pub fn render(linkage: &model_spec::Linkage) -> Result<Vec<(&'static str, String)>, ReportError> {
    let model = Model::derive(linkage)?;
    let report = Report::build(&model)?;
    let template = |file: &'static str| move |source| ReportError::Template { file, source };
    let md = Doc::build(&report, Target::Markdown);
    let tex = Doc::build(&report, Target::Latex);
    let markdown = document::MarkdownDocument { doc: &md }
        .render()
        .map_err(template(FILES[0]))?;
    let latex = document::LatexDocument { doc: &tex }
        .render()
        .map_err(template(FILES[1]))?;
    let drawing = document::drawing(&report)
        .render()
        .map_err(template(FILES[2]))?;
    Ok(vec![
        (FILES[0], with_newline(markdown)),
        (FILES[1], with_newline(latex)),
        (FILES[2], with_newline(drawing)),
    ])
}

fn with_newline(mut s: String) -> String {
    while s.ends_with("\n\n") {
        s.pop();
    }
    if !s.ends_with('\n') {
        s.push('\n');
    }
    s
}

/// Writes the report of the spec at `spec` into `out_dir` (created if missing), rewriting only
/// files whose contents change; returns the paths of the report's files.
pub fn write_report(spec: &Path, out_dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    // A path relative to the working directory keeps the report's provenance line the same on
    // every machine.
    let shown = std::env::current_dir()
        .ok()
        .and_then(|cwd| spec.strip_prefix(cwd).ok().map(Path::to_path_buf))
        .unwrap_or_else(|| spec.to_path_buf());
    let source = model_spec::read_spec(spec).map_err(|source| {
        ReportError::Spec(model_spec::LoadError::Io {
            path: shown.display().to_string(),
            source,
        })
    })?;
    let linkage = model_spec::parse_at(&source, &shown.to_string_lossy(), spec)
        .map_err(|d| ReportError::Spec(model_spec::LoadError::Invalid(d)))?;
    let files = render(&linkage)?;
    std::fs::create_dir_all(out_dir).map_err(|source| ReportError::Io {
        path: out_dir.display().to_string(),
        source,
    })?;
    let mut paths = Vec::new();
    for (name, contents) in files {
        let path = out_dir.join(name);
        if std::fs::read_to_string(&path).ok().as_deref() != Some(contents.as_str()) {
            std::fs::write(&path, &contents).map_err(|source| ReportError::Io {
                path: path.display().to_string(),
                source,
            })?;
        }
        paths.push(path);
    }
    Ok(paths)
}

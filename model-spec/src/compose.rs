//! Composition: a spec that starts from another. `extends = "base.toml"` (a path relative to
//! the extending spec's directory) inherits everything the base declares; the extending spec
//! may override a parameter key by key (`[parameters.L1] value = 0.65` keeps L1's unit, doc
//! and rules), override `[model]` keys (not its `kind`), add items, and replace an inherited
//! body, joint, closure, task point or sensor as a whole with `replaces = true` (so that reusing
//! a name by accident is an error, not a silent replacement). Bases may extend bases, up to
//! [`MAX_EXTENDS_DEPTH`] files, without cycles.
//!
//! The files are read into one span space ([`Sources`]): the merged raw spec is validated as
//! one document, and every problem is reported in the file where its text is.

use crate::diagnostic::{Problem, Problems};
use crate::document::{self, RawModel, RawParam, RawSpec, Sp, Span};
use crate::sources::Sources;
use std::path::{Path, PathBuf};

/// The most files one spec may be made of (itself and the chain of specs it extends): deeper
/// chains are refused rather than read without end.
pub const MAX_EXTENDS_DEPTH: usize = 8;

/// Where the main file lives: `extends` paths resolve against `dir`; `path`, when the main file
/// is on disk, lets a chain that comes back to it be refused as a cycle at once.
pub(crate) struct Origin<'a> {
    pub dir: &'a Path,
    /// The directory as shown in diagnostics (the main file's name without its last part).
    pub shown_dir: &'a Path,
    pub path: Option<PathBuf>,
    /// Specs held in memory (a binary that embeds its specs), by their shown names: when given,
    /// `extends` is looked up here and nothing is read from disk.
    pub embedded: Option<&'a [(&'a str, &'a str)]>,
}

/// Reads the main file (already in `sources` as file 0) and every spec it extends, into one
/// raw spec, its spans in the span space of `sources`. `None` when a file does not read as
/// TOML (reported).
pub(crate) fn read(
    sources: &mut Sources,
    origin: &Origin<'_>,
    problems: &mut Problems,
) -> Option<RawSpec> {
    let main = document::read(&sources.padded(0), problems)?;
    let mut chain: Vec<PathBuf> = origin.path.iter().filter_map(canonical).collect();
    let mut shown_chain: Vec<PathBuf> = vec![normal(
        &origin.shown_dir.join(
            Path::new(&sources.files()[0].name)
                .file_name()
                .unwrap_or_default(),
        ),
    )];
    let mut dir = origin.dir.to_path_buf();
    let mut shown_dir = origin.shown_dir.to_path_buf();
    // The chain, the main spec first.
    let mut specs = vec![main];
    while let Some(extends) = specs.last().and_then(|s| s.extends.clone()) {
        if specs.len() == MAX_EXTENDS_DEPTH {
            problems.push(
                Problem::new(
                    extends.span.clone(),
                    format!(
                        "a spec may extend at most {} others in a chain",
                        MAX_EXTENDS_DEPTH - 1
                    ),
                    "one `extends` too many",
                )
                .note("make the chain shorter: merge two of its specs"),
            );
            return None;
        }
        let relative = Path::new(&extends.value);
        let path = dir.join(relative);
        let shown = shown_dir.join(relative);
        let shown_name = shown.to_string_lossy().into_owned();
        let repeated = match origin.embedded {
            Some(_) => shown_chain.contains(&normal(&shown)),
            None => canonical(&path).is_some_and(|c| chain.contains(&c)),
        };
        if repeated {
            problems.push(
                Problem::new(
                    extends.span.clone(),
                    format!("`{}` extends itself through this chain", extends.value),
                    "this leads back to a spec already in the chain",
                )
                .note("a spec cannot (directly or indirectly) extend itself"),
            );
            return None;
        }
        let read = match origin.embedded {
            Some(files) => files
                .iter()
                .find(|(name, _)| normal(Path::new(name)) == normal(&shown))
                .map(|(_, text)| (*text).to_string())
                .ok_or_else(|| "not among the embedded specs".to_string()),
            None => crate::read_spec(&path).map_err(|e| e.to_string()),
        };
        let text = match read {
            Ok(text) => text,
            Err(e) => {
                problems.push(Problem::new(
                    extends.span.clone(),
                    format!("cannot read the extended spec `{shown_name}`: {e}"),
                    "extended here",
                ));
                return None;
            }
        };
        let index = sources.add(&shown_name, &text);
        let base = document::read(&sources.padded(index), problems)?;
        chain.extend(canonical(&path));
        shown_chain.push(normal(&shown));
        dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        shown_dir = shown.parent().map(Path::to_path_buf).unwrap_or_default();
        specs.push(base);
    }
    // Merge from the root of the chain down: each spec overrides what it extends.
    let mut merged = specs.pop()?;
    refuse_stray_replaces(&merged, problems);
    while let Some(spec) = specs.pop() {
        merged = merge(merged, spec, problems);
    }
    Some(merged)
}

/// A path with its `.` parts dropped and `dir/..` pairs folded, for comparing names of
/// embedded specs (which are not on disk to canonicalise).
fn normal(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir if out.file_name().is_some() => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

fn canonical(path: &PathBuf) -> Option<PathBuf> {
    std::fs::canonicalize(path).ok()
}

/// `replaces` in a spec that extends nothing: there is nothing to replace.
fn refuse_stray_replaces(spec: &RawSpec, problems: &mut Problems) {
    let flags = spec
        .bodies
        .iter()
        .map(|b| &b.replaces)
        .chain(spec.joints.iter().map(|j| &j.replaces))
        .chain(spec.closures.iter().map(|c| &c.replaces))
        .chain(spec.task_points.iter().map(|t| &t.replaces))
        .chain(spec.sensors.iter().map(|s| &s.replaces));
    for r in flags.flatten() {
        problems.push(
            Problem::new(
                r.span.clone(),
                "`replaces` in a spec that extends no other",
                "there is no inherited item to replace",
            )
            .note("`replaces = true` belongs in a spec with `extends = \"...\"`"),
        );
    }
}

/// `spec` applied on top of `base`.
fn merge(base: RawSpec, spec: RawSpec, problems: &mut Problems) -> RawSpec {
    let model = match (base.model, spec.model) {
        (Some(b), Some(s)) => Some(merge_model(b, s, problems)),
        (b, s) => s.or(b),
    };
    let mut parameters = base.parameters;
    for p in spec.parameters {
        match parameters.iter_mut().find(|b| b.name.value == p.name.value) {
            Some(b) => override_parameter(b, p),
            None => parameters.push(p),
        }
    }
    RawSpec {
        extends: spec.extends,
        model,
        parameters,
        bodies: items(base.bodies, spec.bodies, "body", problems, |b| {
            (b.name.as_ref(), b.replaces.as_ref(), b.header.clone())
        }),
        joints: items(base.joints, spec.joints, "joint", problems, |j| {
            (j.coordinate.as_ref(), j.replaces.as_ref(), j.header.clone())
        }),
        closures: items(base.closures, spec.closures, "closure", problems, |c| {
            let span = c.name.as_ref().map(|n| n.span.clone()).unwrap_or(0..0);
            (c.name.as_ref(), c.replaces.as_ref(), span)
        }),
        task_points: items(
            base.task_points,
            spec.task_points,
            "task point",
            problems,
            |t| (t.name.as_ref(), t.replaces.as_ref(), t.at.span.clone()),
        ),
        sensors: items(base.sensors, spec.sensors, "sensor", problems, |s| {
            let span = s.name.as_ref().map(|n| n.span.clone()).unwrap_or(0..0);
            (s.name.as_ref(), s.replaces.as_ref(), span)
        }),
    }
}

/// `[model]` keys given by the extending spec replace the inherited ones; the kind cannot
/// change (every vector and inertia of the base is written for it).
fn merge_model(base: RawModel, spec: RawModel, problems: &mut Problems) -> RawModel {
    if let (Some(b), Some(s)) = (&base.kind, &spec.kind)
        && b.value != s.value
    {
        problems.push(
            Problem::new(
                s.span.clone(),
                "an extending spec cannot change `kind`",
                "differs from the extended spec's kind",
            )
            .related(b.span.clone(), "the extended spec's kind"),
        );
    }
    RawModel {
        header: spec.header,
        name: spec.name.or(base.name),
        description: spec.description.or(base.description),
        kind: base.kind.or(spec.kind),
        gravity: spec.gravity.or(base.gravity),
        precision: spec.precision.or(base.precision),
    }
}

/// The keys the extending spec gives for an inherited parameter replace the base's; a value
/// or an expression replaces both (a parameter has one or the other).
fn override_parameter(base: &mut RawParam, spec: RawParam) {
    if spec.value.is_some()
        || spec.expr.is_some()
        || spec.keys.has("value")
        || spec.keys.has("expr")
    {
        base.value = spec.value;
        base.expr = spec.expr;
    }
    base.header = spec.header;
    base.name = spec.name;
    base.kind = spec.kind.or(base.kind.take());
    base.range = spec.range.or(base.range.take());
    base.unit = spec.unit.or(base.unit.take());
    base.doc = spec.doc.or(base.doc.take());
    base.positive = spec.positive.or(base.positive.take());
    base.keys.override_with(spec.keys);
}

/// The base's items, each replaced where the extending spec replaces it, then the extending
/// spec's new items. A same-named item without `replaces = true` is refused (pointing at both),
/// and so is a `replaces` that names nothing inherited.
fn items<T>(
    mut base: Vec<T>,
    added: Vec<T>,
    what: &str,
    problems: &mut Problems,
    id: impl Fn(&T) -> (Option<&Sp<String>>, Option<&Sp<bool>>, Span),
) -> Vec<T> {
    let inherited = base.len();
    for item in added {
        let (name, replaces, header) = id(&item);
        let replaces = replaces.filter(|r| r.value);
        let found = name.and_then(|n| {
            base[..inherited]
                .iter()
                .position(|b| id(b).0.is_some_and(|bn| bn.value == n.value))
        });
        match (found, replaces) {
            (Some(i), Some(_)) => base[i] = item,
            (Some(i), None) => {
                let n = name.map(|n| n.value.as_str()).unwrap_or_default();
                let at = name.map(|n| n.span.clone()).unwrap_or(header);
                let first = id(&base[i]).0.map(|n| n.span.clone()).unwrap_or(0..0);
                problems.push(
                    Problem::new(
                        at,
                        format!("{what} `{n}` is already defined by the extended spec"),
                        format!("a second {what} called `{n}`"),
                    )
                    .related(first, "inherited from here")
                    .note(format!(
                        "to replace the inherited {what}, add `replaces = true`; to add another, give it a new name"
                    )),
                );
            }
            (None, Some(r)) => {
                let n = name.map(|n| n.value.as_str()).unwrap_or_default();
                problems.push(
                    Problem::new(
                        r.span.clone(),
                        format!("{what} `{n}` replaces nothing: the extended spec has no {what} of that name"),
                        "nothing inherited to replace",
                    )
                    .note("drop `replaces` to add a new item"),
                );
            }
            (None, None) => base.push(item),
        }
    }
    base
}

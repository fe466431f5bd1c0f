//! Names: the identifier rule every name of a spec follows (names become Rust identifiers and
//! appear in expressions), namespaces that report duplicates with both locations, and the
//! declaration spans a valid linkage keeps for consumers that report problems about names.

use crate::diagnostic::{Problem, Problems};
use crate::document::{RawSpec, Sp, Span, closest};
use crate::linkage::{NameKind, NameSpans};
use std::collections::BTreeMap;

/// `[A-Za-z_][A-Za-z0-9_]*`.
pub(crate) fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Reports `name` unless it is an identifier; `what` is e.g. "body name".
pub(crate) fn check_identifier(name: &Sp<String>, what: &str, problems: &mut Problems) -> bool {
    if is_identifier(&name.value) {
        return true;
    }
    problems.push(
        Problem::new(
            name.span.clone(),
            format!("invalid {what} `{}`", name.value.escape_debug()),
            "not an identifier",
        )
        .note("names are identifiers: a letter or `_`, then letters, digits or `_`"),
    );
    false
}

/// The names declared so far of one kind, with where each was first declared.
#[derive(Debug, Default)]
pub(crate) struct Namespace {
    first: BTreeMap<String, Span>,
}

impl Namespace {
    /// Declares `name`; reports a duplicate (pointing at both places) and returns false if it
    /// was already declared. `what` is e.g. "body".
    pub fn declare(&mut self, name: &Sp<String>, what: &str, problems: &mut Problems) -> bool {
        if let Some(first) = self.first.get(&name.value) {
            problems.push(
                Problem::new(
                    name.span.clone(),
                    format!("duplicate {what} name `{}`", name.value),
                    format!("a second {what} called `{}`", name.value),
                )
                .related(first.clone(), "first defined here"),
            );
            return false;
        }
        self.first.insert(name.value.clone(), name.span.clone());
        true
    }

    pub fn contains(&self, name: &str) -> bool {
        self.first.contains_key(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.first.keys().map(String::as_str)
    }
}

/// An "unknown X" problem with a "did you mean" note when a declared name is close.
pub(crate) fn unknown<'c>(
    span: Span,
    what: &str,
    name: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Problem {
    let p = Problem::new(
        span,
        format!("unknown {what} `{name}`"),
        format!("no {what} is called `{name}`"),
    );
    match closest(name, candidates) {
        Some(c) => p.note(format!("did you mean `{c}`?")),
        None => p,
    }
}

/// Where every name of a valid spec is declared. Read from the raw spec once validation has
/// passed, so every name is an identifier, unique in its kind.
pub(crate) fn spans(raw: &RawSpec) -> NameSpans {
    let mut out = NameSpans::default();
    let mut put = |kind, name: Option<&Sp<String>>| {
        if let Some(n) = name {
            out.declare(kind, &n.value, n.span.clone());
        }
    };
    put(
        NameKind::Model,
        raw.model.as_ref().and_then(|m| m.name.as_ref()),
    );
    for p in &raw.parameters {
        put(NameKind::Parameter, Some(&p.name));
    }
    for j in &raw.joints {
        put(NameKind::Coordinate, j.coordinate.as_ref());
        put(NameKind::Joint, j.name.as_ref().or(j.coordinate.as_ref()));
    }
    for c in &raw.closures {
        put(NameKind::Closure, c.name.as_ref());
    }
    for t in &raw.task_points {
        put(NameKind::TaskPoint, t.name.as_ref());
    }
    for s in &raw.sensors {
        put(NameKind::Sensor, s.name.as_ref());
    }
    for b in &raw.bodies {
        let Some(body) = &b.name else { continue };
        put(NameKind::Body, Some(body));
        for (point, _) in &b.points {
            let qualified = Sp {
                value: format!("{}.{}", body.value, point.value),
                span: point.span.clone(),
            };
            put(NameKind::Point, Some(&qualified));
        }
    }
    out
}

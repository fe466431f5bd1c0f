//! Reading the TOML document into the raw spec: the spec's tables as written, every value with
//! its byte span in the file. This layer owns the *shape* of the file: TOML syntax, unknown keys
//! (typos), wrong types, missing required keys, enumerated words (`kind`, `type`,
//! `assembly_mode`, `working_modes`), literal numbers that are not finite, parameter
//! expressions that do not parse, and free text that is not only text (see `text`). What the
//! values *mean* (names resolving, the joint tree, physics) is checked by `validate`. Every
//! problem is collected; reading goes on past each one.

use crate::diagnostic::{Problem, Problems};
use crate::expr::{Expr, NameRef, parse_with_names};
use crate::linkage::{AssemblyMode, JointType, Kind, Precision};
use crate::text;
use std::collections::BTreeMap;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

pub(crate) type Span = Range<usize>;

/// A value and where it is written.
#[derive(Debug, Clone)]
pub(crate) struct Sp<T> {
    pub value: T,
    pub span: Span,
}

/// A number as written: a literal, or a parameter expression (already parsed), with the file
/// spans of the parameter names it mentions.
#[derive(Debug, Clone)]
pub(crate) struct Num {
    pub expr: Expr,
    /// Parameter names, located in the file.
    pub names: Vec<NameRef>,
    pub span: Span,
}

/// An array of numbers (a point, an axis, a gravity vector). Its length is checked against the
/// spec kind by validation.
#[derive(Debug, Clone)]
pub(crate) struct Vector {
    pub items: Vec<Num>,
    pub span: Span,
}

/// `[min, max]` as two literal numbers.
#[derive(Debug, Clone)]
pub(crate) struct Pair {
    pub min: Sp<f64>,
    pub max: Sp<f64>,
    pub span: Span,
}

/// The keys present in a table (those the table allows), with their spans.
#[derive(Debug, Clone, Default)]
pub(crate) struct Keys(BTreeMap<String, Span>);

impl Keys {
    pub fn has(&self, key: &str) -> bool {
        self.0.contains_key(key)
    }

    pub fn span(&self, key: &str) -> Option<Span> {
        self.0.get(key).cloned()
    }

    /// The keys of a table written over this one (an extending spec's parameter over the
    /// inherited one): `other`'s keys win, and a value or an expression drops both of ours.
    pub fn override_with(&mut self, other: Keys) {
        if other.has("value") || other.has("expr") {
            self.0.remove("value");
            self.0.remove("expr");
        }
        self.0.extend(other.0);
    }
}

#[derive(Debug, Clone)]
pub(crate) struct RawModel {
    pub header: Span,
    pub name: Option<Sp<String>>,
    /// Free text.
    pub description: Option<Sp<String>>,
    pub kind: Option<Sp<Kind>>,
    pub gravity: Option<Vector>,
    pub precision: Option<Sp<Precision>>,
}

/// `kind` of a parameter as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ParamTag {
    Fixed,
    Runtime,
    Derived,
}

#[derive(Debug, Clone)]
pub(crate) struct RawParam {
    pub name: Sp<String>,
    pub header: Span,
    pub keys: Keys,
    pub value: Option<Sp<f64>>,
    pub expr: Option<Num>,
    pub kind: Option<Sp<ParamTag>>,
    pub range: Option<Pair>,
    /// Free text.
    pub unit: Option<Sp<String>>,
    /// Free text.
    pub doc: Option<Sp<String>>,
    pub positive: Option<Sp<bool>>,
}

#[derive(Debug, Clone)]
pub(crate) enum RawInertia {
    /// A single number: the planar Izz.
    Scalar(Num),
    /// An array: the spatial `[ixx, iyy, izz, ixy, ixz, iyz]`.
    Components(Vector),
}

#[derive(Debug, Clone)]
pub(crate) struct RawBody {
    pub header: Span,
    pub name: Option<Sp<String>>,
    pub mass: Option<Num>,
    pub com: Option<Vector>,
    pub inertia: Option<RawInertia>,
    /// Named points, in file order.
    pub points: Vec<(Sp<String>, Vector)>,
    /// `replaces = true`: in a spec that extends another, this item replaces the inherited
    /// one of the same name.
    pub replaces: Option<Sp<bool>>,
}

#[derive(Debug, Clone)]
pub(crate) struct RawJoint {
    pub header: Span,
    pub keys: Keys,
    pub coordinate: Option<Sp<String>>,
    pub name: Option<Sp<String>>,
    pub joint_type: Option<Sp<JointType>>,
    pub parent: Option<Sp<String>>,
    pub child: Option<Sp<String>>,
    pub origin: Option<Vector>,
    pub angle: Option<Num>,
    pub rpy: Option<Vector>,
    pub axis: Option<Vector>,
    pub actuated: Option<Sp<bool>>,
    pub limits: Option<Pair>,
    /// `drive = { ... }` (or a `[joints.drive]` table).
    pub drive: Option<RawDrive>,
    /// `armature = ...`: shorthand for a drive with only an armature.
    pub armature: Option<Num>,
    /// `replaces = true`: in a spec that extends another, this item replaces the inherited
    /// one of the same name.
    pub replaces: Option<Sp<bool>>,
}

/// A joint's drive as written: every key optional (defaults in `validate::drives`).
#[derive(Debug, Clone)]
pub(crate) struct RawDrive {
    pub gear_ratio: Option<Num>,
    pub rotor_inertia: Option<Num>,
    pub armature: Option<Num>,
    pub viscous: Option<Num>,
    pub coulomb: Option<Num>,
    pub coulomb_velocity: Option<Num>,
    pub stiffness: Option<Num>,
}

/// The keys of a drive table.
pub(crate) const DRIVE_KEYS: [&str; 7] = [
    "gear_ratio",
    "rotor_inertia",
    "armature",
    "viscous",
    "coulomb",
    "coulomb_velocity",
    "stiffness",
];

/// A point on a body: `{ body = "...", point = "..." }` or `{ body = "...", position = [...] }`.
#[derive(Debug, Clone)]
pub(crate) struct RawBodyPoint {
    /// The table (or the task point's table) the reference is written in.
    pub span: Span,
    pub body: Option<Sp<String>>,
    pub point: Option<Sp<String>>,
    pub position: Option<Vector>,
}

#[derive(Debug, Clone)]
pub(crate) struct RawClosure {
    pub name: Option<Sp<String>>,
    pub a: Option<RawBodyPoint>,
    pub b: Option<RawBodyPoint>,
    pub assembly_mode: Option<Sp<AssemblyMode>>,
    /// `joint = "pin" | "ball" | "slot" | "revolute"`; `None` when absent (a pin or ball).
    pub joint: Option<Sp<CutWord>>,
    /// The `axis` written in the tables of `a` and `b`.
    pub axes: [Option<Vector>; 2],
    /// `replaces = true`: in a spec that extends another, this item replaces the inherited
    /// one of the same name.
    pub replaces: Option<Sp<bool>>,
}

/// A closure's `joint` as written (whether it suits the spec's kind is validation's call).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CutWord {
    Pin,
    Ball,
    Slot,
    Revolute,
}

const CUT_WORDS: &[(&str, CutWord)] = &[
    ("pin", CutWord::Pin),
    ("ball", CutWord::Ball),
    ("slot", CutWord::Slot),
    ("revolute", CutWord::Revolute),
];

#[derive(Debug, Clone)]
pub(crate) struct RawTaskPoint {
    pub name: Option<Sp<String>>,
    pub at: RawBodyPoint,
    /// `working_modes = [...]` and the array's span. `None` when the key is absent, or when it
    /// did not read (reported).
    pub working_modes: Option<Sp<Vec<AssemblyMode>>>,
    /// `replaces = true`: in a spec that extends another, this item replaces the inherited
    /// one of the same name.
    pub replaces: Option<Sp<bool>>,
}

#[derive(Debug, Clone)]
pub(crate) struct RawSensor {
    pub name: Option<Sp<String>>,
    /// Free text (not an enumerated word: any kind of sensor may be named).
    pub kind: Option<Sp<String>>,
    pub body: Option<Sp<String>>,
    pub relative_to: Option<Sp<String>>,
    /// `replaces = true`: in a spec that extends another, this item replaces the inherited
    /// one of the same name.
    pub replaces: Option<Sp<bool>>,
}

/// The spec as written.
#[derive(Debug, Clone, Default)]
pub(crate) struct RawSpec {
    /// `extends = "base.toml"`: the spec this one starts from (see `compose`).
    pub extends: Option<Sp<String>>,
    pub model: Option<RawModel>,
    pub parameters: Vec<RawParam>,
    pub bodies: Vec<RawBody>,
    pub joints: Vec<RawJoint>,
    pub closures: Vec<RawClosure>,
    pub task_points: Vec<RawTaskPoint>,
    pub sensors: Vec<RawSensor>,
}

/// Every key the format knows, in any table: a key outside this set is a misspelling.
const ALL_KEYS: &[&str] = &[
    "extends",
    "replaces",
    "model",
    "parameters",
    "bodies",
    "joints",
    "closures",
    "task_points",
    "sensors",
    "name",
    "description",
    "kind",
    "gravity",
    "precision",
    "value",
    "expr",
    "range",
    "unit",
    "doc",
    "positive",
    "mass",
    "com",
    "inertia",
    "points",
    "coordinate",
    "type",
    "parent",
    "child",
    "origin",
    "angle",
    "rpy",
    "axis",
    "actuated",
    "limits",
    "a",
    "b",
    "assembly_mode",
    "joint",
    "body",
    "point",
    "position",
    "relative_to",
    "working_modes",
    "drive",
    "armature",
    "gear_ratio",
    "rotor_inertia",
    "viscous",
    "coulomb",
    "coulomb_velocity",
    "stiffness",
];

/// Most TOML syntax errors reported for one file: after a real syntax error the parser's
/// recovery mostly repeats itself.
const MAX_SYNTAX_ERRORS: usize = 10;

/// Reads `source`. On a TOML syntax error nothing else is checked (the recovered document would
/// only produce follow-on noise) and `None` is returned.
pub(crate) fn read(source: &str, problems: &mut Problems) -> Option<RawSpec> {
    let (root, errors) = DeTable::parse_recoverable(source);
    if !errors.is_empty() {
        let mut seen: Vec<(String, Span)> = Vec::new();
        for e in errors {
            let span = e.span().unwrap_or(0..0);
            let message = one_line(e.message());
            if seen.iter().any(|(m, s)| *m == message && *s == span) {
                continue;
            }
            if seen.len() == MAX_SYNTAX_ERRORS {
                break;
            }
            seen.push((message.clone(), span.clone()));
            problems.push(Problem::new(
                span,
                format!("TOML syntax error: {message}"),
                "the file is not valid TOML here",
            ));
        }
        return None;
    }
    let root_span = 0..0;
    let cx = Reader { source };
    let root = Table {
        table: root.get_ref(),
        header: root_span.clone(),
        what: "the spec".into(),
    };
    root.keys(
        &[
            "extends",
            "model",
            "parameters",
            "bodies",
            "joints",
            "closures",
            "task_points",
            "sensors",
        ],
        problems,
    );
    let mut spec = RawSpec {
        extends: root.text("extends", problems),
        ..RawSpec::default()
    };
    // A spec that extends another inherits its `[model]`: the table and its keys are optional.
    let extending = spec.extends.is_some();
    match root.table_field("model", problems) {
        Some(t) => spec.model = Some(cx.model(&t, extending, problems)),
        None if extending => {}
        None if root.get("model").is_none() => problems.push(
            Problem::new(
                root_span,
                "missing `[model]` table",
                "the spec starts without one",
            )
            .note("every spec needs `[model]` with `name` and `kind`"),
        ),
        None => {}
    }
    if let Some(params) = root.table_field("parameters", problems) {
        for (key, value) in sorted_entries(params.table) {
            let name = Sp {
                value: key.get_ref().to_string(),
                span: key.span(),
            };
            let what = format!("parameter `{}`", name.value);
            if let Some(t) = Table::of(value, what, problems) {
                spec.parameters.push(cx.parameter(name, &t, problems));
            }
        }
    }
    for t in root.array_of_tables("bodies", "body", problems) {
        spec.bodies.push(cx.body(&t, problems));
    }
    for t in root.array_of_tables("joints", "joint", problems) {
        spec.joints.push(cx.joint(&t, problems));
    }
    for t in root.array_of_tables("closures", "closure", problems) {
        spec.closures.push(cx.closure(&t, problems));
    }
    for t in root.array_of_tables("task_points", "task point", problems) {
        spec.task_points.push(cx.task_point(&t, problems));
    }
    for t in root.array_of_tables("sensors", "sensor", problems) {
        spec.sensors.push(cx.sensor(&t, problems));
    }
    Some(spec)
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A table's entries in file order (the TOML map orders them by key).
fn sorted_entries<'t, 'i>(
    table: &'t DeTable<'i>,
) -> Vec<(
    &'t Spanned<std::borrow::Cow<'i, str>>,
    &'t Spanned<DeValue<'i>>,
)> {
    let mut entries: Vec<_> = table.iter().collect();
    entries.sort_by_key(|(k, _)| k.span().start);
    entries
}

/// "a string", "an integer", ... for messages.
fn type_name(v: &DeValue<'_>) -> &'static str {
    match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a float",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date-time",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

fn wrong_type(
    key: &str,
    what: &str,
    expected: &str,
    found: &Spanned<DeValue<'_>>,
    problems: &mut Problems,
) {
    problems.push(Problem::new(
        found.span(),
        format!(
            "`{key}` of {what} must be {expected}, found {}",
            type_name(found.get_ref())
        ),
        format!("expected {expected}"),
    ));
}

/// Edit distance, for "did you mean" hints on typos.
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let subst = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = subst.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The two words of an assembly or working mode.
const MODE_WORDS: &[(&str, AssemblyMode)] = &[
    ("positive", AssemblyMode::Positive),
    ("negative", AssemblyMode::Negative),
];

/// `s` as one of `words`, or an "invalid `key`" problem (with a "did you mean" for a near miss).
fn match_word<T: Copy>(
    key: &str,
    what: &str,
    s: Sp<String>,
    words: &[(&str, T)],
    problems: &mut Problems,
) -> Option<Sp<T>> {
    if let Some((_, t)) = words.iter().find(|(w, _)| *w == s.value) {
        return Some(Sp {
            value: *t,
            span: s.span,
        });
    }
    let options: Vec<String> = words.iter().map(|(w, _)| format!("\"{w}\"")).collect();
    let mut p = Problem::new(
        s.span.clone(),
        format!("invalid `{key}` \"{}\" in {what}", s.value),
        format!("expected {}", options.join(" or ")),
    );
    if let Some(c) = closest(&s.value, words.iter().map(|(w, _)| *w)) {
        p = p.note(format!("did you mean \"{c}\"?"));
    }
    problems.push(p);
    None
}

/// The closest candidate to `word`, if it is close enough to be a likely typo.
pub(crate) fn closest<'c>(
    word: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Option<&'c str> {
    let limit = (word.chars().count() / 3).clamp(1, 3);
    // Bounded work on pathological specs (thousands of names): suggestions are a courtesy.
    if word.len() > 64 {
        return None;
    }
    let length = word.chars().count();
    candidates
        .into_iter()
        .take(1000)
        .filter(|c| c.len() <= 64)
        // Names whose lengths differ by more than the limit cannot be within it: skipped
        // before the quadratic distance (thousands of unknown names against thousands of
        // candidates made error reporting quadratic in the spec's size).
        .filter(|c| c.chars().count().abs_diff(length) <= limit)
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// A TOML table being read, with what it is for messages ("body `link1`").
struct Table<'t, 'i> {
    table: &'t DeTable<'i>,
    header: Span,
    what: String,
}

impl<'t, 'i> Table<'t, 'i> {
    /// `value` as a table, or a wrong-type problem.
    fn of(value: &'t Spanned<DeValue<'i>>, what: String, problems: &mut Problems) -> Option<Self> {
        match value.get_ref() {
            DeValue::Table(t) => Some(Table {
                table: t,
                header: value.span(),
                what,
            }),
            other => {
                problems.push(Problem::new(
                    value.span(),
                    format!("{what} must be a table, found {}", type_name(other)),
                    "expected a table",
                ));
                None
            }
        }
    }

    fn get(&self, key: &str) -> Option<&'t Spanned<DeValue<'i>>> {
        self.table.get(key)
    }

    /// Reports every key not in `allowed` (with a "did you mean" for near misses) and returns
    /// the allowed keys present.
    fn keys(&self, allowed: &[&str], problems: &mut Problems) -> Keys {
        let mut keys = Keys::default();
        for (key, _) in sorted_entries(self.table) {
            let k: &str = key.get_ref();
            if allowed.contains(&k) {
                keys.0.insert(k.to_string(), key.span());
                continue;
            }
            let mut p = Problem::new(
                key.span(),
                format!("unknown key `{k}` in {}", self.what),
                "unknown key",
            );
            p = match closest(k, allowed.iter().copied()) {
                Some(c) => p.note(format!("did you mean `{c}`?")),
                None => p.note(format!("expected one of: {}", allowed.join(", "))),
            };
            problems.push(p);
        }
        keys
    }

    fn missing(&self, key: &str, problems: &mut Problems) {
        // A misspelt key (`mas = ...`) is reported as unknown, with "did you mean `mass`?";
        // saying that `mass` is missing as well would tell the same thing twice.
        let misspelt = self.table.iter().any(|(k, _)| {
            let k: &str = k.get_ref();
            k != key && !ALL_KEYS.contains(&k) && closest(k, [key]).is_some()
        });
        if misspelt {
            return;
        }
        problems.push(Problem::new(
            self.header.clone(),
            format!("missing `{key}` in {}", self.what),
            format!("this table needs `{key}`"),
        ));
    }

    fn string(&self, key: &str, problems: &mut Problems) -> Option<Sp<String>> {
        let v = self.get(key)?;
        match v.get_ref() {
            DeValue::String(s) => Some(Sp {
                value: s.to_string(),
                span: v.span(),
            }),
            _ => {
                wrong_type(key, &self.what, "a string", v, problems);
                None
            }
        }
    }

    /// Free text (a description, a unit, a doc, a sensor's kind): a string that holds only text
    /// (see [`crate::text`]). Text with a refused character is reported and read as absent, so
    /// that it never reaches the linkage and nothing else is reported because of it.
    fn text(&self, key: &str, problems: &mut Problems) -> Option<Sp<String>> {
        let s = self.string(key, problems)?;
        text::check(&s, key, &self.what, problems).then_some(s)
    }

    fn required_string(&self, key: &str, problems: &mut Problems) -> Option<Sp<String>> {
        if self.get(key).is_none() {
            self.missing(key, problems);
        }
        self.string(key, problems)
    }

    fn boolean(&self, key: &str, problems: &mut Problems) -> Option<Sp<bool>> {
        let v = self.get(key)?;
        match v.get_ref() {
            DeValue::Boolean(b) => Some(Sp {
                value: *b,
                span: v.span(),
            }),
            _ => {
                wrong_type(key, &self.what, "`true` or `false`", v, problems);
                None
            }
        }
    }

    /// One of a fixed set of words.
    fn word<T: Copy>(
        &self,
        key: &str,
        words: &[(&str, T)],
        required: bool,
        problems: &mut Problems,
    ) -> Option<Sp<T>> {
        let s = if required {
            self.required_string(key, problems)?
        } else {
            self.string(key, problems)?
        };
        match_word(key, &self.what, s, words, problems)
    }

    /// An array of words from a fixed set; each element that is not one is reported. `None`
    /// when the key is absent, is not an array, or has an element that did not read (so that
    /// what depends on the list, such as its length, is not checked on a partial one).
    fn words<T: Copy>(
        &self,
        key: &str,
        words: &[(&str, T)],
        problems: &mut Problems,
    ) -> Option<Sp<Vec<T>>> {
        let v = self.get(key)?;
        let DeValue::Array(items) = v.get_ref() else {
            wrong_type(key, &self.what, "an array of strings", v, problems);
            return None;
        };
        let mut out = Vec::with_capacity(items.len());
        let mut ok = true;
        for item in items.iter() {
            let word = match item.get_ref() {
                DeValue::String(s) => {
                    let s = Sp {
                        value: s.to_string(),
                        span: item.span(),
                    };
                    match_word(key, &self.what, s, words, problems)
                }
                _ => {
                    wrong_type(key, &self.what, "an array of strings", item, problems);
                    None
                }
            };
            match word {
                Some(w) => out.push(w.value),
                None => ok = false,
            }
        }
        ok.then_some(Sp {
            value: out,
            span: v.span(),
        })
    }

    fn table_field(&self, key: &str, problems: &mut Problems) -> Option<Table<'t, 'i>> {
        let v = self.get(key)?;
        match v.get_ref() {
            DeValue::Table(t) => Some(Table {
                table: t,
                header: v.span(),
                what: format!("`{key}`"),
            }),
            _ => {
                wrong_type(key, &self.what, "a table", v, problems);
                None
            }
        }
    }

    /// `[[key]]` entries, each a table.
    fn array_of_tables(
        &self,
        key: &str,
        singular: &str,
        problems: &mut Problems,
    ) -> Vec<Table<'t, 'i>> {
        let Some(v) = self.get(key) else {
            return Vec::new();
        };
        let DeValue::Array(items) = v.get_ref() else {
            problems.push(Problem::new(
                v.span(),
                format!(
                    "`{key}` must be an array of tables (`[[{key}]]`), found {}",
                    type_name(v.get_ref())
                ),
                format!("write each {singular} as a `[[{key}]]` table"),
            ));
            return Vec::new();
        };
        let mut out = Vec::new();
        for (i, item) in items.iter().enumerate() {
            let what = format!("{singular} #{}", i + 1);
            if let Some(t) = Table::of(item, what, problems) {
                out.push(t);
            }
        }
        out
    }

    /// Names the table after its `name` (or `coordinate`) value for later messages.
    fn rename(&mut self, singular: &str, name: Option<&Sp<String>>) {
        if let Some(n) = name {
            self.what = format!("{singular} `{}`", n.value);
        }
    }
}

/// Where the text of a TOML string begins in the file, when the raw text is the value verbatim
/// (no escapes): then offsets inside an expression map to exact columns.
fn string_content_start(source: &str, span: &Span, value: &str) -> Option<usize> {
    let raw = source.get(span.clone())?;
    for quote in ["\"\"\"", "'''", "\"", "'"] {
        if let Some(rest) = raw.strip_prefix(quote)
            && rest.starts_with(value)
            && rest[value.len()..].starts_with(quote)
        {
            return Some(span.start + quote.len());
        }
    }
    None
}

/// Reads tables into raw structs; holds the source for locating text inside strings.
struct Reader<'s> {
    source: &'s str,
}

impl Reader<'_> {
    /// A number or a parameter expression.
    fn number(
        &self,
        key: &str,
        what: &str,
        v: &Spanned<DeValue<'_>>,
        problems: &mut Problems,
    ) -> Option<Num> {
        let span = v.span();
        match v.get_ref() {
            DeValue::String(text) => {
                let start = string_content_start(self.source, &span, text);
                let locate = |r: &Span| match start {
                    Some(s) => s + r.start..s + r.end,
                    None => span.clone(),
                };
                match parse_with_names(text) {
                    Ok(parsed) => Some(Num {
                        expr: parsed.expr,
                        names: parsed
                            .names
                            .into_iter()
                            .map(|n| NameRef {
                                span: locate(&n.span),
                                name: n.name,
                            })
                            .collect(),
                        span,
                    }),
                    Err(e) => {
                        problems.push(Problem::new(
                            locate(&e.span),
                            format!("invalid expression in `{key}` of {what}: {}", e.message),
                            e.label,
                        ));
                        None
                    }
                }
            }
            _ => self.literal_value(key, what, v, problems).map(|x| Num {
                expr: Expr::Num(x),
                names: Vec::new(),
                span,
            }),
        }
    }

    /// A literal TOML number (integer or float), finite.
    fn literal_value(
        &self,
        key: &str,
        what: &str,
        v: &Spanned<DeValue<'_>>,
        problems: &mut Problems,
    ) -> Option<f64> {
        let (text, value) = match v.get_ref() {
            DeValue::Integer(i) => {
                let parsed = i64::from_str_radix(i.as_str(), i.radix())
                    .ok()
                    .map(|n| n as f64);
                (i.to_string(), parsed)
            }
            DeValue::Float(f) => (f.as_str().to_string(), f.as_str().parse::<f64>().ok()),
            DeValue::String(_) => {
                problems.push(
                    Problem::new(
                        v.span(),
                        format!("`{key}` of {what} must be a plain number, found a string"),
                        "expected a number",
                    )
                    .note("parameter expressions are not allowed here"),
                );
                return None;
            }
            _ => {
                wrong_type(key, what, "a number", v, problems);
                return None;
            }
        };
        match value {
            Some(x) if x.is_finite() => Some(x),
            _ => {
                problems.push(Problem::new(
                    v.span(),
                    format!("non-finite number `{text}` in `{key}` of {what}"),
                    "numbers must be finite",
                ));
                None
            }
        }
    }

    fn field_number(&self, t: &Table, key: &str, problems: &mut Problems) -> Option<Num> {
        let v = t.get(key)?;
        self.number(key, &t.what, v, problems)
    }

    fn field_literal(&self, t: &Table, key: &str, problems: &mut Problems) -> Option<Sp<f64>> {
        let v = t.get(key)?;
        self.literal_value(key, &t.what, v, problems)
            .map(|value| Sp {
                value,
                span: v.span(),
            })
    }

    fn vector_value(
        &self,
        key: &str,
        what: &str,
        v: &Spanned<DeValue<'_>>,
        problems: &mut Problems,
    ) -> Option<Vector> {
        let DeValue::Array(items) = v.get_ref() else {
            wrong_type(key, what, "an array of numbers", v, problems);
            return None;
        };
        let mut out = Vec::with_capacity(items.len());
        let mut ok = true;
        for item in items.iter() {
            match self.number(key, what, item, problems) {
                Some(n) => out.push(n),
                None => ok = false,
            }
        }
        ok.then_some(Vector {
            items: out,
            span: v.span(),
        })
    }

    fn field_vector(&self, t: &Table, key: &str, problems: &mut Problems) -> Option<Vector> {
        let v = t.get(key)?;
        self.vector_value(key, &t.what, v, problems)
    }

    /// `[min, max]`: two literal numbers.
    fn field_pair(&self, t: &Table, key: &str, problems: &mut Problems) -> Option<Pair> {
        let v = t.get(key)?;
        let DeValue::Array(items) = v.get_ref() else {
            wrong_type(key, &t.what, "an array `[min, max]`", v, problems);
            return None;
        };
        if items.len() != 2 {
            problems.push(Problem::new(
                v.span(),
                format!(
                    "`{key}` of {} must have 2 numbers `[min, max]`, found {}",
                    t.what,
                    items.len()
                ),
                "expected `[min, max]`",
            ));
            return None;
        }
        let min = self.literal_value(key, &t.what, &items[0], problems);
        let max = self.literal_value(key, &t.what, &items[1], problems);
        Some(Pair {
            min: Sp {
                value: min?,
                span: items[0].span(),
            },
            max: Sp {
                value: max?,
                span: items[1].span(),
            },
            span: v.span(),
        })
    }

    fn model(&self, t: &Table, extending: bool, problems: &mut Problems) -> RawModel {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: "`[model]`".into(),
        };
        t.keys(
            &["name", "description", "kind", "gravity", "precision"],
            problems,
        );
        let name = if extending {
            t.string("name", problems)
        } else {
            t.required_string("name", problems)
        };
        t.what = "`[model]`".into();
        RawModel {
            header: t.header.clone(),
            name,
            description: t.text("description", problems),
            kind: t.word(
                "kind",
                &[("planar", Kind::Planar), ("spatial", Kind::Spatial)],
                !extending,
                problems,
            ),
            gravity: self.field_vector(&t, "gravity", problems),
            precision: t.word(
                "precision",
                &[("f64", Precision::F64), ("f32", Precision::F32)],
                false,
                problems,
            ),
        }
    }

    fn parameter(&self, name: Sp<String>, t: &Table, problems: &mut Problems) -> RawParam {
        let keys = t.keys(
            &["value", "expr", "kind", "range", "unit", "doc", "positive"],
            problems,
        );
        RawParam {
            header: t.header.clone(),
            value: self.field_literal(t, "value", problems),
            expr: match t.get("expr") {
                Some(v) if !matches!(v.get_ref(), DeValue::String(_)) => {
                    wrong_type("expr", &t.what, "a string", v, problems);
                    None
                }
                _ => self.field_number(t, "expr", problems),
            },
            kind: t.word(
                "kind",
                &[
                    ("fixed", ParamTag::Fixed),
                    ("runtime", ParamTag::Runtime),
                    ("derived", ParamTag::Derived),
                ],
                false,
                problems,
            ),
            range: self.field_pair(t, "range", problems),
            unit: t.text("unit", problems),
            doc: t.text("doc", problems),
            positive: t.boolean("positive", problems),
            keys,
            name,
        }
    }

    fn body(&self, t: &Table, problems: &mut Problems) -> RawBody {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: t.what.clone(),
        };
        let name = t.required_string("name", problems);
        t.rename("body", name.as_ref());
        t.keys(
            &["name", "mass", "com", "inertia", "points", "replaces"],
            problems,
        );
        if t.get("mass").is_none() {
            t.missing("mass", problems);
        }
        let inertia = match t.get("inertia") {
            None => {
                t.missing("inertia", problems);
                None
            }
            Some(v) => match v.get_ref() {
                DeValue::Array(_) => self
                    .vector_value("inertia", &t.what, v, problems)
                    .map(RawInertia::Components),
                _ => self
                    .number("inertia", &t.what, v, problems)
                    .map(RawInertia::Scalar),
            },
        };
        let mut points = Vec::new();
        if let Some(pt) = t.table_field("points", problems) {
            for (key, value) in sorted_entries(pt.table) {
                let pname = Sp {
                    value: key.get_ref().to_string(),
                    span: key.span(),
                };
                let what = format!("point `{}` of {}", pname.value, t.what);
                if let Some(v) = self.vector_value(&pname.value, &what, value, problems) {
                    points.push((pname, v));
                }
            }
        }
        RawBody {
            replaces: t.boolean("replaces", problems),
            header: t.header.clone(),
            mass: self.field_number(&t, "mass", problems),
            com: self.field_vector(&t, "com", problems),
            inertia,
            points,
            name,
        }
    }

    fn joint(&self, t: &Table, problems: &mut Problems) -> RawJoint {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: t.what.clone(),
        };
        let coordinate = t.required_string("coordinate", problems);
        t.rename("joint", coordinate.as_ref());
        let keys = t.keys(
            &[
                "coordinate",
                "name",
                "type",
                "parent",
                "child",
                "origin",
                "angle",
                "rpy",
                "axis",
                "actuated",
                "limits",
                "replaces",
                "drive",
                "armature",
            ],
            problems,
        );
        let drive = t.table_field("drive", problems).map(|d| {
            let mut d = d;
            d.what = format!("the drive of {}", t.what);
            d.keys(&DRIVE_KEYS, problems);
            let num = |key: &str, problems: &mut Problems| self.field_number(&d, key, problems);
            RawDrive {
                gear_ratio: num("gear_ratio", problems),
                rotor_inertia: num("rotor_inertia", problems),
                armature: num("armature", problems),
                viscous: num("viscous", problems),
                coulomb: num("coulomb", problems),
                coulomb_velocity: num("coulomb_velocity", problems),
                stiffness: num("stiffness", problems),
            }
        });
        RawJoint {
            replaces: t.boolean("replaces", problems),
            header: t.header.clone(),
            name: t.string("name", problems),
            joint_type: t.word(
                "type",
                &[
                    ("revolute", JointType::Revolute),
                    ("prismatic", JointType::Prismatic),
                ],
                true,
                problems,
            ),
            parent: t.required_string("parent", problems),
            child: t.required_string("child", problems),
            origin: self.field_vector(&t, "origin", problems),
            angle: self.field_number(&t, "angle", problems),
            rpy: self.field_vector(&t, "rpy", problems),
            axis: self.field_vector(&t, "axis", problems),
            actuated: t.boolean("actuated", problems),
            limits: self.field_pair(&t, "limits", problems),
            drive,
            armature: self.field_number(&t, "armature", problems),
            keys,
            coordinate,
        }
    }

    /// The body/point/position keys of `t` (a closure end, or a task point's own table).
    fn body_point(&self, t: &Table, problems: &mut Problems) -> RawBodyPoint {
        if t.get("point").is_some() && t.get("position").is_some() {
            let span = t
                .get("position")
                .map(|v| v.span())
                .unwrap_or(t.header.clone());
            problems.push(Problem::new(
                span,
                format!("{} gives both `point` and `position`", t.what),
                "give one of them",
            ));
        } else if t.get("point").is_none() && t.get("position").is_none() {
            problems.push(Problem::new(
                t.header.clone(),
                format!("{} needs `point` (a named point) or `position`", t.what),
                "neither is given",
            ));
        }
        RawBodyPoint {
            span: t.header.clone(),
            body: t.required_string("body", problems),
            point: t.string("point", problems),
            position: self.field_vector(t, "position", problems),
        }
    }

    fn closure(&self, t: &Table, problems: &mut Problems) -> RawClosure {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: t.what.clone(),
        };
        let name = t.required_string("name", problems);
        t.rename("closure", name.as_ref());
        t.keys(
            &["name", "a", "b", "assembly_mode", "joint", "replaces"],
            problems,
        );
        let end = |key: &str, problems: &mut Problems| {
            let Some(v) = t.get(key) else {
                t.missing(key, problems);
                return None;
            };
            let what = format!("point `{key}` of {}", t.what);
            let et = Table::of(v, what, problems)?;
            et.keys(&["body", "point", "position", "axis"], problems);
            let axis = self.field_vector(&et, "axis", problems);
            Some((self.body_point(&et, problems), axis))
        };
        let (a, axis_a) = end("a", problems).unzip();
        let (b, axis_b) = end("b", problems).unzip();
        RawClosure {
            replaces: t.boolean("replaces", problems),
            a,
            b,
            assembly_mode: t.word("assembly_mode", MODE_WORDS, true, problems),
            joint: t.word("joint", CUT_WORDS, false, problems),
            axes: [axis_a.flatten(), axis_b.flatten()],
            name,
        }
    }

    fn task_point(&self, t: &Table, problems: &mut Problems) -> RawTaskPoint {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: t.what.clone(),
        };
        let name = t.required_string("name", problems);
        t.rename("task point", name.as_ref());
        t.keys(
            &[
                "name",
                "body",
                "point",
                "position",
                "working_modes",
                "replaces",
            ],
            problems,
        );
        RawTaskPoint {
            replaces: t.boolean("replaces", problems),
            at: self.body_point(&t, problems),
            working_modes: t.words("working_modes", MODE_WORDS, problems),
            name,
        }
    }

    fn sensor(&self, t: &Table, problems: &mut Problems) -> RawSensor {
        let mut t = Table {
            table: t.table,
            header: t.header.clone(),
            what: t.what.clone(),
        };
        let name = t.required_string("name", problems);
        t.rename("sensor", name.as_ref());
        t.keys(
            &["name", "kind", "body", "relative_to", "replaces"],
            problems,
        );
        RawSensor {
            replaces: t.boolean("replaces", problems),
            kind: t.text("kind", problems),
            body: t.required_string("body", problems),
            relative_to: t.string("relative_to", problems),
            name,
        }
    }
}

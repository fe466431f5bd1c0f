//! The one namespace that owns every identifier of a generated module. A spec's names are
//! hostile input: a coordinate may be called `qd`, `t0`, `s_q1` or `box`, two task points `tip`
//! and `TIP`. Every identifier the emitter writes is obtained here, so a clash is impossible by
//! construction rather than avoided by a blacklist:
//!
//! - the generator's own names (module items, function arguments, helpers) are reserved first,
//!   so no name derived from the spec can take them;
//! - a *local* derived from the spec (a coordinate `q1` and its `q1_dot`, a derived parameter,
//!   `s_q1`) takes its preferred form if that is free and otherwise a numbered variant — it is
//!   private to the function, so renaming it changes nothing a caller sees;
//! - a *public* name derived from the spec (a fixed parameter's constant `L1`, a task point's
//!   `foot_position`, `FootPoint`) must be exactly what the spec implies: a clash with the
//!   generator or with another spec name is a [`NameClash`] naming both origins, which
//!   `model-gen check` reports at both places in the spec;
//! - keywords (strict, reserved and weak, Rust 2024) never become identifiers: a public field
//!   becomes a raw identifier (`r#type`), a local a numbered variant, and the names that cannot be
//!   raw (`self`, `Self`, `super`, `crate`, `_`) a clash.
//!
//! Scopes nest: a function's temporaries (`t0`, `t1`, … numbered per function) live in a scope
//! pushed for that function, over the module's names.

use model_spec::NameKind;
use proc_macro2::{Ident, Span};
use std::collections::BTreeMap;

/// Every Rust keyword: strict, reserved and weak (2024 edition), plus the prelude names a
/// pattern would match instead of binding (`let None = …` does not bind).
const KEYWORDS: &[&str] = &[
    // strict
    "as",
    "async",
    "await",
    "break",
    "const",
    "continue",
    "crate",
    "dyn",
    "else",
    "enum",
    "extern",
    "false",
    "fn",
    "for",
    "if",
    "impl",
    "in",
    "let",
    "loop",
    "match",
    "mod",
    "move",
    "mut",
    "pub",
    "ref",
    "return",
    "self",
    "Self",
    "static",
    "struct",
    "super",
    "trait",
    "true",
    "type",
    "unsafe",
    "use",
    "where",
    "while", // reserved
    "abstract",
    "become",
    "box",
    "do",
    "final",
    "gen",
    "macro",
    "override",
    "priv",
    "try",
    "typeof",
    "unsized",
    "virtual",
    "yield", // weak
    "macro_rules",
    "raw",
    "safe",
    "union",
    "static",
];

/// Keywords that cannot be written as raw identifiers.
const NOT_RAW: &[&str] = &["self", "Self", "super", "crate", "_"];

/// Names in scope in every module that a spec-derived item must not shadow or take.
const PRELUDE: &[&str] = &[
    "Ok",
    "Err",
    "Some",
    "None",
    "Result",
    "Option",
    "Default",
    "Clone",
    "Copy",
    "Debug",
    "PartialEq",
    "f64",
    "f32",
    "usize",
    "bool",
    "core",
    "libm",
    "model_kernel",
    "std",
    "alloc",
];

/// Who asked for a name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The generator itself; the text says what the name is for.
    Generator(&'static str),
    /// A spec item: its kind and name, and what the identifier is (e.g. "its constant").
    Spec {
        kind: NameKind,
        name: String,
        role: String,
    },
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::Generator(what) => write!(f, "the generator ({what})"),
            Origin::Spec { kind, name, role } => {
                write!(f, "{} `{name}` ({role})", kind_text(*kind))
            }
        }
    }
}

/// A word for a kind of spec item.
pub fn kind_text(kind: NameKind) -> &'static str {
    match kind {
        NameKind::Model => "model",
        NameKind::Parameter => "parameter",
        NameKind::Body => "body",
        NameKind::Point => "point",
        NameKind::Joint => "joint",
        NameKind::Coordinate => "coordinate",
        NameKind::Closure => "closure",
        NameKind::TaskPoint => "task point",
        NameKind::Sensor => "sensor",
    }
}

/// Two origins that need the same public identifier.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{second} needs the Rust identifier `{ident}`, already taken by {first}")]
pub struct NameClash {
    pub ident: String,
    pub first: Origin,
    pub second: Origin,
}

/// The identifiers of one module, in nested scopes.
#[derive(Debug, Default)]
pub struct Namespace {
    scopes: Vec<BTreeMap<String, Origin>>,
}

/// Whether `s` is `[A-Za-z_][A-Za-z0-9_]*`.
fn is_ascii_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Whether `s` is a keyword (any edition's, strict, reserved or weak) or `_`.
pub fn is_keyword(s: &str) -> bool {
    KEYWORDS.contains(&s) || s == "_"
}

/// A plain identifier token for a name already checked to be a non-keyword identifier.
pub fn ident(name: &str) -> Ident {
    Ident::new(name, Span::call_site())
}

impl Namespace {
    pub fn new() -> Namespace {
        let mut ns = Namespace {
            scopes: vec![BTreeMap::new()],
        };
        for p in PRELUDE {
            ns.reserve(p, "prelude name");
        }
        ns
    }

    fn get(&self, name: &str) -> Option<&Origin> {
        self.scopes.iter().rev().find_map(|s| s.get(name))
    }

    fn insert(&mut self, name: String, origin: Origin) {
        if let Some(top) = self.scopes.last_mut() {
            top.insert(name, origin);
        }
    }

    /// Whether `name` is taken in any open scope.
    pub fn is_taken(&self, name: &str) -> bool {
        self.get(name).is_some()
    }

    /// Reserves one of the generator's own names (the generator's names never clash with each
    /// other: a reservation only records them).
    pub fn reserve(&mut self, name: &str, what: &'static str) -> Ident {
        self.insert(name.to_string(), Origin::Generator(what));
        ident(name)
    }

    /// Opens a scope (a function body).
    pub fn push(&mut self) {
        self.scopes.push(BTreeMap::new());
    }

    /// Closes the innermost scope.
    pub fn pop(&mut self) {
        if self.scopes.len() > 1 {
            self.scopes.pop();
        }
    }

    /// A fresh identifier close to `preferred` (made an identifier if it is not one): itself if
    /// it is free and not a keyword, else `preferred_1`, `preferred_2`, … For locals and
    /// temporaries, whose names no caller sees.
    pub fn fresh(&mut self, preferred: &str, origin: Origin) -> Ident {
        let mut base: String = preferred
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        if !is_ascii_identifier(&base) {
            base.insert(0, '_');
        }
        let mut name = base.clone();
        let mut k = 1usize;
        while is_keyword(&name) || self.is_taken(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        self.insert(name.clone(), origin);
        ident(&name)
    }

    /// [`Namespace::fresh`], kept for the whole module even when a function's scope is open
    /// (a value named while emitting one function reads the same in every later one).
    pub fn fresh_module(&mut self, preferred: &str, origin: Origin) -> Ident {
        let id = self.fresh(preferred, origin.clone());
        if self.scopes.len() > 1 {
            let name = id.to_string();
            if let Some(top) = self.scopes.last_mut() {
                top.remove(&name);
            }
            self.scopes[0].insert(name, origin);
        }
        id
    }

    /// Exactly `name`, a public item derived from the spec; a clash with anything already in
    /// the module is an error naming both origins.
    pub fn exact(&mut self, name: &str, origin: Origin) -> Result<Ident, Box<NameClash>> {
        if let Some(first) = self.get(name) {
            return Err(Box::new(NameClash {
                ident: name.to_string(),
                first: first.clone(),
                second: origin,
            }));
        }
        if !is_ascii_identifier(name) || is_keyword(name) {
            // Public item names are built by the emitter with suffixes (`_position`, `Point`)
            // or upper-cased, so this is the keyword case: nothing can be both a keyword and
            // the item the spec asks for.
            return Err(Box::new(NameClash {
                ident: name.to_string(),
                first: Origin::Generator("reserved keyword"),
                second: origin,
            }));
        }
        self.insert(name.to_string(), origin);
        Ok(ident(name))
    }
}

/// A public struct field named exactly like the spec's name: raw if it is a keyword; the names
/// that cannot be raw are an error.
pub fn field(name: &str, origin: Origin) -> Result<Ident, Box<NameClash>> {
    if NOT_RAW.contains(&name) || !is_ascii_identifier(name) {
        return Err(Box::new(NameClash {
            ident: name.to_string(),
            first: Origin::Generator(
                "keyword that no field may be named, even as a raw identifier",
            ),
            second: origin,
        }));
    }
    if is_keyword(name) {
        Ok(Ident::new_raw(name, Span::call_site()))
    } else {
        Ok(ident(name))
    }
}

/// `foot_point` → `FootPoint`, `TIP` → `Tip`: the CamelCase of a snake_case name.
pub fn camel_case(name: &str) -> String {
    name.split('_')
        .filter(|w| !w.is_empty())
        .map(|w| {
            let lower = w.to_ascii_lowercase();
            let mut c = lower.chars();
            match c.next() {
                Some(f) => f.to_ascii_uppercase().to_string() + c.as_str(),
                None => String::new(),
            }
        })
        .collect()
}

/// A name clash as a located diagnostic: at the second name's declaration in the spec, with
/// the first one's (when it is a spec name too) as the related place, or a note saying what the
/// generator uses the identifier for.
pub fn clash_diagnostics(
    clash: &NameClash,
    linkage: &model_spec::Linkage,
) -> model_spec::Diagnostics {
    let span_of = |o: &Origin| match o {
        Origin::Spec { kind, name, .. } => linkage.name_span(*kind, name),
        Origin::Generator(_) => None,
    };
    let message = format!(
        "{} needs the Rust identifier `{}`, already taken by {}",
        clash.second, clash.ident, clash.first
    );
    let mut problem = model_spec::Located::new(
        span_of(&clash.second).unwrap_or(0..0),
        message,
        format!("becomes `{}`", clash.ident),
    );
    match span_of(&clash.first) {
        Some(first) => {
            problem = problem.related(first, format!("also becomes `{}`", clash.ident));
        }
        None => {
            problem = problem.note(format!("`{}` is taken by {}", clash.ident, clash.first));
        }
    }
    problem = problem.note(
        "public names of the generated module (constants, functions and types derived from the spec) must be distinct, and distinct from the generator's own; rename one of them",
    );
    model_spec::located_in(linkage.sources(), vec![problem])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str) -> Origin {
        Origin::Spec {
            kind: NameKind::Coordinate,
            name: name.into(),
            role: "its angle".into(),
        }
    }

    #[test]
    fn locals_never_clash_and_never_are_keywords() {
        let mut ns = Namespace::new();
        ns.reserve("qd", "argument");
        assert_eq!(ns.fresh("qd", spec("qd")).to_string(), "qd_1");
        assert_eq!(ns.fresh("x_dot", spec("x")).to_string(), "x_dot");
        assert_eq!(ns.fresh("x_dot", spec("x_dot")).to_string(), "x_dot_1");
        assert_eq!(ns.fresh("box", spec("box")).to_string(), "box_1");
        assert_eq!(ns.fresh("_", spec("_")).to_string(), "__1");
        assert_eq!(ns.fresh("None", spec("None")).to_string(), "None_1");
        ns.push();
        assert_eq!(
            ns.fresh("t0", Origin::Generator("temporary")).to_string(),
            "t0"
        );
        ns.pop();
        ns.push();
        assert_eq!(
            ns.fresh("t0", Origin::Generator("temporary")).to_string(),
            "t0"
        );
    }

    #[test]
    fn public_clashes_name_both_origins() {
        let mut ns = Namespace::new();
        ns.reserve("N", "number of tree coordinates");
        let e = ns.exact("N", spec("n")).unwrap_err();
        assert_eq!(e.first, Origin::Generator("number of tree coordinates"));
        assert!(e.to_string().contains("coordinate `n`"));
        ns.exact("tip_position", spec("tip")).unwrap();
        assert!(ns.exact("tip_position", spec("TIP")).is_err());
        assert_eq!(field("type", spec("type")).unwrap().to_string(), "r#type");
        assert!(field("self", spec("self")).is_err());
        assert_eq!(camel_case("foot"), "Foot");
        assert_eq!(camel_case("TIP_2"), "Tip2");
    }
}

//! `model-gen bench`: how long each function of a generated module takes, measured the way a
//! controller would call it (release build, fixed-size arrays, no allocation).
//!
//! The generated text is parsed ([`functions`]): every public free function becomes one timed
//! call, its arguments chosen from their names and types (q, q̇, q_a, the default assembly or
//! working modes, a task target). A scratch cargo project under the target directory
//! (`<target>/model-gen-bench/<model>/`, its own workspace, the workspace's `Cargo.lock`, the
//! kernel as a path dependency) holds the module and a harness; it is built with
//! `cargo build --release --offline` (files are rewritten only when they change, so a second run
//! of the same spec does not rebuild). The harness draws random consistent states (actuated
//! coordinates uniform within the joint limits, ±π where there are none, the passive ones from
//! `passive_coordinates` started at the limit midpoints, q̇ = `full_velocity` of a random q̇_a),
//! warms up, then times every function over all states in each round, the functions
//! interleaved (and rotated from round to round). A function's result is the median over the
//! rounds of the mean ns per call.

use crate::mechanics::Model;
use model_spec::{Linkage, ParamError, ParamKind};
use quote::ToTokens;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Consistent states every function is timed over, by default (at least 1000).
pub const DEFAULT_STATES: usize = 1000;
/// Timed rounds after the warm-up, by default (at least 7).
pub const DEFAULT_ROUNDS: usize = 21;
/// Seed of the harness's random states (fixed: two runs time the same states).
pub const DEFAULT_SEED: u64 = 0x5eed_b0a7_2024_0001;

/// Why a benchmark could not be run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Parameter(#[from] ParamError),
    #[error(
        "cannot benchmark `{function}`: no rule for its argument `{argument}: {ty}` \
         (model-gen bench knows p, q, qd, guess, qa, qd_a, qdd_a, tau, modes and an IK target)"
    )]
    Unsupported {
        function: String,
        argument: String,
        ty: String,
    },
    #[error("cannot benchmark the generated module: {0}")]
    Module(String),
    #[error("cannot {what} `{}`: {source}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Setup(String),
    #[error("cannot run `{cargo}`: {source}")]
    Cargo {
        cargo: String,
        source: std::io::Error,
    },
    #[error(
        "the benchmark harness did not build (`cargo build --release --offline` in {}):\n{log}",
        dir.display()
    )]
    Build { dir: PathBuf, log: String },
    #[error("cannot run the benchmark harness `{}`: {source}", path.display())]
    Run {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Harness(String),
    #[error("internal error in model-gen bench (please report): {0}")]
    Internal(String),
}

/// How much to measure, and where.
#[derive(Debug, Clone)]
pub struct Options {
    pub states: usize,
    pub rounds: usize,
    pub seed: u64,
    /// The cargo target directory the scratch project goes under (see [`default_target_dir`]).
    pub target_dir: PathBuf,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            states: DEFAULT_STATES,
            rounds: DEFAULT_ROUNDS,
            seed: DEFAULT_SEED,
            target_dir: default_target_dir(),
        }
    }
}

/// `CARGO_TARGET_DIR` if set, else the `target/` of the workspace model-gen was built in.
pub fn default_target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => {
            let dir = PathBuf::from(dir);
            match std::env::current_dir() {
                Ok(cwd) if dir.is_relative() => cwd.join(dir),
                _ => dir,
            }
        }
        _ => workspace_dir().join("target"),
    }
}

/// The workspace model-gen was built in (its kernel and `Cargo.lock` are used from there).
fn workspace_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    dir.canonicalize().unwrap_or(dir)
}

/// `--param` overrides split by kind.
#[derive(Debug, Clone)]
pub struct Overrides {
    /// The linkage with the fixed overrides applied (`None` when no fixed one is overridden):
    /// generate from this.
    pub linkage: Option<Linkage>,
    /// The runtime overrides, which the harness sets in `Params`, in spec order.
    pub runtime: Vec<(String, f64)>,
}

/// Splits `--param` overrides by kind (see [`Overrides`]). What `Linkage::parameter_values`
/// refuses is refused: unknown and derived names, runtime values outside their range,
/// non-positive values of positive parameters, and bodies that would not be real.
pub fn split_overrides(
    linkage: &Linkage,
    overrides: &BTreeMap<String, f64>,
) -> Result<Overrides, BenchError> {
    linkage.parameter_values(overrides)?;
    let mut fixed = linkage.clone();
    let (mut changed, mut runtime) = (false, Vec::new());
    for p in &mut fixed.parameters {
        let Some(&v) = overrides.get(&p.name) else {
            continue;
        };
        // Finite, positive where marked, bodies still real: `parameter_values` checked.
        match &mut p.kind {
            ParamKind::Fixed { value } => {
                *value = v;
                changed = true;
            }
            ParamKind::Runtime { .. } => runtime.push((p.name.clone(), v)),
            ParamKind::Derived { .. } => return Err(ParamError::Derived(p.name.clone()).into()),
        }
    }
    if changed {
        // Derived values follow from the new fixed ones; check they are still finite.
        fixed.parameter_values(&BTreeMap::new())?;
    }
    Ok(Overrides {
        linkage: changed.then_some(fixed),
        runtime,
    })
}

/// One public free function of a generated module, and how the harness calls it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Function {
    pub name: String,
    /// `(name, type)` of each argument, the type without spaces (`&[f64;N]`).
    pub arguments: Vec<(String, String)>,
    /// Returns a `Result` (can fail at a state).
    pub fallible: bool,
    /// The argument expressions of the call inside the harness loop (`s` is the state).
    call: Vec<String>,
}

/// A value the state carries besides q, q̇ and the actuated arrays, made from q when the state
/// is drawn: an IK target (`target_<task>` = `<task>_position` at q), or a per-configuration
/// struct a function takes by reference (`at_kinematics` = `Kinematics::new(&q)`).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Extra {
    field: String,
    ty: String,
    /// The expression (over `p` and `q`) that makes it.
    init: String,
    fallible: bool,
}

/// What the harness needs from a generated module.
#[derive(Debug, Clone)]
struct Module {
    functions: Vec<Function>,
    extras: Vec<Extra>,
    /// The `Params` fields, in declaration order (= the spec's runtime parameters in order).
    fields: Vec<String>,
    /// The scalar type as the harness names it: the module's alias of it (`m::Real`), or `f64`.
    scalar: String,
}

fn tokens(t: &impl ToTokens) -> String {
    t.to_token_stream()
        .to_string()
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect()
}

/// Every public free function of a generated module, in the module's order, with the harness
/// call of each; an argument no rule covers is an error naming it.
pub fn functions(code: &str) -> Result<Vec<Function>, BenchError> {
    Ok(analyse(code)?.functions)
}

fn analyse(code: &str) -> Result<Module, BenchError> {
    let file = syn::parse_file(code)
        .map_err(|e| BenchError::Module(format!("it does not parse as Rust: {e}")))?;
    // `pub type Real = f64;`: the scalar's aliases, matched as `f64` and named `Real` in the
    // harness (which defines `Real` as the module's).
    let aliases: Vec<String> = file
        .items
        .iter()
        .filter_map(|i| match i {
            syn::Item::Type(t) if matches!(tokens(&*t.ty).as_str(), "f64" | "f32") => {
                Some(t.ident.to_string())
            }
            _ => None,
        })
        .collect();
    let scalar = match aliases.first() {
        Some(a) => format!("m::{a}"),
        None => "f64".to_string(),
    };
    let norm = |ty: &str| {
        let mut t = ty.replace("::model_kernel::", "");
        for a in &aliases {
            t = replace_ident(&t, a, "f64");
        }
        replace_ident(&t, "f32", "f64")
    };
    let harness_ty = |ty: &str| {
        let mut t = ty.to_string();
        for a in &aliases {
            t = replace_ident(&t, a, "Real");
        }
        t
    };
    let mut consts = Vec::new();
    let mut fields = Vec::new();
    let mut signatures = Vec::new();
    let mut returns = BTreeMap::new();
    // Structs with `pub fn new(q: &[f64; N])`: type → fallible.
    let mut constructible = BTreeMap::new();
    for item in &file.items {
        match item {
            syn::Item::Const(c) => consts.push(c.ident.to_string()),
            syn::Item::Impl(i) if i.trait_.is_none() => {
                let ty = tokens(&*i.self_ty);
                for f in &i.items {
                    let syn::ImplItem::Fn(f) = f else { continue };
                    let inputs: Vec<String> = f.sig.inputs.iter().map(tokens).collect();
                    if matches!(f.vis, syn::Visibility::Public(_))
                        && f.sig.ident == "new"
                        && inputs.len() == 1
                        && norm(&inputs[0]).ends_with(":&[f64;N]")
                    {
                        let ret = match &f.sig.output {
                            syn::ReturnType::Type(_, t) => tokens(&**t),
                            syn::ReturnType::Default => String::new(),
                        };
                        if ret == ty || ret == "Self" {
                            constructible.insert(ty.clone(), false);
                        } else if ret.starts_with(&format!("Result<{ty},"))
                            || ret.starts_with("Result<Self,")
                        {
                            constructible.insert(ty.clone(), true);
                        }
                    }
                }
            }
            syn::Item::Struct(s) if s.ident == "Params" => {
                fields = s
                    .fields
                    .iter()
                    .filter_map(|f| f.ident.as_ref().map(|i| i.to_string()))
                    .collect();
            }
            syn::Item::Fn(f) if matches!(f.vis, syn::Visibility::Public(_)) => {
                let sig = &f.sig;
                let name = sig.ident.to_string();
                if !sig.generics.params.is_empty() || sig.variadic.is_some() {
                    return Err(BenchError::Module(format!(
                        "`{name}` is generic or variadic"
                    )));
                }
                let mut args = Vec::new();
                for input in &sig.inputs {
                    let syn::FnArg::Typed(pt) = input else {
                        return Err(BenchError::Module(format!("`{name}` takes `self`")));
                    };
                    let arg = match &*pt.pat {
                        syn::Pat::Ident(i) => i.ident.to_string(),
                        other => tokens(other),
                    };
                    args.push((arg, tokens(&*pt.ty)));
                }
                let (ret, fallible) = match &sig.output {
                    syn::ReturnType::Default => (String::from("()"), false),
                    syn::ReturnType::Type(_, ty) => {
                        let fallible = matches!(&**ty, syn::Type::Path(p)
                            if p.path.segments.last().is_some_and(|s| s.ident == "Result"));
                        (ty.to_token_stream().to_string(), fallible)
                    }
                };
                returns.insert(name.clone(), (ret, fallible));
                signatures.push((name, args, fallible));
            }
            _ => {}
        }
    }
    for needed in ["passive_coordinates", "full_velocity"] {
        if !returns.contains_key(needed) {
            return Err(BenchError::Module(format!(
                "it has no `{needed}`, which the states are made with"
            )));
        }
    }
    let mut extras: Vec<Extra> = Vec::new();
    let mut functions = Vec::new();
    for (name, args, fallible) in signatures {
        let task = name.strip_suffix("_inverse_kinematics");
        let mut call = Vec::new();
        for (arg, ty) in &args {
            let unsupported = || BenchError::Unsupported {
                function: name.clone(),
                argument: arg.clone(),
                ty: ty.clone(),
            };
            let ty_plain = norm(ty);
            let expr = match (arg.trim_start_matches('_'), ty_plain.as_str()) {
                (_, "&Params") => "p".to_string(),
                ("q" | "guess", "&[f64;N]") => "&s.q".to_string(),
                ("qd", "&[f64;N]") => "&s.qd".to_string(),
                ("qa", "&[f64;NA]") => "&s.qa".to_string(),
                ("qd_a", "&[f64;NA]") => "&s.qd_a".to_string(),
                ("qdd_a", "&[f64;NA]") => "&s.qdd_a".to_string(),
                ("tau", "&[f64;NA]") => "&s.tau".to_string(),
                ("modes", "&[Branch;NL]") if task.is_none() => "&m::DEFAULT_ASSEMBLY".to_string(),
                ("modes", t) if t.starts_with("&[Branch;") => {
                    let task = task.ok_or_else(unsupported)?;
                    let wanted = format!("{}_DEFAULT_WORKING_MODES", task.to_uppercase());
                    let c = consts
                        .iter()
                        .find(|c| **c == wanted)
                        .or_else(|| consts.iter().find(|c| c.eq_ignore_ascii_case(&wanted)))
                        .ok_or_else(|| {
                            BenchError::Module(format!(
                                "`{name}` takes working modes, but there is no `{wanted}`"
                            ))
                        })?;
                    format!("&m::{c}")
                }
                ("target", t) if t.starts_with("&[f64;") => {
                    let task = task.ok_or_else(unsupported)?;
                    let position = format!("{task}_position");
                    let (ret, pos_fallible) = returns.get(&position).ok_or_else(|| {
                        BenchError::Module(format!(
                            "`{name}` takes a target, but there is no `{position}` to make it"
                        ))
                    })?;
                    let value = if *pos_fallible {
                        // `Result<[f64; 2], ModelError>` → `[f64; 2]`.
                        ret.split_once('<')
                            .and_then(|(_, rest)| rest.rsplit_once(','))
                            .map(|(v, _)| v.trim().to_string())
                            .unwrap_or_default()
                    } else {
                        ret.clone()
                    };
                    if format!("&{}", norm(&tokens_of_str(&value))) != ty_plain {
                        return Err(BenchError::Module(format!(
                            "`{name}` takes a target `{ty}`, but `{position}` returns `{ret}`"
                        )));
                    }
                    let field = format!("target_{task}");
                    if !extras.iter().any(|e| e.field == field) {
                        extras.push(Extra {
                            field: field.clone(),
                            ty: harness_ty(&value),
                            init: format!("m::{position}(p, &q)"),
                            fallible: *pos_fallible,
                        });
                    }
                    format!("&s.{field}")
                }
                (_, t)
                    if t.strip_prefix('&')
                        .is_some_and(|t| constructible.contains_key(t)) =>
                {
                    let ty = &t[1..];
                    let field = format!("at_{}", ty.to_lowercase());
                    if !extras.iter().any(|e| e.field == field) {
                        extras.push(Extra {
                            field: field.clone(),
                            ty: format!("m::{ty}"),
                            init: format!("m::{ty}::new(&q)"),
                            fallible: constructible[ty],
                        });
                    }
                    format!("&s.{field}")
                }
                _ => return Err(unsupported()),
            };
            call.push(expr);
        }
        functions.push(Function {
            name,
            arguments: args,
            fallible,
            call,
        });
    }
    if functions.is_empty() {
        return Err(BenchError::Module("it has no public function".into()));
    }
    Ok(Module {
        functions,
        extras,
        fields,
        scalar,
    })
}

fn tokens_of_str(s: &str) -> String {
    s.chars().filter(|c| !c.is_whitespace()).collect()
}

/// `text` with every identifier `from` (whole identifiers only) replaced by `to`.
fn replace_ident(text: &str, from: &str, to: &str) -> String {
    let mut out = String::new();
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        out.push_str(if word == from { to } else { word });
        word.clear();
    };
    for c in text.chars() {
        if c.is_alphanumeric() || c == '_' {
            word.push(c);
        } else {
            flush(&mut word, &mut out);
            out.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
}

/// The harness's `src/main.rs`.
fn harness(module: &Module, runtime: &[(String, f64)], runtime_names: &[String]) -> String {
    let mut params = String::new();
    for (name, value) in runtime {
        // The `Params` fields are the runtime parameters in spec order.
        let field = runtime_names
            .iter()
            .position(|n| n == name)
            .and_then(|i| module.fields.get(i))
            .cloned()
            .unwrap_or_else(|| name.clone());
        let _ = writeln!(params, "    p.{field} = {value:?};");
    }
    let mut target_fields = String::new();
    let mut target_values = String::new();
    let mut target_inits = String::new();
    for e in &module.extras {
        let (field, init) = (&e.field, &e.init);
        let _ = writeln!(target_fields, "    {field}: {},", e.ty);
        if e.fallible {
            let _ = writeln!(
                target_values,
                "        let {field} = match {init} {{\n            Ok(v) => v,\n            \
                 Err(e) => {{\n                last_error = Some(e);\n                \
                 continue;\n            }}\n        }};"
            );
        } else {
            let _ = writeln!(target_values, "        let {field} = {init};");
        }
        let _ = write!(target_inits, " {field},");
    }
    let mut timers = String::new();
    let mut timer_table = String::new();
    let mut checks = String::new();
    let mut check_table = String::new();
    for (i, f) in module.functions.iter().enumerate() {
        let boxed: Vec<String> = f.call.iter().map(|a| format!("black_box({a})")).collect();
        let _ = writeln!(
            timers,
            "#[inline(never)]\nfn time_{i}(p: &m::Params, states: &[State]) -> u128 {{\n    \
             let start = Instant::now();\n    for s in states {{\n        \
             black_box(m::{}({}));\n    }}\n    start.elapsed().as_nanos()\n}}\n",
            f.name,
            boxed.join(", ")
        );
        let _ = writeln!(timer_table, "    (\"{}\", time_{i}),", f.name);
        if f.fallible {
            let _ = writeln!(
                checks,
                "fn check_{i}(p: &m::Params, states: &[State]) -> usize {{\n    \
                 states.iter().filter(|s| m::{}({}).is_err()).count()\n}}\n",
                f.name,
                f.call.join(", ")
            );
            let _ = writeln!(check_table, "    (\"{}\", check_{i}),", f.name);
        }
    }
    HARNESS
        .replace("@SCALAR@", &module.scalar)
        .replace("@PARAMS@\n", &params)
        .replace("@TARGET_FIELDS@\n", &target_fields)
        .replace("@TARGET_VALUES@\n", &target_values)
        .replace("@TARGET_INITS@", &target_inits)
        .replace("@TIMERS@\n", &timers)
        .replace("@TIMER_TABLE@\n", &timer_table)
        .replace("@CHECKS@\n", &checks)
        .replace("@CHECK_TABLE@\n", &check_table)
}

const HARNESS: &str = r#"//! @generated by `model-gen bench`: times every public function of `model.rs`. Do not edit.

use std::hint::black_box;
use std::time::{Duration, Instant};

#[allow(warnings)]
mod model;
use model as m;

/// The module's scalar type.
type Real = @SCALAR@;

/// Random actuated positions tried per state wanted before giving up.
const TRIES_PER_STATE: usize = 100;
/// The warm-up runs every timer at least twice and for at least this long.
const WARM_UP: Duration = Duration::from_millis(200);

/// One consistent state, and what each function takes there.
struct State {
    q: [Real; m::N],
    qd: [Real; m::N],
    qa: [Real; m::NA],
    qd_a: [Real; m::NA],
    qdd_a: [Real; m::NA],
    tau: [Real; m::NA],
@TARGET_FIELDS@
}

/// SplitMix64.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

fn params() -> m::Params {
    #[allow(unused_mut)]
    let mut p = m::Params::default();
@PARAMS@
    p
}

/// The sampling interval of a coordinate: its joint limits, ±π where it has none.
fn interval((lo, hi): (f64, f64)) -> (f64, f64) {
    use std::f64::consts::PI;
    match (lo.is_finite(), hi.is_finite()) {
        (true, true) => (lo, hi),
        (true, false) => (lo, lo + 2.0 * PI),
        (false, true) => (hi - 2.0 * PI, hi),
        (false, false) => (-PI, PI),
    }
}

fn states(p: &m::Params, count: usize, seed: u64) -> Result<(Vec<State>, usize), String> {
    let max_tries = count.saturating_mul(TRIES_PER_STATE);
    let mut rng = Rng(seed);
    let mut guess: [Real; m::N] = [0.0; m::N];
    for (g, &(lo, hi)) in guess.iter_mut().zip(m::JOINT_LIMITS.iter()) {
        let (lo, hi) = (lo as f64, hi as f64);
        if lo.is_finite() && hi.is_finite() {
            *g = (0.5 * (lo + hi)) as Real;
        }
    }
    let mut out = Vec::with_capacity(count);
    let mut tries = 0;
    let mut last_error: Option<m::ModelError> = None;
    while out.len() < count && tries < max_tries {
        tries += 1;
        let mut qa: [Real; m::NA] = [0.0; m::NA];
        for (i, a) in qa.iter_mut().enumerate() {
            let (lo, hi) = m::JOINT_LIMITS[i];
            let (lo, hi) = interval((lo as f64, hi as f64));
            *a = rng.uniform(lo, hi) as Real;
        }
        let mut qd_a: [Real; m::NA] = [0.0; m::NA];
        let mut qdd_a: [Real; m::NA] = [0.0; m::NA];
        let mut tau: [Real; m::NA] = [0.0; m::NA];
        for i in 0..m::NA {
            qd_a[i] = rng.uniform(-1.0, 1.0) as Real;
            qdd_a[i] = rng.uniform(-1.0, 1.0) as Real;
            tau[i] = rng.uniform(-1.0, 1.0) as Real;
        }
        let q = match m::passive_coordinates(p, &qa, &guess) {
            Ok(q) => q,
            Err(e) => {
                last_error = Some(e);
                continue;
            }
        };
        let qd = match m::full_velocity(p, &q, &qd_a) {
            Ok(qd) => qd,
            Err(e) => {
                last_error = Some(e);
                continue;
            }
        };
@TARGET_VALUES@
        out.push(State { q, qd, qa, qd_a, qdd_a, tau,@TARGET_INITS@ });
    }
    if out.len() < count {
        let cause = match last_error {
            Some(e) => format!(" (the last failure: {e})"),
            None => String::new(),
        };
        return Err(format!(
            "only {} of the {count} consistent states needed were found in {tries} random \
             actuated positions within the joint limits{cause}: the loops rarely or never \
             close there",
            out.len()
        ));
    }
    Ok((out, tries))
}

@TIMERS@
type Timer = fn(&m::Params, &[State]) -> u128;

const TIMERS: &[(&str, Timer)] = &[
@TIMER_TABLE@
];

@CHECKS@
type Check = fn(&m::Params, &[State]) -> usize;

const CHECKS: &[(&str, Check)] = &[
@CHECK_TABLE@
];

fn fail(message: &str) -> ! {
    eprintln!("{message}");
    std::process::exit(1)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let number = |i: usize, what: &str| -> u64 {
        match args.get(i).and_then(|a| a.parse::<u64>().ok()) {
            Some(v) if v > 0 || what == "SEED" => v,
            _ => fail(&format!("usage: harness STATES ROUNDS SEED (bad or missing {what})")),
        }
    };
    let count = number(0, "STATES") as usize;
    let rounds = number(1, "ROUNDS") as usize;
    let seed = number(2, "SEED");
    let p = params();
    if let Err(e) = p.check() {
        fail(&format!("the runtime parameters are invalid: {e}"));
    }
    let (states, tries) = match states(&p, count, seed) {
        Ok(s) => s,
        Err(e) => fail(&e),
    };
    println!("states\t{}\t{tries}", states.len());
    for (name, check) in CHECKS {
        let n = check(&p, &states);
        if n > 0 {
            println!("errors\t{name}\t{n}");
        }
    }
    let start = Instant::now();
    let mut warm = 0;
    while warm < 2 || (start.elapsed() < WARM_UP && warm < 1000) {
        for (_, timer) in TIMERS {
            black_box(timer(black_box(&p), black_box(&states)));
        }
        warm += 1;
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(rounds); TIMERS.len()];
    for round in 0..rounds {
        for k in 0..TIMERS.len() {
            let i = (k + round) % TIMERS.len();
            let ns = (TIMERS[i].1)(black_box(&p), black_box(&states));
            times[i].push(ns as f64 / states.len() as f64);
        }
    }
    for ((name, _), t) in TIMERS.iter().zip(&times) {
        let t: Vec<String> = t.iter().map(|v| format!("{v:?}")).collect();
        println!("time\t{name}\t{}", t.join("\t"));
    }
}
"#;

/// A TOML basic string.
fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn manifest(package: &str, kernel: &Path) -> String {
    format!(
        "# @generated by `model-gen bench`: a scratch project that times one generated module.\n\
         [package]\n\
         name = \"{package}\"\n\
         version = \"0.0.0\"\n\
         edition = \"2024\"\n\
         publish = false\n\
         \n\
         [dependencies]\n\
         model-kernel = {{ path = {} }}\n\
         libm = \"0.2\"\n\
         \n\
         [profile.release]\n\
         opt-level = 3\n\
         codegen-units = 1\n\
         lto = true\n\
         \n\
         # Its own workspace, not a member of the one whose target directory it lives in.\n\
         [workspace]\n",
        toml_string(&kernel.display().to_string())
    )
}

/// Writes `contents` unless `path` already holds exactly that; whether it wrote.
fn write_if_changed(path: &Path, contents: &[u8]) -> Result<bool, BenchError> {
    if std::fs::read(path).is_ok_and(|old| old == contents) {
        return Ok(false);
    }
    std::fs::write(path, contents).map_err(|source| BenchError::Io {
        what: "write",
        path: path.to_path_buf(),
        source,
    })?;
    Ok(true)
}

fn create_dir(path: &Path) -> Result<(), BenchError> {
    std::fs::create_dir_all(path).map_err(|source| BenchError::Io {
        what: "create the directory",
        path: path.to_path_buf(),
        source,
    })
}

/// `[A-Za-z0-9_-]` only, for a directory and package name.
fn sanitize(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "model".into() } else { s }
}

/// The timing of one function.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    pub name: String,
    /// Median over the rounds of the mean ns per call.
    pub median_ns: f64,
    /// Fastest round's mean ns per call.
    pub min_ns: f64,
    /// Mean ns per call of each round.
    pub rounds: Vec<f64>,
    /// States at which the function returned an error (it is timed there all the same).
    pub errors: usize,
}

/// A finished benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub model: String,
    pub states: usize,
    /// Random actuated positions drawn to find the states.
    pub tries: usize,
    pub rounds: usize,
    /// Sorted by name.
    pub timings: Vec<Timing>,
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// ns rounded to 0.01 (never to zero).
fn rounded(ns: f64) -> f64 {
    let r = (ns * 100.0).round() / 100.0;
    if r > 0.0 { r } else { ns }
}

impl Report {
    /// The object `--json` prints: function name → median ns per call.
    pub fn to_json(&self) -> Value {
        let mut out = Map::new();
        for t in &self.timings {
            out.insert(t.name.clone(), Value::from(rounded(t.median_ns)));
        }
        Value::Object(out)
    }

    /// Things worth knowing about the measurement: functions that failed at some states.
    pub fn notes(&self) -> Vec<String> {
        self.timings
            .iter()
            .filter(|t| t.errors > 0)
            .map(|t| {
                format!(
                    "`{}` returned an error at {} of the {} states (timed there all the same)",
                    t.name, t.errors, self.states
                )
            })
            .collect()
    }

    /// An aligned table sorted by name: median and min ns per call.
    pub fn table(&self) -> String {
        let width = self
            .timings
            .iter()
            .map(|t| t.name.len())
            .chain(["function".len()])
            .max()
            .unwrap_or(0);
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {} functions, {} random consistent states ({} drawn), {} rounds after a warm-up",
            self.model,
            self.timings.len(),
            self.states,
            self.tries,
            self.rounds
        );
        let _ = writeln!(
            s,
            "  {:<width$}  {:>12}  {:>12}",
            "function", "median ns", "min ns"
        );
        for t in &self.timings {
            let _ = writeln!(
                s,
                "  {:<width$}  {:>12.1}  {:>12.1}",
                t.name, t.median_ns, t.min_ns
            );
        }
        s
    }
}

fn parse_output(
    model: &str,
    text: &str,
    functions: &[Function],
    rounds: usize,
) -> Result<Report, BenchError> {
    let bad = |line: &str| BenchError::Internal(format!("unexpected harness output `{line}`"));
    let (mut states, mut tries) = (None, 0);
    let mut errors = BTreeMap::new();
    let mut times: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for line in text.lines() {
        let parts: Vec<&str> = line.split('\t').collect();
        match parts.as_slice() {
            ["states", n, t] => {
                states = Some(n.parse::<usize>().map_err(|_| bad(line))?);
                tries = t.parse().map_err(|_| bad(line))?;
            }
            ["errors", name, n] => {
                errors.insert(name.to_string(), n.parse::<usize>().map_err(|_| bad(line))?);
            }
            ["time", name, values @ ..] => {
                let v: Vec<f64> = values
                    .iter()
                    .map(|v| v.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| bad(line))?;
                if v.len() != rounds || v.iter().any(|x| !x.is_finite() || *x < 0.0) {
                    return Err(bad(line));
                }
                times.insert(name.to_string(), v);
            }
            _ => return Err(bad(line)),
        }
    }
    let states =
        states.ok_or_else(|| BenchError::Internal("the harness reported no states".into()))?;
    let mut timings = Vec::new();
    for f in functions {
        let rounds = times.remove(&f.name).ok_or_else(|| {
            BenchError::Internal(format!("the harness reported no time for `{}`", f.name))
        })?;
        let min_ns = rounds.iter().copied().fold(f64::INFINITY, f64::min);
        timings.push(Timing {
            name: f.name.clone(),
            median_ns: median(&rounds),
            min_ns,
            rounds,
            errors: errors.get(&f.name).copied().unwrap_or(0),
        });
    }
    timings.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Report {
        model: model.to_string(),
        states,
        tries,
        rounds,
        timings,
    })
}

/// Benchmarks `code`, the module generated from `model`, with the runtime parameters in
/// `runtime` set (see [`split_overrides`]). `log` receives progress lines.
pub fn run(
    model: &Model,
    code: &str,
    runtime: &[(String, f64)],
    options: &Options,
    mut log: impl FnMut(&str),
) -> Result<Report, BenchError> {
    if options.states == 0 || options.rounds == 0 {
        return Err(BenchError::Setup(
            "the benchmark needs at least one state and one round".into(),
        ));
    }
    let module = analyse(code)?;
    let runtime_names: Vec<String> = model
        .linkage
        .runtime_parameters()
        .iter()
        .map(|p| p.name.clone())
        .collect();
    if runtime_names.len() != module.fields.len() {
        return Err(BenchError::Internal(format!(
            "{} runtime parameters but {} `Params` fields",
            runtime_names.len(),
            module.fields.len()
        )));
    }
    let workspace = workspace_dir();
    let kernel = workspace.join("generated").join("kernel");
    let lock = workspace.join("Cargo.lock");
    if !kernel.join("Cargo.toml").is_file() {
        return Err(BenchError::Setup(format!(
            "the model kernel is not at {} (model-gen bench needs the source tree model-gen was \
             built in)",
            kernel.display()
        )));
    }
    let lock_text = std::fs::read(&lock).map_err(|source| BenchError::Io {
        what: "read",
        path: lock.clone(),
        source,
    })?;

    let name = sanitize(&model.linkage.name);
    let package = format!("model-gen-bench-{name}");
    let root = options.target_dir.join("model-gen-bench");
    let dir = root.join(&name);
    create_dir(&dir.join("src"))?;
    write_if_changed(
        &dir.join("Cargo.toml"),
        manifest(&package, &kernel).as_bytes(),
    )?;
    // Cargo prunes the copied lock to what this project uses: copy it again only when the
    // workspace's lock itself changed (a snapshot of it is kept next to it).
    if write_if_changed(&dir.join("Cargo.lock.workspace"), &lock_text)?
        || !dir.join("Cargo.lock").is_file()
    {
        std::fs::write(dir.join("Cargo.lock"), &lock_text).map_err(|source| BenchError::Io {
            what: "write",
            path: dir.join("Cargo.lock"),
            source,
        })?;
    }
    write_if_changed(&dir.join("src").join("model.rs"), code.as_bytes())?;
    let main = harness(&module, runtime, &runtime_names);
    write_if_changed(&dir.join("src").join("main.rs"), main.as_bytes())?;

    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let target = root.join("target");
    log(&format!(
        "building the benchmark of `{}` in {} (cargo build --release --offline)",
        model.linkage.name,
        dir.display()
    ));
    let built = Command::new(&cargo)
        .args(["build", "--release", "--offline", "--manifest-path"])
        .arg(dir.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", &target)
        .current_dir(&dir)
        .output()
        .map_err(|source| BenchError::Cargo {
            cargo: cargo.to_string_lossy().into_owned(),
            source,
        })?;
    if !built.status.success() {
        let stderr = String::from_utf8_lossy(&built.stderr);
        let log: Vec<&str> = stderr
            .lines()
            .filter(|l| {
                let t = l.trim_start();
                !(t.starts_with("Compiling ") || t.starts_with("Blocking "))
            })
            .collect();
        return Err(BenchError::Build {
            dir,
            log: log.join("\n"),
        });
    }
    let exe = target
        .join("release")
        .join(format!("{package}{}", std::env::consts::EXE_SUFFIX));
    log(&format!(
        "drawing {} states, then timing {} functions over them in {} rounds",
        options.states,
        module.functions.len(),
        options.rounds
    ));
    let out = Command::new(&exe)
        .arg(options.states.to_string())
        .arg(options.rounds.to_string())
        .arg(options.seed.to_string())
        .output()
        .map_err(|source| BenchError::Run {
            path: exe.clone(),
            source,
        })?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
        return Err(BenchError::Harness(if stderr.is_empty() {
            format!("the benchmark harness failed ({})", out.status)
        } else {
            stderr
        }));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    parse_output(
        &model.linkage.name,
        &stdout,
        &module.functions,
        options.rounds,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn golden(name: &str) -> String {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../generated/golden")
            .join(format!("{name}.rs"));
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn every_golden_function_has_a_call() {
        // Every golden module (one per shipped spec), not a list that could fall behind.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../generated/golden");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let p = e.path();
                (p.extension().is_some_and(|x| x == "rs"))
                    .then(|| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
                    .flatten()
            })
            .collect();
        names.sort();
        assert!(names.len() >= 8, "golden modules: {names:?}");
        for name in &names {
            let name = name.as_str();
            let module = analyse(&golden(name)).unwrap();
            let names: Vec<&str> = module.functions.iter().map(|f| f.name.as_str()).collect();
            for f in ["mass_matrix", "forward_dynamics", "passive_coordinates_in"] {
                assert!(names.contains(&f), "{name}: {f}");
            }
            for f in &module.functions {
                assert_eq!(f.call.len(), f.arguments.len());
            }
        }
    }

    #[test]
    fn inverse_kinematics_gets_its_target_and_working_modes() {
        let module = analyse(&golden("knee_5bar")).unwrap();
        let ik = module
            .functions
            .iter()
            .find(|f| f.name == "foot_inverse_kinematics")
            .unwrap();
        assert_eq!(
            ik.call,
            ["p", "&s.target_foot", "&m::FOOT_DEFAULT_WORKING_MODES"]
        );
        let target = module.extras.iter().find(|e| e.field == "target_foot");
        assert_eq!(target.unwrap().init, "m::foot_position(p, &q)");
        let pc = module
            .functions
            .iter()
            .find(|f| f.name == "passive_coordinates_in")
            .unwrap();
        assert_eq!(pc.call, ["p", "&s.qa", "&s.q", "&m::DEFAULT_ASSEMBLY"]);
        assert!(pc.fallible);
    }

    #[test]
    fn per_configuration_structs_are_made_from_q() {
        let code = golden("knee_5bar");
        if !code.contains("pub fn velocity_map_at(") {
            return;
        }
        let module = analyse(&code).unwrap();
        let f = module
            .functions
            .iter()
            .find(|f| f.name == "velocity_map_at")
            .unwrap();
        assert_eq!(f.call, ["p", "&s.at_kinematics"]);
        let e = module
            .extras
            .iter()
            .find(|e| e.field == "at_kinematics")
            .unwrap();
        assert_eq!(
            (e.init.as_str(), e.fallible),
            ("m::Kinematics::new(&q)", true)
        );
    }

    #[test]
    fn runtime_fields_follow_the_spec() {
        let module = analyse(&golden("knee_5bar_leg")).unwrap();
        assert_eq!(module.fields[0], "x");
        let main = harness(&module, &[("hip_y".into(), -0.4)], &module.fields.clone());
        assert!(main.contains("p.hip_y = -0.4;"));
    }

    #[test]
    fn unknown_arguments_are_refused() {
        let code = "pub fn passive_coordinates() {} pub fn full_velocity() {} \
                    pub fn odd(p: &Params, w: &[f64; 3]) -> f64 { 0.0 }";
        let e = analyse(code).unwrap_err();
        assert!(e.to_string().contains("`w: &[f64;3]`"), "{e}");
    }

    #[test]
    fn medians() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}

//! A spec's names are names, nothing more: renaming its coordinates, parameters (and every
//! reference to them in every expression), bodies, closures and task points to hostile names —
//! Rust keywords of every kind, the generator's own identifiers (arguments, module items,
//! temporaries, trig and loop symbols), case variants and derived forms of the spec's own names —
//! either is refused with a located diagnostic (by the spec check, or as a public-name clash of
//! the emitter, rendered at a real line of the spec that holds the offending name) or gives a
//! module that compiles and computes exactly what the original module computes.
//!
//! Two tests. `renamings_generate_or_clash_located` is the property, over every shipped spec:
//! random renamings, written back with `to_toml` and re-parsed (so spans are real), then derived
//! and emitted; every outcome must be one of the three above, and a renaming must never change
//! the number of symbols of the derived model (two spec names becoming one symbol). Then
//! `renamed_modules_compile_and_agree` picks, per shipped spec and from a fixed seed, a few
//! random hostile renamings that generate (repairing clashes by reverting the clashing names)
//! plus hand-made ones built from the derived forms (`q1` and `q1_dot`, a parameter `__s0`,
//! `loop_<closure>_x`, `<task>_target_x`, …), writes them and the original modules into a
//! scratch cargo project under `CARGO_TARGET_TMPDIR` that depends on `model-kernel` and `libm`
//! only, builds it offline, and compares each renamed module with its original through the
//! kernel's `Linkage`, `TaskPoint` and `InverseKinematics` traits at deterministic random
//! states: every `Ok`/`Err` the same, and every value bit-identical or within 1e-12 of the
//! magnitude of its output (the emitter orders terms by their text, so names can reorder the
//! same floating-point operations). Neither test skips silently: the number of specs, cases,
//! pairs and assembled states is asserted.

mod scratch_crate;

use model_gen::emit::namespace::{Origin, camel_case};
use model_gen::emit::rust::{EmitError, explain, generate};
use model_gen::mechanics::Model;
use model_spec::{Expr, Inertia, Kind, Linkage, NameKind, ParamKind};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestCaseError, TestRunner};
use scratch_crate::ScratchCrate;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

/// Property cases per shipped spec.
const CASES_PER_SPEC: u32 = 64;
/// Random hostile renamings compiled per shipped spec (besides the hand-made ones).
const RANDOM_PER_SPEC: usize = 3;
/// States compared per pair of modules.
const STATES: usize = 50;
/// Largest difference accepted between a value of a renamed module and the original's, relative
/// to the magnitude of the output it belongs to (its largest entry, at least 1). Not zero: the
/// emitter orders the terms of a sum and the factors of a product by their text, so other
/// names can mean another order of the same floating-point operations.
const TOLERANCE: f64 = 1e-12;

/// Every Rust keyword (strict, reserved, weak; 2024 edition) and `_`.
#[rustfmt::skip]
const KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "gen", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield", "macro_rules", "raw",
    "safe", "union", "_",
];

/// The generator's own names: function arguments and locals, module items, temporaries, the
/// names it gives sines and cosines (and the labels of its trig symbols), prelude names, crates.
#[rustfmt::skip]
const GENERATOR: &[&str] = &[
    "p", "q", "qd", "qa", "qd_a", "qdd_a", "tau", "guess", "modes", "target", "_p", "_q", "_qd",
    "_guess", "_modes", "jac", "unknowns", "residual", "residual_norm", "measure", "vel_map",
    "sqd", "qdd", "mass", "gravity", "tree_bias", "forces", "t0", "t1", "t2", "t10", "s_q1",
    "c_q1", "s_q12", "c_q13", "__s0", "__c0", "__s1", "__c1", "N", "NA", "NC", "NL", "NP", "NAME",
    "COORDINATES", "PARAMETERS", "JOINT_LIMITS", "TASK_POINTS", "DEFAULT_ASSEMBLY", "Params",
    "Model", "ModelError", "Branch", "ReducedDynamics", "mass_matrix", "coriolis_matrix",
    "gravity_vector", "kinetic_energy", "potential_energy", "closure", "closure_residual",
    "closure_jacobian", "closure_bias", "passive_coordinates", "passive_coordinates_in",
    "parallel_measures", "velocity_map", "full_velocity", "acceleration_bias", "reduced_dynamics",
    "inverse_dynamics", "forward_dynamics", "constraint_forces", "check", "values",
    "parameter_value", "position", "jacobian", "libm", "core", "std", "alloc", "model_kernel",
    "Ok", "Err", "Some", "None", "Result", "Option", "Default", "Clone", "Copy", "Debug",
    "PartialEq", "f64", "f32", "usize", "bool", "n", "na", "nc", "nl", "np", "name", "params",
    "model", "Point", "CHAINS",
];

/// Names the spec check refuses (expression functions and `pi`, the ground body).
const SPEC_RESERVED: &[&str] = &["pi", "sin", "cos", "sqrt", "abs", "ground"];

/// Ordinary names, and derived forms of names the shipped specs use.
#[rustfmt::skip]
const ORDINARY: &[&str] = &[
    "theta1", "theta2", "alpha", "beta", "gamma", "x", "y", "z", "l", "L", "m", "M", "a", "A",
    "q1", "Q1", "q2", "q1_dot", "q1_ddot", "x_dot", "tip", "TIP", "Tip", "foot", "Foot", "FOOT",
    "knee", "heel", "link1", "Link1", "loop_foot_x", "foot_target_x", "guess_q3", "ik_foot_0_x",
    "tip_position", "TipPoint", "FootPoint", "TIP_CHAINS", "foot_chains",
];

// ---------------------------------------------------------------------------------------------
// Renaming a linkage.

/// New names for a linkage's items, each list in the linkage's order.
#[derive(Debug, Clone, PartialEq)]
struct Renaming {
    /// One per joint ([`model_spec::Joint::coordinate`]).
    coordinates: Vec<String>,
    parameters: Vec<String>,
    bodies: Vec<String>,
    closures: Vec<String>,
    task_points: Vec<String>,
}

/// The item kinds a renaming covers, in the order of [`Renaming::slots`].
const KINDS: [NameKind; 5] = [
    NameKind::Coordinate,
    NameKind::Parameter,
    NameKind::Body,
    NameKind::Closure,
    NameKind::TaskPoint,
];

impl Renaming {
    fn identity(l: &Linkage) -> Renaming {
        Renaming {
            coordinates: l.joints.iter().map(|j| j.coordinate.clone()).collect(),
            parameters: l.parameters.iter().map(|p| p.name.clone()).collect(),
            bodies: l.bodies.iter().map(|b| b.name.clone()).collect(),
            closures: l.closures.iter().map(|c| c.name.clone()).collect(),
            task_points: l.task_points.iter().map(|t| t.name.clone()).collect(),
        }
    }

    fn slots(&self) -> [&Vec<String>; 5] {
        [
            &self.coordinates,
            &self.parameters,
            &self.bodies,
            &self.closures,
            &self.task_points,
        ]
    }

    fn slots_mut(&mut self) -> [&mut Vec<String>; 5] {
        [
            &mut self.coordinates,
            &mut self.parameters,
            &mut self.bodies,
            &mut self.closures,
            &mut self.task_points,
        ]
    }

    fn len(&self) -> usize {
        self.slots().iter().map(|s| s.len()).sum()
    }

    /// The renaming that takes `choices[i]` for slot `i` (kinds in [`KINDS`] order, items in
    /// linkage order), keeping the original name where a choice is `None`. Names stay unique
    /// where the spec requires it (per kind; coordinates and parameters together): a taken name
    /// gets a `_1`, `_2`, … suffix.
    fn from_choices(l: &Linkage, choices: &[Option<String>]) -> Renaming {
        let mut r = Renaming::identity(l);
        let mut it = choices.iter();
        let mut coordinate_or_parameter = BTreeSet::new();
        for (kind, names) in KINDS.iter().zip(r.slots_mut()) {
            let mut own = BTreeSet::new();
            for name in names.iter_mut() {
                let wanted = it.next().cloned().flatten().unwrap_or_else(|| name.clone());
                let used = match kind {
                    NameKind::Coordinate | NameKind::Parameter => &mut coordinate_or_parameter,
                    _ => &mut own,
                };
                let mut candidate = wanted.clone();
                let mut k = 1;
                while used.contains(&candidate) {
                    candidate = format!("{wanted}_{k}");
                    k += 1;
                }
                used.insert(candidate.clone());
                *name = candidate;
            }
        }
        r
    }

    /// `kind old → new` for every renamed item.
    fn describe(&self, l: &Linkage) -> String {
        let original = Renaming::identity(l);
        let mut out = Vec::new();
        for ((kind, old), new) in KINDS.iter().zip(original.slots()).zip(self.slots()) {
            for (o, n) in old.iter().zip(new.iter()) {
                if o != n {
                    out.push(format!("{kind:?} {o} -> {n}"));
                }
            }
        }
        if out.is_empty() {
            "(identity)".to_string()
        } else {
            out.join(", ")
        }
    }

    /// Reverts the item of `kind` now called `name` to its original name; false if none is.
    fn revert(&mut self, l: &Linkage, kind: NameKind, name: &str) -> bool {
        let original = Renaming::identity(l);
        let Some(k) = KINDS.iter().position(|x| *x == kind) else {
            return false;
        };
        let old = original.slots()[k].clone();
        let names = self.slots_mut().into_iter().nth(k).unwrap();
        match names.iter().position(|n| n == name) {
            Some(i) if names[i] != old[i] => {
                names[i] = old[i].clone();
                true
            }
            _ => false,
        }
    }
}

/// `e` with every parameter reference renamed through `map`.
fn rename_expr(e: &Expr, map: &BTreeMap<String, String>) -> Expr {
    let b = |x: &Expr| Box::new(rename_expr(x, map));
    match e {
        Expr::Num(v) => Expr::Num(*v),
        Expr::Pi => Expr::Pi,
        Expr::Param(n) => Expr::Param(map.get(n).cloned().unwrap_or_else(|| n.clone())),
        Expr::Neg(a) => Expr::Neg(b(a)),
        Expr::Add(x, y) => Expr::Add(b(x), b(y)),
        Expr::Sub(x, y) => Expr::Sub(b(x), b(y)),
        Expr::Mul(x, y) => Expr::Mul(b(x), b(y)),
        Expr::Div(x, y) => Expr::Div(b(x), b(y)),
        Expr::Pow(a, n) => Expr::Pow(b(a), *n),
        Expr::Call(f, a) => Expr::Call(*f, b(a)),
    }
}

/// The linkage with `r`'s names. Bodies are referred to by index everywhere (joints, closure
/// and task points, sensors), so renaming a body renames every reference to it.
fn apply(l: &Linkage, r: &Renaming) -> Linkage {
    let map: BTreeMap<String, String> = l
        .parameters
        .iter()
        .zip(&r.parameters)
        .map(|(p, n)| (p.name.clone(), n.clone()))
        .collect();
    let re = |e: &mut Expr| *e = rename_expr(e, &map);
    let mut out = l.clone();
    out.gravity.iter_mut().for_each(re);
    for (p, n) in out.parameters.iter_mut().zip(&r.parameters) {
        p.name = n.clone();
        if let ParamKind::Derived { expr } = &mut p.kind {
            re(expr);
        }
    }
    for (b, n) in out.bodies.iter_mut().zip(&r.bodies) {
        b.name = n.clone();
        re(&mut b.mass);
        b.com.iter_mut().for_each(re);
        match &mut b.inertia {
            Inertia::Planar(e) => re(e),
            Inertia::Full(es) => es.iter_mut().for_each(re),
        }
        for v in b.points.values_mut() {
            v.iter_mut().for_each(re);
        }
    }
    for (j, n) in out.joints.iter_mut().zip(&r.coordinates) {
        // A joint without a name of its own is called by its coordinate.
        if j.name == j.coordinate {
            j.name = n.clone();
        }
        j.coordinate = n.clone();
        j.origin.iter_mut().for_each(re);
        j.rotation.iter_mut().for_each(re);
    }
    for (c, n) in out.closures.iter_mut().zip(&r.closures) {
        c.name = n.clone();
        c.a.position.iter_mut().for_each(re);
        c.b.position.iter_mut().for_each(re);
    }
    for (t, n) in out.task_points.iter_mut().zip(&r.task_points) {
        t.name = n.clone();
        t.at.position.iter_mut().for_each(re);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The shipped specs and their pools.

struct Spec {
    stem: String,
    linkage: Linkage,
    /// Symbols of the original's derived model.
    symbols: usize,
    /// Keywords, the generator's names, reserved and ordinary names.
    global: Vec<String>,
    /// Case variants and derived forms of this spec's names.
    derived: Vec<String>,
}

fn is_identifier(s: &str) -> bool {
    let mut cs = s.chars();
    matches!(cs.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && cs.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Case variants of every name of `l` and the names the generator derives from them.
fn derived_forms(l: &Linkage) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    names.extend(l.joints.iter().map(|j| j.coordinate.clone()));
    names.extend(l.parameters.iter().map(|p| p.name.clone()));
    names.extend(l.bodies.iter().map(|b| b.name.clone()));
    names.extend(l.bodies.iter().flat_map(|b| b.points.keys().cloned()));
    names.extend(l.closures.iter().map(|c| c.name.clone()));
    names.extend(l.task_points.iter().map(|t| t.name.clone()));
    names.extend(l.sensors.iter().map(|s| s.name.clone()));
    let mut out = BTreeSet::new();
    for n in &names {
        let (lo, up, camel) = (n.to_lowercase(), n.to_uppercase(), camel_case(n));
        for form in [
            n.clone(),
            lo.clone(),
            up.clone(),
            camel.clone(),
            format!("{n}_dot"),
            format!("{n}_ddot"),
            format!("{lo}_dot"),
            format!("{up}_DOT"),
            format!("s_{lo}"),
            format!("c_{lo}"),
            format!("guess_{lo}"),
            format!("{n}_1"),
            format!("{lo}_position"),
            format!("{lo}_jacobian"),
            format!("{up}_CHAINS"),
            format!("{camel}Point"),
            format!("loop_{n}_x"),
            format!("loop_{n}_y"),
            format!("{n}_target_x"),
            format!("{n}_target_y"),
            format!("ik_{n}_0_x"),
            format!("ik_{n}_1_y"),
        ] {
            if is_identifier(&form) {
                out.insert(form);
            }
        }
    }
    out.into_iter().collect()
}

fn global_pool() -> Vec<String> {
    let all: BTreeSet<String> = [KEYWORDS, GENERATOR, SPEC_RESERVED, ORDINARY]
        .iter()
        .flat_map(|s| s.iter().map(|n| n.to_string()))
        .collect();
    all.into_iter().collect()
}

fn shipped() -> Vec<Spec> {
    let specs: Vec<Spec> = model_spec::shipped_specs()
        .iter()
        .map(|path| {
            let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
            let linkage = model_spec::load(path).unwrap_or_else(|e| panic!("{}", e.render()));
            let model = Model::derive(&linkage).unwrap_or_else(|e| panic!("{stem}: {e}"));
            generate(&model).unwrap_or_else(|e| panic!("{stem}: {e}"));
            Spec {
                stem,
                symbols: model.arena.symbols().count(),
                global: global_pool(),
                derived: derived_forms(&linkage),
                linkage,
            }
        })
        .collect();
    assert!(!specs.is_empty(), "no shipped spec found");
    specs
}

// ---------------------------------------------------------------------------------------------
// One renaming, judged.

/// What a renaming led to, when it led to something allowed.
enum Outcome {
    /// The spec check refused the renamed spec, located.
    Refused,
    /// The emitter refused a public-name clash, located; the clash's spec origins.
    Clash(Vec<(NameKind, String)>),
    /// A module.
    Generated { model: Box<Model>, code: String },
}

/// The renamed spec's file name, as diagnostics show it.
fn renamed_file(stem: &str) -> String {
    format!("renamed/{stem}.toml")
}

/// Every `file:line:col` in `text`.
fn locations(text: &str, file: &str) -> Vec<(usize, usize)> {
    let needle = format!("{file}:");
    let mut out = Vec::new();
    for (at, _) in text.match_indices(&needle) {
        let rest = &text[at + needle.len()..];
        let mut parts = rest.splitn(3, ':');
        let line = parts.next().and_then(|s| s.parse::<usize>().ok());
        let col = parts.next().map(|s| {
            s.chars()
                .take_while(|c| c.is_ascii_digit())
                .collect::<String>()
        });
        if let (Some(line), Some(col)) = (line, col.and_then(|c| c.parse::<usize>().ok())) {
            out.push((line, col));
        }
    }
    out
}

/// Runs `r` on `spec` through the whole pipeline. `Err` is a broken property, with a message
/// that names the renaming. `strict`: also a derived model whose number of symbols differs
/// from the original's (two spec names, or a spec name and a generator name, that became one
/// symbol); otherwise such a model goes on to be emitted, for its values to be compared.
fn judge(spec: &Spec, r: &Renaming, strict: bool) -> Result<Outcome, String> {
    let what = || {
        format!(
            "spec `{}`, renaming [{}]",
            spec.stem,
            r.describe(&spec.linkage)
        )
    };
    let file = renamed_file(&spec.stem);
    let mut renamed = apply(&spec.linkage, r);
    let text = model_spec::to_toml(&renamed);
    let lines: Vec<&str> = text.lines().collect();
    let linkage = match model_spec::parse_str(&text, &file) {
        Ok(l) => l,
        Err(d) => {
            let located = d.items.iter().any(|i| {
                i.file == file
                    && i.line >= 1
                    && i.col >= 1
                    && lines
                        .get(i.line - 1)
                        .is_some_and(|l| !l.trim_start().starts_with('#') && i.col <= l.len() + 1)
            });
            return if located {
                Ok(Outcome::Refused)
            } else {
                Err(format!(
                    "{}: refused by the spec check without a location:\n{}",
                    what(),
                    d.render()
                ))
            };
        }
    };
    renamed.source = file.clone();
    if linkage != renamed {
        return Err(format!(
            "{}: the renamed spec does not read back as the renamed linkage",
            what()
        ));
    }
    let model = Model::derive(&linkage).map_err(|e| format!("{}: derive failed: {e}", what()))?;
    let symbols = model.arena.symbols().count();
    if strict && symbols != spec.symbols {
        return Err(format!(
            "{}: the derived model has {symbols} symbols, the original {} (two names became one \
             symbol)",
            what(),
            spec.symbols
        ));
    }
    match generate(&model) {
        Ok(code) => Ok(Outcome::Generated {
            model: Box::new(model),
            code,
        }),
        Err(e @ EmitError::NameClash { .. }) => {
            let EmitError::NameClash { clash, .. } = &e else {
                unreachable!()
            };
            let message = explain(&e, &model);
            let fail = |why: &str| Err(format!("{}: {why}; the explanation:\n{message}", what()));
            let Origin::Spec { kind, name, .. } = &clash.second else {
                return fail("the clash is not attributed to a spec name");
            };
            if !message.contains(&clash.ident) {
                return fail("the explanation does not name the clashing identifier");
            }
            let found = locations(&message, &file);
            if found.is_empty() {
                return fail("the explanation has no `file:line:col`");
            }
            for (line, col) in found {
                let Some(src) = line.checked_sub(1).and_then(|i| lines.get(i)) else {
                    return fail(&format!("line {line} is not a line of the spec"));
                };
                let rest = src.get(col.saturating_sub(1)..).unwrap_or("");
                let quoted = format!("\"{name}\"");
                if col == 0 || !(rest.starts_with(name.as_str()) || rest.starts_with(&quoted)) {
                    return fail(&format!(
                        "{line}:{col} does not point at `{name}` (the line is `{src}`)"
                    ));
                }
            }
            let mut origins = vec![(*kind, name.clone())];
            if let Origin::Spec { kind, name, .. } = &clash.first {
                // The other declaration is shown too.
                let Some(span) = linkage.name_span(*kind, name) else {
                    return fail(&format!("no span for the first origin `{name}`"));
                };
                let line = text[..span.start].matches('\n').count();
                if !message.contains(lines[line].trim()) {
                    return fail(&format!(
                        "the first origin's line `{}` is not shown",
                        lines[line]
                    ));
                }
                origins.push((*kind, name.clone()));
            }
            Ok(Outcome::Clash(origins))
        }
        Err(other) => Err(format!("{}: emit failed: {other}", what())),
    }
}

// ---------------------------------------------------------------------------------------------
// The property.

fn choice(global: Vec<String>, derived: Vec<String>) -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        1 => Just(None),
        2 => prop::sample::select(global).prop_map(Some),
        2 => prop::sample::select(derived).prop_map(Some),
    ]
}

#[test]
fn renamings_generate_or_clash_located() {
    let specs = shipped();
    let mut summary = String::new();
    for spec in &specs {
        let slots = Renaming::identity(&spec.linkage).len();
        let strategy = prop::collection::vec(
            choice(spec.global.clone(), spec.derived.clone()),
            slots..=slots,
        );
        let mut runner = TestRunner::new(Config {
            cases: CASES_PER_SPEC,
            source_file: Some(file!()),
            failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
                "proptest-regressions",
            ))),
            ..Config::default()
        });
        let counts = std::cell::Cell::new([0usize; 3]);
        let started = std::time::Instant::now();
        let result = runner.run(&strategy, |choices| {
            let r = Renaming::from_choices(&spec.linkage, &choices);
            let outcome = judge(spec, &r, true).map_err(TestCaseError::fail)?;
            let mut c = counts.get();
            c[match outcome {
                Outcome::Generated { .. } => 0,
                Outcome::Clash(_) => 1,
                Outcome::Refused => 2,
            }] += 1;
            counts.set(c);
            Ok(())
        });
        if let Err(e) = result {
            panic!("{}: {e}", spec.stem);
        }
        let [generated, clashed, refused] = counts.get();
        assert!(
            generated + clashed + refused >= CASES_PER_SPEC as usize,
            "{}: fewer cases ran than asked",
            spec.stem
        );
        assert!(
            generated > 0,
            "{}: no renaming generated a module: the property says nothing",
            spec.stem
        );
        let _ = writeln!(
            summary,
            "{:<16} {} cases ({CASES_PER_SPEC} new, the rest persisted): {generated} generated, \
             {clashed} name clashes (located), {refused} refused by the check (located), \
             {:.1} s",
            spec.stem,
            generated + clashed + refused,
            started.elapsed().as_secs_f64()
        );
    }
    println!("{summary}");
}

// ---------------------------------------------------------------------------------------------
// Compilation and values.

/// xorshift64*, for deterministic draws.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// A random renaming of every slot (most from the pools), repaired until it generates: the
/// names a clash names are reverted. `None` when a draw is refused or reverts to the identity.
fn hostile(spec: &Spec, rng: &mut Rng) -> Result<Option<(Renaming, Outcome)>, String> {
    let slots = Renaming::identity(&spec.linkage).len();
    let choices: Vec<Option<String>> = (0..slots)
        .map(|_| match rng.below(10) {
            0 => None,
            1..=5 => Some(spec.global[rng.below(spec.global.len())].clone()),
            _ => Some(spec.derived[rng.below(spec.derived.len())].clone()),
        })
        .collect();
    let mut r = Renaming::from_choices(&spec.linkage, &choices);
    loop {
        match judge(spec, &r, false)? {
            Outcome::Refused => return Ok(None),
            Outcome::Clash(origins) => {
                let mut reverted = false;
                for (kind, name) in origins {
                    reverted |= r.revert(&spec.linkage, kind, &name);
                }
                if !reverted {
                    return Err(format!(
                        "spec `{}`: the clash of [{}] names no renamed item",
                        spec.stem,
                        r.describe(&spec.linkage)
                    ));
                }
            }
            g @ Outcome::Generated { .. } => {
                return Ok((r != Renaming::identity(&spec.linkage)).then_some((r, g)));
            }
        }
    }
}

/// Hand-made renamings from the derived forms, for what random draws rarely hit: a
/// coordinate named like another's velocity, acceleration, trig value or trig label, and
/// parameters named like velocities, trig labels, loop and target points.
fn crafted(spec: &Spec) -> Vec<(String, Renaming)> {
    let l = &spec.linkage;
    let id = Renaming::identity(l);
    let c0 = id.coordinates[0].clone();
    let lc0 = c0.to_lowercase();
    let mut out = Vec::new();

    let mut coords = vec![None];
    coords.extend(
        [
            format!("{c0}_dot"),
            format!("{c0}_ddot"),
            "__s0".to_string(),
            "__c1".to_string(),
            format!("s_{lc0}"),
            format!("guess_{lc0}"),
            "qd".to_string(),
        ]
        .into_iter()
        .map(Some),
    );
    coords.truncate(id.coordinates.len());
    out.push(("derived coordinates", coords));

    let mut forms: Vec<String> = vec![
        format!("{c0}_dot"),
        format!("{c0}_ddot"),
        "__s0".to_string(),
        "__c1".to_string(),
    ];
    for c in &l.closures {
        forms.push(format!("loop_{}_x", c.name));
        forms.push(format!("loop_{}_y", c.name));
    }
    for t in &l.task_points {
        forms.push(format!("{}_target_x", t.name));
        forms.push(format!("ik_{}_0_x", t.name));
    }
    forms.push(format!("s_{lc0}"));
    // Runtime and derived parameters first: they stay symbols in the code (fixed ones fold).
    let mut order: Vec<usize> = (0..l.parameters.len()).collect();
    order.sort_by_key(|&i| match l.parameters[i].kind {
        ParamKind::Runtime { .. } => 0,
        ParamKind::Derived { .. } => 1,
        ParamKind::Fixed { .. } => 2,
    });
    let mut params: Vec<Option<String>> = vec![None; l.parameters.len()];
    for (i, form) in order.into_iter().zip(forms) {
        params[i] = Some(form);
    }
    let mut choices: Vec<Option<String>> = vec![None; id.coordinates.len()];
    choices.extend(params);
    out.push(("derived parameters", choices));

    out.into_iter()
        .map(|(label, choices)| (label.to_string(), Renaming::from_choices(l, &choices)))
        .collect()
}

/// One module of the scratch crate.
struct Module {
    ident: String,
    code: String,
    /// Task points: type name, and the number of IK chains if the point has IK.
    tasks: Vec<(String, Option<usize>)>,
}

fn module(ident: String, model: &Model, code: String) -> Module {
    Module {
        ident,
        code,
        tasks: model
            .tasks
            .iter()
            .map(|t| {
                (
                    format!("{}Point", camel_case(&t.name)),
                    t.ik.as_ref().map(|c| c.len()),
                )
            })
            .collect(),
    }
}

/// A pair to compare: the spec, the renaming's index, the original and the renamed module.
struct Pair {
    stem: String,
    k: usize,
    original: usize,
    renamed: usize,
    planar: bool,
}

const HARNESS: &str = r#"
use model_kernel::{Branch, InverseKinematics, Linkage, ModelError, ReducedDynamics, TaskPoint};

const STATES: usize = @STATES@;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [-1, 1).
    fn sym(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn vec<const K: usize>(&mut self, scale: f64) -> [f64; K] {
        core::array::from_fn(|_| scale * self.sym())
    }
}

trait Flat {
    fn flat(&self, out: &mut Vec<f64>);
}
impl Flat for f64 {
    fn flat(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
}
impl Flat for usize {
    fn flat(&self, out: &mut Vec<f64>) {
        out.push(*self as f64);
    }
}
impl Flat for Branch {
    fn flat(&self, out: &mut Vec<f64>) {
        out.push(self.sign());
    }
}
impl<A: Flat, B: Flat> Flat for (A, B) {
    fn flat(&self, out: &mut Vec<f64>) {
        self.0.flat(out);
        self.1.flat(out);
    }
}
impl<T: Flat, const K: usize> Flat for [T; K] {
    fn flat(&self, out: &mut Vec<f64>) {
        self.iter().for_each(|x| x.flat(out));
    }
}
impl<const K: usize> Flat for ReducedDynamics<K> {
    fn flat(&self, out: &mut Vec<f64>) {
        self.mass.flat(out);
        self.bias.flat(out);
        self.gravity.flat(out);
    }
}
impl Flat for ModelError {
    fn flat(&self, out: &mut Vec<f64>) {
        #[allow(unreachable_patterns)]
        match *self {
            ModelError::Unreachable { measure } => (1.0, measure).flat(out),
            ModelError::Singular { measure } => (2.0, measure).flat(out),
            ModelError::NotConverged { residual } => (3.0, residual).flat(out),
            ModelError::NonFinite => (4.0, 0.0).flat(out),
            ModelError::ParameterOutOfRange { index, value } => (5.0 + index as f64, value).flat(out),
            ModelError::WrongAssembly { measure } => (6.0, measure).flat(out),
            _ => (f64::NAN, 0.0).flat(out),
        }
    }
}
impl<T: Flat> Flat for Option<T> {
    fn flat(&self, out: &mut Vec<f64>) {
        match self {
            Some(v) => {
                out.push(0.0);
                v.flat(out);
            }
            None => out.push(1e300),
        }
    }
}
impl<T: Flat, E: Flat> Flat for Result<T, E> {
    fn flat(&self, out: &mut Vec<f64>) {
        match self {
            Ok(v) => {
                out.push(0.0);
                v.flat(out);
            }
            Err(e) => {
                out.push(1e300);
                e.flat(out);
            }
        }
    }
}

#[derive(Default)]
struct Diff {
    abs: f64,
    /// Difference over the output's magnitude, at least 1.
    rel: f64,
    /// Difference over the output's magnitude.
    pure: f64,
    values: usize,
    differing: usize,
    worst: String,
}

impl Diff {
    fn add<T: Flat>(&mut self, what: &str, a: &T, b: &T) {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        a.flat(&mut x);
        b.flat(&mut y);
        if x.len() != y.len() {
            self.abs = f64::INFINITY;
            self.rel = f64::INFINITY;
            self.pure = f64::INFINITY;
            self.differing += 1;
            self.worst = format!("{what}: Ok/Err or shape differs");
            return;
        }
        // The scale of this output: its largest entry, and at least 1 (SI units), so that an
        // entry that is rounding noise around zero compares absolutely.
        let magnitude = x
            .iter()
            .chain(&y)
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for (u, v) in x.iter().zip(&y) {
            self.values += 1;
            if u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan()) || u == v {
                continue;
            }
            self.differing += 1;
            let d = (u - v).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            let r = d / magnitude.max(1.0);
            let pure = d / magnitude;
            if r > self.rel || self.worst.is_empty() {
                self.worst = format!("{what}: {u:e} vs {v:e}");
            }
            self.abs = self.abs.max(d);
            self.rel = self.rel.max(r);
            self.pure = self.pure.max(pure);
        }
    }
}

type Extra<const N: usize, const NA: usize> = dyn Fn(&mut Diff, &[f64; N], &[f64; N], &[f64; NA]);

fn compare<const N: usize, const NA: usize, const NC: usize, const NL: usize, A, B>(
    seed: u64,
    extra: &[&Extra<N, NA>],
) -> (Diff, usize)
where
    A: Linkage<N, NA, NC, NL>,
    B: Linkage<N, NA, NC, NL>,
{
    let (pa, pb) = (A::Params::default(), B::Params::default());
    let mut d = Diff::default();
    d.add("JOINT_LIMITS", &A::JOINT_LIMITS, &B::JOINT_LIMITS);
    d.add("DEFAULT_ASSEMBLY", &A::DEFAULT_ASSEMBLY, &B::DEFAULT_ASSEMBLY);
    d.add("PARAMETERS.len", &A::PARAMETERS.len(), &B::PARAMETERS.len());
    d.add("TASK_POINTS.len", &A::TASK_POINTS.len(), &B::TASK_POINTS.len());
    d.add("check", &A::check(&pa).map(|_| 0.0), &B::check(&pb).map(|_| 0.0));
    for i in 0..A::PARAMETERS.len() + 1 {
        d.add("parameter_value", &A::parameter_value(&pa, i), &B::parameter_value(&pb, i));
    }
    let flipped: [Branch; NL] = core::array::from_fn(|i| A::DEFAULT_ASSEMBLY[i].flipped());
    let mut rng = Rng(seed | 1);
    let mut states = 0;
    let mut attempts = 0;
    while states < STATES && attempts < 20 * STATES {
        attempts += 1;
        let mut guess = [0.0; N];
        for i in 0..N {
            let (lo, hi) = A::JOINT_LIMITS[i];
            let (mid, half) = if lo.is_finite() && hi.is_finite() {
                (0.5 * (lo + hi), 0.3 * (hi - lo))
            } else {
                (0.0, core::f64::consts::PI)
            };
            guess[i] = if i < NA || NC == 0 { mid + half * rng.sym() } else { mid };
        }
        let q = if NC > 0 {
            let qa: [f64; NA] = core::array::from_fn(|i| guess[i]);
            let a = A::passive_coordinates(&pa, &qa, &guess);
            d.add("passive_coordinates", &a, &B::passive_coordinates(&pb, &qa, &guess));
            d.add(
                "passive_coordinates_in (flipped)",
                &A::passive_coordinates_in(&pa, &qa, &guess, &flipped),
                &B::passive_coordinates_in(&pb, &qa, &guess, &flipped),
            );
            match a {
                Ok(q) => q,
                Err(_) => continue,
            }
        } else {
            guess
        };
        states += 1;
        let qd: [f64; N] = rng.vec(2.0);
        let qd_a: [f64; NA] = rng.vec(2.0);
        let qdd_a: [f64; NA] = rng.vec(5.0);
        let tau: [f64; NA] = rng.vec(3.0);
        d.add("mass_matrix", &A::mass_matrix(&pa, &q), &B::mass_matrix(&pb, &q));
        d.add("coriolis_matrix", &A::coriolis_matrix(&pa, &q, &qd), &B::coriolis_matrix(&pb, &q, &qd));
        d.add("gravity_vector", &A::gravity_vector(&pa, &q), &B::gravity_vector(&pb, &q));
        d.add("kinetic_energy", &A::kinetic_energy(&pa, &q, &qd), &B::kinetic_energy(&pb, &q, &qd));
        d.add("potential_energy", &A::potential_energy(&pa, &q), &B::potential_energy(&pb, &q));
        d.add("closure_residual", &A::closure_residual(&pa, &q), &B::closure_residual(&pb, &q));
        d.add("closure_jacobian", &A::closure_jacobian(&pa, &q), &B::closure_jacobian(&pb, &q));
        d.add("closure_bias", &A::closure_bias(&pa, &q, &qd), &B::closure_bias(&pb, &q, &qd));
        d.add("parallel_measures", &A::parallel_measures(&pa, &q), &B::parallel_measures(&pb, &q));
        d.add("velocity_map", &A::velocity_map(&pa, &q), &B::velocity_map(&pb, &q));
        d.add("full_velocity", &A::full_velocity(&pa, &q, &qd_a), &B::full_velocity(&pb, &q, &qd_a));
        d.add(
            "acceleration_bias",
            &A::acceleration_bias(&pa, &q, &qd_a),
            &B::acceleration_bias(&pb, &q, &qd_a),
        );
        d.add(
            "reduced_dynamics",
            &A::reduced_dynamics(&pa, &q, &qd_a),
            &B::reduced_dynamics(&pb, &q, &qd_a),
        );
        d.add(
            "inverse_dynamics",
            &A::inverse_dynamics(&pa, &q, &qd_a, &qdd_a),
            &B::inverse_dynamics(&pb, &q, &qd_a, &qdd_a),
        );
        d.add(
            "forward_dynamics",
            &A::forward_dynamics(&pa, &q, &qd_a, &tau),
            &B::forward_dynamics(&pb, &q, &qd_a, &tau),
        );
        d.add(
            "constraint_forces",
            &A::constraint_forces(&pa, &q, &qd_a, &qdd_a),
            &B::constraint_forces(&pb, &q, &qd_a, &qdd_a),
        );
        for f in extra {
            f(&mut d, &q, &qd, &qd_a);
        }
    }
    (d, states)
}

fn task<const N: usize, const NA: usize, const D: usize, A, B>(
    d: &mut Diff,
    q: &[f64; N],
    qd: &[f64; N],
    qd_a: &[f64; NA],
) where
    A: TaskPoint<N, NA, D>,
    B: TaskPoint<N, NA, D>,
    A::Params: Default,
    B::Params: Default,
{
    let (pa, pb) = (A::Params::default(), B::Params::default());
    d.add("task position", &A::position(&pa, q), &B::position(&pb, q));
    d.add("task jacobian_tree", &A::jacobian_tree(&pa, q), &B::jacobian_tree(&pb, q));
    d.add("task bias_tree", &A::bias_tree(&pa, q, qd), &B::bias_tree(&pb, q, qd));
    d.add("task jacobian", &A::jacobian(&pa, q), &B::jacobian(&pb, q));
    d.add("task jdot_qd", &A::jdot_qd(&pa, q, qd_a), &B::jdot_qd(&pb, q, qd_a));
}

fn ik<const N: usize, const NA: usize, const K: usize, A, B>(d: &mut Diff, q: &[f64; N])
where
    A: InverseKinematics<N, NA, K>,
    B: InverseKinematics<N, NA, K>,
    A::Params: Default,
    B::Params: Default,
{
    let (pa, pb) = (A::Params::default(), B::Params::default());
    let target = A::position(&pa, q);
    d.add("DEFAULT_WORKING_MODES", &A::DEFAULT_WORKING_MODES, &B::DEFAULT_WORKING_MODES);
    d.add(
        "inverse_kinematics",
        &A::inverse_kinematics(&pa, &target, &A::DEFAULT_WORKING_MODES),
        &B::inverse_kinematics(&pb, &target, &A::DEFAULT_WORKING_MODES),
    );
    d.add("serial_measures", &A::serial_measures(&pa, q), &B::serial_measures(&pb, q));
}

fn report(spec: &str, k: usize, (d, states): (Diff, usize)) {
    println!(
        "pair {spec} {k} max_abs_diff {:e} max_rel_diff {:e} max_output_rel_diff {:e} states {states} values {} differing {} worst {}",
        d.abs,
        d.rel,
        d.pure,
        d.values,
        d.differing,
        if d.worst.is_empty() { "-" } else { d.worst.as_str() }
    );
}
"#;

/// The scratch crate's `main.rs`: the harness, one `mod` per module, one comparison per pair.
fn main_rs(modules: &[Module], pairs: &[Pair]) -> String {
    let mut out = String::from(
        "// Written by model-gen/tests/renaming.rs: renamed modules against their originals.\n\
         #![allow(dead_code, unused_imports, unused_variables, unused_mut, non_snake_case, \
         non_upper_case_globals, clippy::all)]\n",
    );
    for m in modules {
        let _ = writeln!(out, "#[path = \"{0}.rs\"]\nmod {0};", m.ident);
    }
    out.push_str(&HARNESS.replace("@STATES@", &STATES.to_string()));
    out.push_str("\nfn main() {\n");
    for (i, p) in pairs.iter().enumerate() {
        let (a, b) = (&modules[p.original], &modules[p.renamed]);
        let (ma, mb) = (&a.ident, &b.ident);
        let sizes = format!("{{ {ma}::N }}, {{ {ma}::NA }}");
        let mut extra = Vec::new();
        for ((ta, ka), (tb, _)) in a.tasks.iter().zip(&b.tasks) {
            let dim = if p.planar { 2 } else { 3 };
            extra.push(format!(
                "&|d, q, qd, qd_a| task::<{sizes}, {dim}, {ma}::{ta}, {mb}::{tb}>(d, q, qd, qd_a)"
            ));
            if let Some(k) = ka {
                extra.push(format!(
                    "&|d, q, _, _| ik::<{sizes}, {k}, {ma}::{ta}, {mb}::{tb}>(d, q)"
                ));
            }
        }
        let _ = writeln!(
            out,
            "    report({:?}, {}, compare::<{sizes}, {{ {ma}::NC }}, {{ {ma}::NL }}, {ma}::Model, \
             {mb}::Model>({}, &[{}]));",
            p.stem,
            p.k,
            0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1),
            extra.join(", ")
        );
    }
    out.push_str("}\n");
    out
}

#[test]
fn renamed_modules_compile_and_agree() {
    let specs = shipped();
    let mut modules: Vec<Module> = Vec::new();
    let mut pairs: Vec<Pair> = Vec::new();
    let mut manifest = String::new();
    let mut skipped = String::new();
    for spec in &specs {
        let original = modules.len();
        let identity = Renaming::identity(&spec.linkage);
        let Outcome::Generated { model, code } = judge(spec, &identity, true).unwrap() else {
            panic!("{}: the identity renaming does not generate", spec.stem);
        };
        modules.push(module(format!("m_{}_original", spec.stem), &model, code));
        let mut chosen: Vec<(String, Renaming, Outcome)> = Vec::new();
        let mut rng = Rng::new(fnv(&spec.stem) ^ 0x5EED);
        let mut draws = 0;
        while chosen.len() < RANDOM_PER_SPEC {
            draws += 1;
            assert!(
                draws <= 200,
                "{}: fewer than {RANDOM_PER_SPEC} hostile renamings generate in 200 draws",
                spec.stem
            );
            if let Some((r, g)) = hostile(spec, &mut rng).unwrap_or_else(|e| panic!("{e}"))
                && !chosen.iter().any(|(_, c, _)| *c == r)
            {
                chosen.push(("random".to_string(), r, g));
            }
        }
        for (label, r) in crafted(spec) {
            match judge(spec, &r, false).unwrap_or_else(|e| panic!("{e}")) {
                g @ Outcome::Generated { .. } => chosen.push((label, r, g)),
                Outcome::Clash(_) | Outcome::Refused => {
                    let _ = writeln!(
                        skipped,
                        "{} {label}: refused (located) [{}]",
                        spec.stem,
                        r.describe(&spec.linkage)
                    );
                }
            }
        }
        for (k, (label, r, g)) in chosen.into_iter().enumerate() {
            let Outcome::Generated { model, code } = g else {
                unreachable!()
            };
            let ident = format!("m_{}_{k}", spec.stem);
            let symbols = model.arena.symbols().count();
            let conflated = if symbols == spec.symbols {
                String::new()
            } else {
                format!(" [{symbols} symbols, the original {}]", spec.symbols)
            };
            let _ = writeln!(
                manifest,
                "{ident}: {} {k} ({label}){conflated}: {}",
                spec.stem,
                r.describe(&spec.linkage)
            );
            pairs.push(Pair {
                stem: spec.stem.clone(),
                k,
                original,
                renamed: modules.len(),
                planar: spec.linkage.kind == Kind::Planar,
            });
            modules.push(module(ident, &model, code));
        }
    }

    // The scratch crate.
    let scratch = ScratchCrate::new("renaming-scratch");
    for m in &modules {
        scratch.write(&format!("src/{}.rs", m.ident), &m.code);
    }
    scratch.write("src/main.rs", &main_rs(&modules, &pairs));
    scratch.write("renamings.txt", &manifest);

    let output = scratch.run();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if !output.status.success() {
        // Name the renamings of the modules the errors are in.
        let named: Vec<&str> = manifest
            .lines()
            .filter(|l| {
                let ident = l.split(':').next().unwrap_or("");
                stderr.contains(&format!("src/{ident}.rs"))
            })
            .collect();
        panic!(
            "the scratch crate at {} does not build or run ({}):\n{stderr}\n{stdout}\n\
             renamings of the modules named above:\n{}",
            scratch.root().display(),
            output.status,
            named.join("\n")
        );
    }

    let mut seen = 0;
    let mut bad = Vec::new();
    let mut worst = 0.0f64;
    let mut identical = 0;
    for line in stdout.lines().filter(|l| l.starts_with("pair ")) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let field = |name: &str| -> &str {
            let i = words.iter().position(|w| *w == name).unwrap();
            words[i + 1]
        };
        let rel: f64 = field("max_rel_diff").parse().unwrap();
        let states: usize = field("states").parse().unwrap();
        let differing: usize = field("differing").parse().unwrap();
        let (stem, k) = (words[1], words[2]);
        let described = manifest
            .lines()
            .find(|l| l.starts_with(&format!("m_{stem}_{k}:")))
            .unwrap_or(line);
        // NaN (a comparison that failed to run) is bad too.
        if rel.is_nan() || rel > TOLERANCE || states != STATES {
            bad.push(format!("{line}\n    {described}"));
        }
        if differing == 0 {
            identical += 1;
        }
        worst = worst.max(rel);
        seen += 1;
    }
    println!("{manifest}{skipped}{stdout}");
    println!(
        "{seen} pairs compared, {identical} bit-identical, worst relative difference {worst:e}"
    );
    assert_eq!(seen, pairs.len(), "pairs compared:\n{stdout}");
    assert!(
        bad.is_empty(),
        "renamed modules that differ from their originals (or were not compared at {STATES} \
         states):\n{}",
        bad.join("\n")
    );
}

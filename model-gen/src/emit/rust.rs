//! Emits one self-contained, `no_std`-compatible Rust module per spec: fixed parameters folded
//! as constants, runtime parameters in a `Params` struct, functions over fixed-size arrays with
//! math through `libm`, SSA `let`s from CSE, one sin/cos per angle (sums of angles by the
//! addition formulas), no allocation and no panicking path (errors are `ModelError` values).
//! The text is assembled, parsed with `syn` and printed with `prettyplease` in-process, so the
//! output is deterministic and independent of any installed rustfmt.

use crate::mechanics::{Dyad, DyadShape, LoopSolve, Model};
use crate::sym::{Arena, ExprId, Naming, Node, OpCounts, Style, SymbolId, SymbolKind};
use model_spec::{AssemblyMode, Kind, ParamKind};
use std::collections::{BTreeSet, HashMap, HashSet};
use std::fmt::Write as _;

use super::prelude;

/// Newton iterations of a loop solve that has no closed form.
pub const NEWTON_ITERATIONS: usize = 30;

#[derive(Debug, thiserror::Error)]
pub enum EmitError {
    #[error("spec `{spec}`: parameter `{name}` has a non-finite value")]
    NonFinite { spec: String, name: String },
    #[error(
        "spec `{spec}`: the generated code does not parse ({message}); this is a generator bug"
    )]
    Syntax { spec: String, message: String },
}

/// Generates the module for `model`.
pub fn generate(model: &Model) -> Result<String, EmitError> {
    let mut e = Emitter::new(model)?;
    let text = e.module();
    if let Ok(dir) = std::env::var("MODEL_GEN_DUMP_RAW") {
        // Debugging aid: the text before formatting.
        let _ = std::fs::write(format!("{dir}/{}.raw.rs", model.linkage.name), &text);
    }
    let file = syn::parse_file(&text).map_err(|err| EmitError::Syntax {
        spec: model.linkage.name.clone(),
        message: err.to_string(),
    })?;
    let mut out = prettyplease::unparse(&file);
    // The @generated line must be the first line, before any attributes prettyplease reorders.
    out.insert_str(0, &e.header());
    Ok(out)
}

/// Op counts of each emitted function, for benchmarks and the report.
pub fn op_counts(model: &Model) -> Result<Vec<(String, OpCounts)>, EmitError> {
    let mut e = Emitter::new(model)?;
    let _ = e.module();
    Ok(e.counts)
}

const KEYWORDS: [&str; 38] = [
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn",
];

fn ident(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    if KEYWORDS.contains(&s.as_str()) {
        s.push('_');
    }
    s
}

/// One function's straight-line code.
struct Block {
    lines: String,
    outputs: Vec<String>,
}

struct Emitter<'m> {
    model: &'m Model,
    arena: Arena,
    /// Rust text of each symbol.
    names: HashMap<SymbolId, String>,
    /// sin/cos symbols of each base angle symbol.
    trig: HashMap<SymbolId, (SymbolId, SymbolId)>,
    lowered: HashMap<ExprId, ExprId>,
    sum_trig: HashMap<Vec<(i64, SymbolId)>, (ExprId, ExprId)>,
    /// Derived runtime parameters: symbol → definition, in dependency order.
    derived_runtime: Vec<(SymbolId, ExprId)>,
    fixed_values: HashMap<String, f64>,
    /// Fixed parameters by symbol: folded into the arithmetic as numbers.
    fixed_syms: HashMap<SymbolId, f64>,
    counts: Vec<(String, OpCounts)>,
    temp_counter: usize,
}

impl<'m> Emitter<'m> {
    fn new(model: &'m Model) -> Result<Emitter<'m>, EmitError> {
        let mut arena = model.arena.clone();
        let linkage = &model.linkage;
        let defaults = linkage
            .parameter_values(&Default::default())
            .unwrap_or_default();
        let mut names = HashMap::new();
        let mut used: HashSet<String> = HashSet::new();
        let mut fixed_values = HashMap::new();
        let mut derived_runtime = Vec::new();
        for c in &model.coordinates {
            let base = ident(&c.name.to_lowercase());
            for (sym, suffix) in [(c.q, ""), (c.qd, "_dot"), (c.qdd, "_ddot")] {
                let n = format!("{base}{suffix}");
                used.insert(n.clone());
                names.insert(sym, n);
            }
        }
        for p in &model.parameters {
            let text = if p.runtime {
                match p.kind {
                    ParamKind::Derived { .. } => {
                        let mut n = ident(&p.name.to_lowercase());
                        while used.contains(&n) {
                            n.push_str("_p");
                        }
                        if let Some(def) = p.definition {
                            derived_runtime.push((p.sym, def));
                        }
                        n
                    }
                    _ => format!("p.{}", ident(&p.name)),
                }
            } else {
                let v = defaults.get(&p.name).copied().unwrap_or(f64::NAN);
                if !v.is_finite() {
                    return Err(EmitError::NonFinite {
                        spec: linkage.name.clone(),
                        name: p.name.clone(),
                    });
                }
                fixed_values.insert(p.name.clone(), v);
                let mut n = ident(&p.name.to_uppercase());
                while used.contains(&n) {
                    n = format!("P_{n}");
                }
                n
            };
            used.insert(text.clone());
            names.insert(p.sym, text);
        }
        let others: Vec<(SymbolId, String)> = arena
            .symbols()
            .filter(|(s, sym)| !names.contains_key(s) && sym.kind == SymbolKind::Other)
            .map(|(s, sym)| (s, ident(&sym.name.to_lowercase())))
            .collect();
        names.extend(others);
        let fixed_syms = model
            .parameters
            .iter()
            .filter(|p| !p.runtime)
            .filter_map(|p| fixed_values.get(&p.name).map(|v| (p.sym, *v)))
            .collect();
        let _ = &mut arena;
        Ok(Emitter {
            fixed_syms,
            model,
            arena,
            names,
            trig: HashMap::new(),
            lowered: HashMap::new(),
            sum_trig: HashMap::new(),
            derived_runtime,
            fixed_values,
            counts: Vec::new(),
            temp_counter: 0,
        })
    }

    fn header(&self) -> String {
        format!(
            "// @generated by model-gen {} from {}. Do not edit: regenerate with `cargo run -p model-gen -- generate {}`.\n",
            env!("CARGO_PKG_VERSION"),
            self.model.linkage.source,
            self.model.linkage.source
        )
    }

    // ----- trig lowering ------------------------------------------------------------------

    /// The sin and cos symbols of a base angle (a coordinate or parameter symbol).
    fn trig_symbols(&mut self, s: SymbolId) -> (SymbolId, SymbolId) {
        if let Some(p) = self.trig.get(&s) {
            return *p;
        }
        let base = self.names[&s].replace("p.", "").to_lowercase();
        let ss = self
            .arena
            .declare(&format!("__s_{base}"), SymbolKind::Other);
        let cs = self
            .arena
            .declare(&format!("__c_{base}"), SymbolKind::Other);
        self.names.insert(ss, format!("s_{base}"));
        self.names.insert(cs, format!("c_{base}"));
        self.trig.insert(s, (ss, cs));
        (ss, cs)
    }

    /// A trig argument as Σ k_i s_i + c with integer k over coordinate/parameter symbols.
    fn linear_form(&self, arg: ExprId) -> Option<(Vec<(i64, SymbolId)>, f64)> {
        let a = &self.arena;
        let term = |t: ExprId| -> Option<(i64, SymbolId)> {
            match a.node(t) {
                Node::Sym(s) => Some((1, *s)),
                Node::Mul(fs) if fs.len() == 2 => {
                    let k = a.as_number(fs[0])?.to_f64();
                    let s = a.as_symbol(fs[1])?;
                    (k.fract() == 0.0 && k.abs() < 64.0).then_some((k as i64, s))
                }
                _ => None,
            }
        };
        let ok = |s: SymbolId| {
            matches!(
                a.symbol(s).kind,
                SymbolKind::Coordinate(_) | SymbolKind::Parameter
            )
        };
        let (mut terms, mut c) = (Vec::new(), 0.0);
        match a.node(arg) {
            Node::Add(ts) => {
                for t in ts.iter() {
                    if let Some(n) = a.as_number(*t) {
                        c += n.to_f64();
                    } else {
                        terms.push(term(*t)?);
                    }
                }
            }
            _ => terms.push(term(arg)?),
        }
        terms.iter().all(|(_, s)| ok(*s)).then_some((terms, c))
    }

    /// (sin, cos) of Σ k_i s_i, by the addition formulas from one sin/cos per symbol.
    fn sum_sin_cos(&mut self, terms: &[(i64, SymbolId)]) -> (ExprId, ExprId) {
        if let Some(p) = self.sum_trig.get(terms) {
            return *p;
        }
        let out = match terms {
            [] => (self.arena.zero(), self.arena.one()),
            [(1, s)] => {
                let (ss, cs) = self.trig_symbols(*s);
                (self.arena.sym(ss), self.arena.sym(cs))
            }
            [(k, s)] if *k < 0 => {
                let (sn, cn) = self.sum_sin_cos(&[(-k, *s)]);
                (self.arena.neg(sn), cn)
            }
            [(k, s)] => {
                let (s1, c1) = self.sum_sin_cos(&[(1, *s)]);
                let (sk, ck) = self.sum_sin_cos(&[(k - 1, *s)]);
                self.combine(s1, c1, sk, ck)
            }
            [first, rest @ ..] => {
                let (sa, ca) = self.sum_sin_cos(&[*first]);
                let (sb, cb) = self.sum_sin_cos(rest);
                self.combine(sa, ca, sb, cb)
            }
        };
        self.sum_trig.insert(terms.to_vec(), out);
        out
    }

    fn combine(&mut self, sa: ExprId, ca: ExprId, sb: ExprId, cb: ExprId) -> (ExprId, ExprId) {
        let a = &mut self.arena;
        let p1 = a.mul2(sa, cb);
        let p2 = a.mul2(ca, sb);
        let sin = a.add2(p1, p2);
        let p3 = a.mul2(ca, cb);
        let p4 = a.mul2(sa, sb);
        let cos = a.sub(p3, p4);
        (sin, cos)
    }

    /// Rewrites trig of linear angle sums into products of per-angle sin/cos symbols.
    fn lower(&mut self, e: ExprId) -> ExprId {
        if let Some(x) = self.lowered.get(&e) {
            return *x;
        }
        for n in self.arena.reachable(&[e]) {
            if self.lowered.contains_key(&n) {
                continue;
            }
            let node = self.arena.node(n).clone();
            let x = match node {
                Node::Sin(arg) | Node::Cos(arg) if self.linear_form(arg).is_some() => {
                    let (terms, c) = self.linear_form(arg).unwrap_or_default();
                    let (s, co) = self.sum_sin_cos(&terms);
                    let is_sin = matches!(node, Node::Sin(_));
                    if c == 0.0 {
                        if is_sin { s } else { co }
                    } else {
                        // sin(L + c) = sin L cos c + cos L sin c; cos(L + c) = cos L cos c − sin L sin c.
                        let (sc, cc) = (self.arena.float(c.sin()), self.arena.float(c.cos()));
                        let a = &mut self.arena;
                        if is_sin {
                            let x1 = a.mul2(s, cc);
                            let x2 = a.mul2(co, sc);
                            a.add2(x1, x2)
                        } else {
                            let x1 = a.mul2(co, cc);
                            let x2 = a.mul2(s, sc);
                            a.sub(x1, x2)
                        }
                    }
                }
                // Fixed parameters fold into the arithmetic, so products of them are one constant.
                Node::Sym(s) if self.fixed_syms.contains_key(&s) => {
                    self.arena.float(self.fixed_syms[&s])
                }
                _ => {
                    let kids: Vec<ExprId> =
                        node.children().iter().map(|c| self.lowered[c]).collect();
                    if kids.is_empty() {
                        n
                    } else {
                        self.arena.rebuild(n, &kids)
                    }
                }
            };
            self.lowered.insert(n, x);
        }
        self.lowered[&e]
    }

    // ----- straight-line code --------------------------------------------------------------

    fn text(&self, e: ExprId, temps: &HashMap<ExprId, String>) -> String {
        let symbol = |s: SymbolId| self.names.get(&s).cloned();
        let node = |n: ExprId| temps.get(&n).cloned();
        let naming = Naming {
            symbol: &symbol,
            node: &node,
        };
        self.arena.print(e, Style::Rust, &naming)
    }

    /// Straight-line code computing `outputs`: sin/cos of the angles it needs (once per
    /// function: `have` records what earlier blocks computed), derived parameters, SSA temps.
    fn block(&mut self, outputs: &[ExprId], have: &mut BTreeSet<String>, name: &str) -> Block {
        let lowered: Vec<ExprId> = outputs.iter().map(|o| self.lower(*o)).collect();
        let mut lines = String::new();
        let mut counts = OpCounts::default();
        let free = self.arena.free_symbols(&lowered);
        // Derived runtime parameters used (with their own dependencies), in spec order.
        let mut need: HashSet<SymbolId> = free.iter().copied().collect();
        for (s, def) in self.derived_runtime.clone().iter().rev() {
            if need.contains(s) {
                need.extend(self.arena.free_symbols(&[*def]));
            }
        }
        for (s, def) in self.derived_runtime.clone() {
            let n = self.names[&s].clone();
            if need.contains(&s) && have.insert(n.clone()) {
                let t = self.text(def, &HashMap::new());
                let _ = writeln!(lines, "let {n} = {t};");
            }
        }
        let mut trig_pairs: Vec<(SymbolId, (SymbolId, SymbolId))> =
            self.trig.iter().map(|(k, v)| (*k, *v)).collect();
        trig_pairs.sort();
        let mut trig_lines: Vec<(String, String)> = Vec::new();
        for (base, (ss, cs)) in trig_pairs {
            let b = self.names[&base].clone();
            for (sym, f) in [(ss, "sin"), (cs, "cos")] {
                if free.contains(&sym) {
                    let n = self.names[&sym].clone();
                    trig_lines.push((n.clone(), format!("let {n} = libm::{f}({b});")));
                }
            }
        }
        trig_lines.sort();
        for (key, line) in trig_lines {
            if have.insert(key) {
                counts.trig += 1;
                let _ = writeln!(lines, "{line}");
            }
        }
        let ssa = self.arena.cse(&lowered);
        counts = counts.plus(ssa.counts);
        let mut temps: HashMap<ExprId, String> = HashMap::new();
        for t in &ssa.temps {
            let n = format!("t{}", self.temp_counter);
            self.temp_counter += 1;
            let body = self.text(*t, &temps);
            let _ = writeln!(lines, "let {n} = {body};");
            temps.insert(*t, n);
        }
        let outputs = lowered
            .iter()
            .map(|o| match temps.get(o) {
                Some(n) => n.clone(),
                None => self.text(*o, &temps),
            })
            .collect();
        self.add_counts(name, counts);
        Block { lines, outputs }
    }

    fn add_counts(&mut self, name: &str, c: OpCounts) {
        match self.counts.iter_mut().find(|(n, _)| n == name) {
            Some((_, x)) => *x = x.plus(c),
            None => self.counts.push((name.to_string(), c)),
        }
    }

    fn counts_of(&self, name: &str) -> OpCounts {
        self.counts
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| *c)
            .unwrap_or_default()
    }

    /// `let [q1, _, q3] = *q;` binding only what the code uses.
    fn bind(&self, array: &str, syms: &[SymbolId], body: &str) -> String {
        let names: Vec<String> = syms
            .iter()
            .map(|s| {
                let n = &self.names[s];
                if body.contains(n.as_str()) && uses_ident(body, n) {
                    n.clone()
                } else {
                    "_".to_string()
                }
            })
            .collect();
        if names.iter().all(|n| n == "_") {
            format!("let _ = {array};\n")
        } else {
            format!("let [{}] = *{array};\n", names.join(", "))
        }
    }

    fn q_syms(&self) -> Vec<SymbolId> {
        self.model.coordinates.iter().map(|c| c.q).collect()
    }

    fn qd_syms(&self) -> Vec<SymbolId> {
        self.model.coordinates.iter().map(|c| c.qd).collect()
    }

    /// A pure function of (p, q[, qd]) returning a scalar, vector or matrix of expressions.
    fn symbolic_fn(
        &mut self,
        name: &str,
        doc: &str,
        with_qd: bool,
        rows: &[Vec<ExprId>],
        shape: Shape,
    ) -> String {
        let flat: Vec<ExprId> = rows.iter().flatten().copied().collect();
        let mut have = BTreeSet::new();
        let b = self.block(&flat, &mut have, name);
        let mut it = b.outputs.into_iter();
        let value = match shape {
            Shape::Scalar => it.next().unwrap_or_else(|| "0.0".into()),
            Shape::Vector => format!("[{}]", it.collect::<Vec<_>>().join(", ")),
            Shape::Matrix(_) => {
                let rows_txt: Vec<String> = rows
                    .iter()
                    .map(|r| {
                        let row: Vec<String> = (0..r.len()).filter_map(|_| it.next()).collect();
                        format!("[{}]", row.join(", "))
                    })
                    .collect();
                format!("[{}]", rows_txt.join(", "))
            }
        };
        let body = format!("{}{value}", b.lines);
        let ret = match shape {
            Shape::Scalar => "f64".to_string(),
            Shape::Vector => format!("[f64; {}]", rows.iter().map(|r| r.len()).sum::<usize>()),
            Shape::Matrix(cols) => format!("[[f64; {cols}]; {}]", rows.len()),
        };
        let qd_arg = if with_qd { ", qd: &[f64; N]" } else { "" };
        let mut binds = self.bind("q", &self.q_syms(), &body);
        if with_qd {
            binds.push_str(&self.bind("qd", &self.qd_syms(), &body));
        }
        let c = self.counts_of(name);
        format!(
            "{doc}\n///\n/// Cost: {c}.\npub fn {name}(p: &Params, q: &[f64; N]{qd_arg}) -> {ret} {{\nlet _ = p;\n{binds}{body}\n}}\n",
            doc = doc_lines(doc),
        )
    }

    // ----- the module ----------------------------------------------------------------------

    fn module(&mut self) -> String {
        let model = self.model;
        let l = &model.linkage;
        let (n, na, nc) = (model.n(), model.na(), model.nc());
        let mut out = String::new();
        let _ = writeln!(
            out,
            "// Kinematics and dynamics of `{}`: {}\n//\n// Coordinates (actuated first): {}. See `docs/generated-api.md` for the conventions.\n",
            l.name,
            l.description.replace('\n', " "),
            model
                .coordinates
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(out, "pub const NAME: &str = {:?};", l.name);
        let _ = writeln!(out, "/// Tree coordinates.\npub const N: usize = {n};");
        let _ = writeln!(
            out,
            "/// Actuated coordinates (the mobility).\npub const NA: usize = {na};"
        );
        let _ = writeln!(
            out,
            "/// Passive coordinates.\npub const NP: usize = {};",
            n - na
        );
        let _ = writeln!(out, "/// Closure equations.\npub const NC: usize = {nc};");
        let _ = writeln!(
            out,
            "/// Loop solve steps.\npub const NL: usize = {};",
            model.loops.len()
        );
        let coords: Vec<String> = model
            .coordinates
            .iter()
            .map(|c| format!("{:?}", c.name))
            .collect();
        let _ = writeln!(
            out,
            "/// Coordinate names, in model order.\npub const COORDINATES: [&str; N] = [{}];",
            coords.join(", ")
        );
        self.params_section(&mut out);
        out.push_str(prelude::TYPES);
        // Default assembly modes of the loop solve steps.
        let modes: Vec<&str> = model
            .loops
            .iter()
            .map(|s| match s {
                LoopSolve::Dyad { mode, .. } => branch(*mode),
                // A single-closure Newton step has the closure's mode (checked once it converges);
                // a coupled group is not checked and reads Positive.
                LoopSolve::Newton { closures, .. } if closures.len() == 1 => {
                    branch(model.linkage.closures[closures[0]].assembly_mode)
                }
                LoopSolve::Newton { .. } => "Branch::Positive",
            })
            .collect();
        let _ = writeln!(
            out,
            "/// Default assembly mode of each loop solve step (the spec's `assembly_mode`).\npub const DEFAULT_ASSEMBLY: [Branch; NL] = [{}];",
            modes.join(", ")
        );
        let dynamics = model.dynamics.clone();
        let closures = model.closures.clone();
        // (name, doc, takes q̇, rows, shape) of every function emitted straight from the model.
        let symbolic: [SymbolicFn; 8] = [
            (
                "mass_matrix",
                "Mass matrix M(q) in tree coordinates (symmetric positive definite).",
                false,
                dynamics.mass_matrix,
                Shape::Matrix(n),
            ),
            (
                "coriolis_matrix",
                "Coriolis matrix C(q, q̇) from the Christoffel symbols of M, so that Ṁ − 2C is skew-symmetric.",
                true,
                dynamics.coriolis,
                Shape::Matrix(n),
            ),
            (
                "gravity_vector",
                "Gravity vector G(q) = ∂V/∂q in tree coordinates.",
                false,
                vec![dynamics.gravity],
                Shape::Vector,
            ),
            (
                "kinetic_energy",
                "Kinetic energy K = ½ q̇ᵀ M(q) q̇ (J).",
                true,
                vec![vec![dynamics.kinetic_energy]],
                Shape::Scalar,
            ),
            (
                "potential_energy",
                "Potential energy V = −Σ m g·p_c (J).",
                false,
                vec![vec![dynamics.potential_energy]],
                Shape::Scalar,
            ),
            (
                "closure_residual",
                "Loop-closure residual Φ(q) = p_a − p_b of each cut joint, stacked (m).",
                false,
                vec![closures.residual],
                Shape::Vector,
            ),
            (
                "closure_jacobian",
                "Constraint Jacobian Φ_q = ∂Φ/∂q (NC × N).",
                false,
                closures.jacobian,
                Shape::Matrix(n),
            ),
            (
                "closure_bias",
                "Constraint bias Φ̇_q q̇, so that Φ_q q̈ + Φ̇_q q̇ = 0 on the manifold.",
                true,
                vec![closures.bias],
                Shape::Vector,
            ),
        ];
        for (name, doc, with_qd, rows, shape) in symbolic {
            let text = self.symbolic_fn(name, doc, with_qd, &rows, shape);
            out.push_str(&text);
        }
        out.push_str(&self.passive_fn());
        out.push_str(&self.parallel_measures_fn());
        out.push_str(prelude::PROJECTION);
        for t in 0..model.tasks.len() {
            out.push_str(&self.task_fns(t));
        }
        out
    }

    fn params_section(&mut self, out: &mut String) {
        let model = self.model;
        let l = &model.linkage;
        let mut names = Vec::new();
        let mut value_exprs = Vec::new();
        let mut fields = String::new();
        let mut defaults = String::new();
        let mut checks = String::new();
        for (i, (p, ps)) in l.parameters.iter().zip(&model.parameters).enumerate() {
            names.push(format!("{:?}", p.name));
            let unit = if p.unit.is_empty() {
                String::new()
            } else {
                format!(" ({})", p.unit)
            };
            let doc = if p.doc.is_empty() {
                p.name.clone()
            } else {
                p.doc.replace('\n', " ")
            };
            match &p.kind {
                ParamKind::Runtime { default, min, max } => {
                    let f = ident(&p.name);
                    let _ = writeln!(
                        fields,
                        "/// {doc}{unit}; allowed [{min}, {max}].\npub {f}: f64,"
                    );
                    let _ = writeln!(defaults, "{f}: {default:?},");
                    let _ = writeln!(
                        checks,
                        "if !(self.{f} >= {min:?} && self.{f} <= {max:?}) {{ return Err(ModelError::ParameterOutOfRange {{ index: {i}, value: self.{f} }}); }}"
                    );
                    value_exprs.push(format!("self.{f}"));
                }
                _ if !ps.runtime => {
                    let v = self.fixed_values.get(&p.name).copied().unwrap_or(0.0);
                    let cname = self.names[&ps.sym].clone();
                    let what = match &p.kind {
                        ParamKind::Derived { expr } => format!(" = {}", expr.to_source()),
                        _ => String::new(),
                    };
                    let _ = writeln!(
                        out,
                        "/// `{}`{what}: {doc}{unit} (fixed).\n#[allow(non_upper_case_globals)]\npub const {cname}: f64 = {v:?};",
                        p.name
                    );
                    value_exprs.push(cname);
                }
                _ => {
                    // Derived from runtime parameters: computed on demand.
                    let def = ps.definition.unwrap_or_else(|| self.arena.zero());
                    let t = self.text(def, &HashMap::new()).replace("p.", "self.");
                    value_exprs
                        .push(format!("{{ let p = self; let _ = p; {t} }}").replace("self.", "p."));
                }
            }
        }
        // Derived values may refer to other derived runtime values by local name: bind them all.
        let mut derived_lets = String::new();
        for (s, def) in self.derived_runtime.clone() {
            let t = self.text(def, &HashMap::new());
            let _ = writeln!(derived_lets, "let {} = {t};", self.names[&s]);
        }
        let values: Vec<String> = l
            .parameters
            .iter()
            .zip(&model.parameters)
            .zip(&value_exprs)
            .map(|((p, ps), v)| match (&p.kind, ps.runtime) {
                (ParamKind::Derived { .. }, true) => self.names[&ps.sym].clone(),
                (ParamKind::Runtime { .. }, _) => format!("p.{}", ident(&p.name)),
                _ => v.clone(),
            })
            .collect();
        let np = names.len();
        let _ = writeln!(
            out,
            "/// Every numeric parameter, in spec order.\npub const PARAMETERS: [&str; {np}] = [{}];",
            names.join(", ")
        );
        let _ = writeln!(
            out,
            "/// The runtime parameters (the controller sets them, e.g. for a patient).\n#[derive(Clone, Copy, Debug, PartialEq)]\n#[allow(non_snake_case)]\npub struct Params {{\n{fields}}}\nimpl Default for Params {{\nfn default() -> Params {{ Params {{ {defaults} }} }}\n}}\nimpl Params {{\n/// Every runtime parameter finite and within its spec range.\npub fn check(&self) -> Result<(), ModelError> {{\n{checks}Ok(())\n}}\n/// Every parameter value (fixed, runtime and derived), in the order of `PARAMETERS`.\npub fn values(&self) -> [f64; {np}] {{\nlet p = self;\nlet _ = p;\n{derived_lets}[{}]\n}}\n}}",
            values.join(", ")
        );
    }

    /// The passive-coordinate solve (forward kinematics of the loops).
    fn passive_fn(&mut self) -> String {
        let model = self.model;
        let name = "passive_coordinates";
        let mut body = String::new();
        let mut have = BTreeSet::new();
        let qa: Vec<String> = model
            .coordinates
            .iter()
            .filter(|c| c.actuated)
            .map(|c| self.names[&c.q].clone())
            .collect();
        let guesses: Vec<String> = model
            .coordinates
            .iter()
            .map(|c| format!("guess_{}", self.names[&c.q]))
            .collect();
        let _ = writeln!(
            body,
            "if !all_finite(qa) || !all_finite(guess) {{ return Err(ModelError::NonFinite); }}"
        );
        let _ = writeln!(body, "let [{}] = *qa;", qa.join(", "));
        let _ = writeln!(body, "let [{}] = *guess;", guesses.join(", "));
        for (k, step) in model.loops.clone().iter().enumerate() {
            match step {
                LoopSolve::Dyad { closure, dyad, .. } => {
                    let cname = &model.linkage.closures[*closure].name;
                    let shape = match dyad.shape {
                        DyadShape::Split => "split dyad: X is the pinned point",
                        DyadShape::Serial => "serial dyad: X is the middle joint",
                    };
                    let _ = writeln!(body, "// Loop `{cname}`: {shape}, closed form.");
                    self.dyad_solve(dyad, k, &mut have, name, &mut body);
                }
                LoopSolve::Newton {
                    closures,
                    unknowns,
                    residual,
                    jacobian,
                } => {
                    let list: Vec<&str> = closures
                        .iter()
                        .map(|c| model.linkage.closures[*c].name.as_str())
                        .collect();
                    let _ = writeln!(
                        body,
                        "// Loops {}: no closed form; Newton from the guess, {NEWTON_ITERATIONS} iterations at most.",
                        list.join(", ")
                    );
                    let k_u = unknowns.len();
                    let names_u: Vec<String> = unknowns
                        .iter()
                        .map(|u| self.names[&model.coordinates[*u].q].clone())
                        .collect();
                    let inits: Vec<String> = names_u.iter().map(|n| format!("guess_{n}")).collect();
                    let _ = writeln!(body, "let mut u = [{}];", inits.join(", "));
                    let _ = writeln!(body, "let mut residual_norm = f64::INFINITY;");
                    let _ = writeln!(body, "let mut measure = 0.0;");
                    let _ = writeln!(body, "for _ in 0..{NEWTON_ITERATIONS} {{");
                    let _ = writeln!(body, "let [{}] = u;", names_u.join(", "));
                    let mut outs = residual.clone();
                    outs.extend(jacobian.iter().flatten().copied());
                    // Inside the loop the unknowns change: recompute their sin/cos each time.
                    let mut inner = have.clone();
                    for u in unknowns {
                        let nm = self.names[&model.coordinates[*u].q].clone();
                        inner.retain(|h| !h.ends_with(&format!("_{nm}")));
                    }
                    let b = self.block(&outs, &mut inner, name);
                    body.push_str(&b.lines);
                    let r: Vec<String> = b.outputs[..k_u].to_vec();
                    let jrows: Vec<String> = (0..k_u)
                        .map(|i| {
                            format!(
                                "[{}]",
                                b.outputs[k_u + i * k_u..k_u + (i + 1) * k_u].join(", ")
                            )
                        })
                        .collect();
                    let _ = writeln!(body, "let r = [{}];", r.join(", "));
                    let _ = writeln!(body, "let jac = [{}];", jrows.join(", "));
                    let _ = writeln!(body, "measure = normalized_determinant::<{k_u}>(jac);");
                    let _ = writeln!(
                        body,
                        "residual_norm = libm::sqrt(r.iter().map(|x| x * x).sum::<f64>());"
                    );
                    let _ = writeln!(
                        body,
                        "if !residual_norm.is_finite() {{ return Err(ModelError::NonFinite); }}"
                    );
                    let _ = writeln!(body, "if residual_norm < 1e-13 {{ break; }}");
                    let _ = writeln!(body, "let mut rhs = [[0.0; 1]; {k_u}];");
                    let _ = writeln!(body, "for i in 0..{k_u} {{ rhs[i][0] = r[i]; }}");
                    let _ = writeln!(body, "let step = solve::<{k_u}, 1>(jac, rhs)?;");
                    let _ = writeln!(body, "for i in 0..{k_u} {{ u[i] -= step[i][0]; }}");
                    let _ = writeln!(body, "}}");
                    let _ = writeln!(
                        body,
                        "if !(residual_norm < 1e-9) {{ return Err(ModelError::NotConverged {{ residual: residual_norm }}); }}"
                    );
                    if closures.len() == 1 {
                        // Newton keeps the guess's branch: refuse a result in the other mode.
                        let _ = writeln!(
                            body,
                            "let wanted = match modes[{k}] {{ Branch::Positive => 1.0, Branch::Negative => -1.0 }};\nif !(measure * wanted > 0.0) {{ return Err(ModelError::WrongAssembly {{ measure }}); }}"
                        );
                    }
                    let _ = writeln!(body, "let [{}] = u;", names_u.join(", "));
                    // The sin/cos computed inside the loop are out of scope now.
                    for u in unknowns {
                        let nm = self.names[&model.coordinates[*u].q].clone();
                        have.retain(|h| !h.ends_with(&format!("_{nm}")));
                    }
                }
            }
        }
        let all: Vec<String> = model
            .coordinates
            .iter()
            .map(|c| self.names[&c.q].clone())
            .collect();
        let _ = writeln!(body, "let q = [{}];", all.join(", "));
        let _ = writeln!(
            body,
            "if !all_finite(&q) {{ return Err(ModelError::NonFinite); }}"
        );
        let _ = writeln!(body, "Ok(q)");
        let c = self.counts_of(name);
        let used_guess: Vec<String> = guesses
            .iter()
            .map(|g| {
                if uses_ident(&body.replace("let [", "let_bind ["), g)
                    && body.matches(g.as_str()).count() > 1
                {
                    g.clone()
                } else {
                    "_".into()
                }
            })
            .collect();
        let body = body.replacen(
            &format!("let [{}] = *guess;", guesses.join(", ")),
            &format!("let [{}] = *guess;", used_guess.join(", ")),
            1,
        );
        format!(
            "/// Forward kinematics of the loops: all coordinates from the actuated ones, in the given\n/// assembly modes. Loops are solved in dependency order; `guess` seeds Newton solves (if any)\n/// and is otherwise unused.\n///\n/// Cost: {c}.\npub fn passive_coordinates_in(p: &Params, qa: &[f64; NA], guess: &[f64; N], modes: &[Branch; NL]) -> Result<[f64; N], ModelError> {{\nlet _ = (p, modes);\n{body}}}\n\n/// [`passive_coordinates_in`] in the spec's default assembly modes.\npub fn passive_coordinates(p: &Params, qa: &[f64; NA], guess: &[f64; N]) -> Result<[f64; N], ModelError> {{\npassive_coordinates_in(p, qa, guess, &DEFAULT_ASSEMBLY)\n}}\n"
        )
    }

    /// The closed-form solve of one dyad (a loop's or an IK chain's): its centres and radii,
    /// the circle intersection on the branch `modes[mode_index]` asks for, then each unknown
    /// angle wrapped near its joint's range.
    fn dyad_solve(
        &mut self,
        dyad: &Dyad,
        mode_index: usize,
        have: &mut BTreeSet<String>,
        name: &str,
        body: &mut String,
    ) {
        let b = self.block(
            &[
                dyad.centre1[0],
                dyad.centre1[1],
                dyad.centre2[0],
                dyad.centre2[1],
                dyad.radius1_sq,
                dyad.radius2_sq,
            ],
            have,
            name,
        );
        body.push_str(&b.lines);
        let (plus, minus) = if dyad.positive_is_plus {
            ("1.0", "-1.0")
        } else {
            ("-1.0", "1.0")
        };
        let sign = format!(
            "match modes[{mode_index}] {{ Branch::Positive => {plus}, Branch::Negative => {minus} }}"
        );
        let (xs, ys) = (
            self.names[&dyad.x_symbols[0]].clone(),
            self.names[&dyad.x_symbols[1]].clone(),
        );
        let _ = writeln!(
            body,
            "let [{xs}, {ys}] = circle_intersection([{}, {}], [{}, {}], {}, {}, {sign})?;",
            b.outputs[0], b.outputs[1], b.outputs[2], b.outputs[3], b.outputs[4], b.outputs[5]
        );
        for i in 0..2 {
            let u = self.names[&self.model.coordinates[dyad.unknowns[i]].q].clone();
            let centre = self.wrap_centre(dyad.unknowns[i]);
            let a = self.block(&[dyad.angles[i]], have, name);
            body.push_str(&a.lines);
            let _ = writeln!(body, "let {u} = wrap_angle({}, {centre:?});", a.outputs[0]);
        }
    }

    /// Wrapping centre of a coordinate: the midpoint of its limits (or 0).
    fn wrap_centre(&self, coordinate: usize) -> f64 {
        let j = self.model.coordinates[coordinate].joint;
        self.model.linkage.joints[j]
            .limits
            .map(|(a, b)| 0.5 * (a + b))
            .unwrap_or(0.0)
    }

    fn parallel_measures_fn(&mut self) -> String {
        let model = self.model;
        let mut parts = Vec::new();
        for step in &model.loops {
            let (rows, cols): (Vec<usize>, Vec<usize>) = match step {
                LoopSolve::Dyad { closure, dyad, .. } => {
                    let mut cols = dyad.unknowns.to_vec();
                    cols.sort_unstable();
                    (model.closures.rows[*closure].clone().collect(), cols)
                }
                LoopSolve::Newton {
                    closures, unknowns, ..
                } => (
                    closures
                        .iter()
                        .flat_map(|c| model.closures.rows[*c].clone())
                        .collect(),
                    unknowns.clone(),
                ),
            };
            let k = rows.len();
            let m: Vec<String> = rows
                .iter()
                .map(|r| {
                    format!(
                        "[{}]",
                        cols.iter()
                            .map(|c| format!("jac[{r}][{c}]"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
                .collect();
            parts.push(format!("normalized_determinant::<{k}>([{}])", m.join(", ")));
        }
        format!(
            "/// Parallel (type II) singularity measure of each loop solve step: the determinant of the\n/// loop's passive constraint Jacobian block divided by the product of its column norms, in\n/// [−1, 1]; 0 at the singularity (the five-bar's L3 ∥ L4 \"transition\"). Its sign is the\n/// assembly mode.\npub fn parallel_measures(p: &Params, q: &[f64; N]) -> [f64; NL] {{\nlet jac = closure_jacobian(p, q);\nlet _ = jac;\n[{}]\n}}\n",
            parts.join(", ")
        )
    }

    fn task_fns(&mut self, t: usize) -> String {
        let model = self.model;
        let task = model.tasks[t].clone();
        let tn = ident(&task.name.to_lowercase());
        let d = task.position.len();
        let mut out = String::new();
        out.push_str(&self.symbolic_fn(
            &format!("{tn}_position"),
            &format!("World position of the task point `{}` (m).", task.name),
            false,
            std::slice::from_ref(&task.position),
            Shape::Vector,
        ));
        out.push_str(&self.symbolic_fn(
            &format!("{tn}_jacobian_tree"),
            &format!(
                "Jacobian of `{}` with respect to all tree coordinates.",
                task.name
            ),
            false,
            &task.jacobian,
            Shape::Matrix(model.n()),
        ));
        out.push_str(&self.symbolic_fn(
            &format!("{tn}_bias_tree"),
            &format!("J̇ q̇ of `{}` over the tree coordinates.", task.name),
            true,
            std::slice::from_ref(&task.bias),
            Shape::Vector,
        ));
        let _ = writeln!(
            out,
            "/// Jacobian of `{n}` with respect to the actuated coordinates: J S.\npub fn {tn}_jacobian(p: &Params, q: &[f64; N]) -> Result<[[f64; NA]; {d}], ModelError> {{\nlet s = velocity_map(p, q)?;\nlet j = {tn}_jacobian_tree(p, q);\nlet mut out = [[0.0; NA]; {d}];\nfor r in 0..{d} {{ for c in 0..NA {{ for k in 0..N {{ out[r][c] += j[r][k] * s[k][c]; }} }} }}\nif !out.iter().all(|row| all_finite(row)) {{ return Err(ModelError::NonFinite); }}\nOk(out)\n}}\n/// J̇ q̇_a of `{n}` (the task acceleration when q̈_a = 0): J Ṡq̇_a + J̇ q̇.\npub fn {tn}_jdot_qd(p: &Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; {d}], ModelError> {{\nlet qd = full_velocity(p, q, qd_a)?;\nlet sqd = acceleration_bias(p, q, qd_a)?;\nlet j = {tn}_jacobian_tree(p, q);\nlet mut out = {tn}_bias_tree(p, q, &qd);\nfor r in 0..{d} {{ for k in 0..N {{ out[r] += j[r][k] * sqd[k]; }} }}\nif !all_finite(&out) {{ return Err(ModelError::NonFinite); }}\nOk(out)\n}}",
            n = task.name
        );
        if let Some(chains) = &task.ik {
            out.push_str(&self.ik_fns(&tn, &task.name, task.target, chains, t));
        }
        out
    }

    fn ik_fns(
        &mut self,
        tn: &str,
        task_name: &str,
        target: [SymbolId; 2],
        chains: &[crate::mechanics::IkChain],
        t: usize,
    ) -> String {
        let model = self.model;
        let k = chains.len();
        let upper = tn.to_uppercase();
        let name = format!("{tn}_inverse_kinematics");
        let mut body = String::new();
        let mut have = BTreeSet::new();
        let (tx, ty) = (
            self.names[&target[0]].clone(),
            self.names[&target[1]].clone(),
        );
        let _ = writeln!(
            body,
            "if !all_finite(target) {{ return Err(ModelError::NonFinite); }}"
        );
        let _ = writeln!(body, "let [{tx}, {ty}] = *target;");
        let mut chain_docs = Vec::new();
        for (ci, chain) in chains.iter().enumerate() {
            let dy = &chain.dyad;
            chain_docs.push(format!(
                "{ci}: through `{}` ({}, {})",
                chain.body,
                model.coordinates[dy.unknowns[0]].name,
                model.coordinates[dy.unknowns[1]].name
            ));
            let _ = writeln!(
                body,
                "// Chain {ci} through `{}`: a 2R dyad from the ground to the target.",
                chain.body
            );
            self.dyad_solve(dy, ci, &mut have, &name, &mut body);
        }
        let all: Vec<String> = model
            .coordinates
            .iter()
            .map(|c| self.names[&c.q].clone())
            .collect();
        let _ = writeln!(body, "let q = [{}];", all.join(", "));
        let _ = writeln!(
            body,
            "if !all_finite(&q) {{ return Err(ModelError::NonFinite); }}"
        );
        let _ = writeln!(body, "Ok(q)");
        let c = self.counts_of(&name);
        let defaults: Vec<&str> = (0..k)
            .map(|i| {
                working_mode(model, t, i)
                    .map(branch)
                    .unwrap_or("Branch::Positive")
            })
            .collect();
        let measures: Vec<ExprId> = chains.iter().map(|c| c.serial_measure).collect();
        let serial = self.symbolic_fn(
            &format!("{tn}_serial_measures"),
            &format!("Serial (type I) singularity measure of each chain reaching `{task_name}`: sin of its elbow angle, (J2 − J1) × (P − J2) / (r1 r2); 0 when the chain is stretched or folded. Its sign is the working mode."),
            false,
            &[measures],
            Shape::Vector,
        );
        format!(
            "/// Number of chains reaching `{task_name}`.\npub const {upper}_CHAINS: usize = {k};\n/// Default working mode of each chain (the spec's `working_modes`).\npub const {upper}_DEFAULT_WORKING_MODES: [Branch; {k}] = [{}];\n/// Inverse kinematics of `{task_name}`: every coordinate from the point's position, each chain a\n/// closed-form 2R dyad (errata 5: the paper's Eq. 9 corrected). Chains: {}. An unreachable target\n/// is `ModelError::Unreachable`, never NaN.\n///\n/// Cost: {c}.\npub fn {name}(p: &Params, target: &[f64; 2], modes: &[Branch; {k}]) -> Result<[f64; N], ModelError> {{\nlet _ = (p, modes);\n{body}}}\n{serial}",
            defaults.join(", "),
            chain_docs.join("; ")
        )
    }
}

/// A function emitted straight from the model: name, doc, takes q̇, rows of outputs, shape.
type SymbolicFn = (&'static str, &'static str, bool, Vec<Vec<ExprId>>, Shape);

#[derive(Clone, Copy)]
enum Shape {
    Scalar,
    Vector,
    /// With its number of columns (rows may be absent: a spec without closures).
    Matrix(usize),
}

/// The spec's working mode of chain `i` of task point `t`, if given.
fn working_mode(model: &Model, t: usize, i: usize) -> Option<AssemblyMode> {
    model.linkage.task_points[t].working_modes.get(i).copied()
}

fn branch(m: AssemblyMode) -> &'static str {
    match m {
        AssemblyMode::Positive => "Branch::Positive",
        AssemblyMode::Negative => "Branch::Negative",
    }
}

fn doc_lines(doc: &str) -> String {
    doc.lines()
        .map(|l| format!("/// {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// True when `name` occurs in `body` as a whole identifier.
fn uses_ident(body: &str, name: &str) -> bool {
    let bytes = body.as_bytes();
    let is_id = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut start = 0;
    while let Some(pos) = body[start..].find(name) {
        let i = start + pos;
        let j = i + name.len();
        let before = i == 0 || !is_id(bytes[i - 1]) && bytes[i - 1] != b'.';
        let after = j >= bytes.len() || !is_id(bytes[j]);
        if before && after {
            return true;
        }
        start = j;
    }
    false
}

/// Whether a spec is planar (for emitters that care).
pub fn is_planar(model: &Model) -> bool {
    model.linkage.kind == Kind::Planar
}

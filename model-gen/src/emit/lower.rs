//! Lowering the model's expressions to what the emitted code computes: fixed parameters folded
//! into numbers, and every sine and cosine of a linear angle sum Σ kᵢ θᵢ replaced by a named
//! value computed once per function — `s_q1 = sin(q1)` for a single angle, and for a sum, in the
//! manner of OpenSYMORO's `C23 = C2 C3 − S2 S3`, `s_q13 = s_q1 c_q3 + c_q1 s_q3` built by the
//! addition formulas from its prefix and its last angle (so that q1, q1 + q3, q1 + q3 + q5 share
//! their work along a chain). The emitter names these values through its namespace.
//!
//! Dyad angles (always wrapped into a joint's range afterwards) also get
//! `atan2(k s_θ, k c_θ) → θ` for k > 0, which holds modulo 2π.

use super::tokens;
use crate::sym::{Arena, ExprId, Node, SymbolId, SymbolKind};
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};

/// A linear angle sum: (integer multiple, angle symbol), the first multiple positive.
pub type AngleSum = Vec<(i64, SymbolId)>;

/// What a trig value symbol stands for.
#[derive(Debug, Clone)]
pub struct TrigValue {
    pub angle: AngleSum,
    pub is_sin: bool,
    /// For a sum: its definition over other trig values (the addition formula); `None` for the
    /// sine or cosine of a single angle, computed by `libm`.
    pub definition: Option<ExprId>,
}

/// The lowering of one module's expressions (its own copy of the model's arena).
pub struct Lowering {
    pub arena: Arena,
    fixed: HashMap<SymbolId, f64>,
    lowered: HashMap<ExprId, ExprId>,
    sums: HashMap<AngleSum, (ExprId, ExprId)>,
    /// Every trig value symbol, by symbol (ascending: definitions come after what they use).
    pub trig: BTreeMap<SymbolId, TrigValue>,
    /// Named intermediate values (S entries, passive velocities, …): symbol → definition over
    /// lowered expressions and earlier named values. A product with a named value stays a
    /// product with one factor, so the value is computed once however often it is used.
    pub defs: BTreeMap<SymbolId, ExprId>,
    /// When each named value is ready ([`Lowering::symbol_ready`]), once computed.
    ready: RefCell<HashMap<SymbolId, u32>>,
}

/// When the sines and cosines of the single angles are ready, in the cycles of
/// [`tokens::ready_time`]: the batched `sincos` is about this long.
const SINCOS_READY: u32 = 50;

impl Lowering {
    pub fn new(arena: Arena, fixed: HashMap<SymbolId, f64>) -> Lowering {
        Lowering {
            arena,
            fixed,
            lowered: HashMap::new(),
            sums: HashMap::new(),
            trig: BTreeMap::new(),
            defs: BTreeMap::new(),
            ready: RefCell::new(HashMap::new()),
        }
    }

    /// When a symbol's value is ready: 0 for inputs, [`SINCOS_READY`] for a single angle's sine
    /// or cosine, and for a trig sum or a named value the ready time of its definition. The
    /// emitter orders additions and multiplications by it (see [`tokens::ready_time`]).
    pub fn symbol_ready(&self, s: SymbolId) -> u32 {
        if let Some(r) = self.ready.borrow().get(&s) {
            return *r;
        }
        let definition = match self.trig.get(&s) {
            Some(v) => v.definition,
            None => self.defs.get(&s).copied(),
        };
        let r = match (definition, self.trig.contains_key(&s)) {
            (Some(d), _) => {
                let mut memo = HashMap::new();
                tokens::ready_time(&self.arena, d, &|t| self.symbol_ready(t), &mut memo)
            }
            (None, true) => SINCOS_READY,
            (None, false) => 0,
        };
        self.ready.borrow_mut().insert(s, r);
        r
    }

    /// `e` as a named value (itself if it is a number or a symbol already).
    pub fn define(&mut self, label: &str, e: ExprId) -> ExprId {
        if matches!(self.arena.node(e), Node::Num(_) | Node::Sym(_)) {
            return e;
        }
        // The same value named twice (the Newton–Euler pass run for another acceleration
        // shares its velocities) is one name.
        if let Some((s, _)) = self.defs.iter().find(|(_, d)| **d == e) {
            return self.arena.sym(*s);
        }
        let s = self.arena.fresh_symbol(label, SymbolKind::Other);
        self.defs.insert(s, e);
        self.arena.sym(s)
    }

    /// The named values `exprs` need (transitively), grouped in stages: each stage's values
    /// use only the values of earlier stages.
    pub fn defs_needed(&self, exprs: &[ExprId]) -> Vec<Vec<SymbolId>> {
        let mut level: BTreeMap<SymbolId, usize> = BTreeMap::new();
        let mut stack: Vec<SymbolId> = self
            .arena
            .free_symbols(exprs)
            .into_iter()
            .filter(|s| self.defs.contains_key(s))
            .collect();
        let mut order: Vec<SymbolId> = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        while let Some(s) = stack.pop() {
            if seen.insert(s) {
                order.push(s);
                for d in self.arena.free_symbols(&[self.defs[&s]]) {
                    if self.defs.contains_key(&d) {
                        stack.push(d);
                    }
                }
            }
        }
        // Definitions only use values defined before them (ascending ids): one ascending sweep.
        order.sort_unstable();
        for s in &order {
            let l = self
                .arena
                .free_symbols(&[self.defs[s]])
                .into_iter()
                .filter_map(|d| level.get(&d).map(|x| x + 1))
                .max()
                .unwrap_or(0);
            level.insert(*s, l);
        }
        let depth = level.values().max().map_or(0, |m| m + 1);
        let mut stages = vec![Vec::new(); depth];
        for (s, l) in level {
            stages[l].push(s);
        }
        stages
    }

    /// A trig argument as Σ kᵢ θᵢ + c with integer kᵢ over coordinate or parameter symbols.
    fn linear_form(&self, arg: ExprId) -> Option<(AngleSum, f64)> {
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
        let angle = |s: SymbolId| {
            matches!(
                a.symbol(s).kind,
                SymbolKind::Coordinate(_) | SymbolKind::Parameter
            ) && !self.fixed.contains_key(&s)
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
        terms.iter().all(|(_, s)| angle(*s)).then_some((terms, c))
    }

    fn trig_symbol(
        &mut self,
        angle: &AngleSum,
        is_sin: bool,
        definition: Option<ExprId>,
    ) -> ExprId {
        let label = format!("__{}{}", if is_sin { "s" } else { "c" }, self.trig.len());
        let s = self.arena.fresh_symbol(&label, SymbolKind::Other);
        self.trig.insert(
            s,
            TrigValue {
                angle: angle.clone(),
                is_sin,
                definition,
            },
        );
        self.arena.sym(s)
    }

    /// (sin, cos) of Σ kᵢ θᵢ as expressions over named trig values.
    fn sin_cos(&mut self, terms: &[(i64, SymbolId)]) -> (ExprId, ExprId) {
        if let Some(p) = self.sums.get(terms) {
            return *p;
        }
        let out = match terms {
            [] => (self.arena.zero(), self.arena.one()),
            [(k, _)] if *k == 0 => (self.arena.zero(), self.arena.one()),
            // sin(−L) = −sin L, cos(−L) = cos L: only sums with a positive first multiple get names.
            [(k, _), ..] if *k < 0 => {
                let flipped: AngleSum = terms.iter().map(|(k, s)| (-k, *s)).collect();
                let (s, c) = self.sin_cos(&flipped);
                (self.arena.neg(s), c)
            }
            [(1, s)] => {
                let angle = vec![(1, *s)];
                let sin = self.trig_symbol(&angle, true, None);
                let cos = self.trig_symbol(&angle, false, None);
                (sin, cos)
            }
            _ => {
                // The prefix and the last angle (for k θ alone: (k − 1) θ and θ).
                let (prefix, last): (AngleSum, (i64, SymbolId)) = match terms {
                    [(k, s)] => (vec![(k - 1, *s)], (1, *s)),
                    _ => (terms[..terms.len() - 1].to_vec(), terms[terms.len() - 1]),
                };
                let (sp, cp) = self.sin_cos(&prefix);
                let (sl, cl) = self.sin_cos(&[last]);
                let a = &mut self.arena;
                let p1 = a.mul2(sp, cl);
                let p2 = a.mul2(cp, sl);
                let sin_def = a.add2(p1, p2);
                let p3 = a.mul2(cp, cl);
                let p4 = a.mul2(sp, sl);
                let cos_def = a.sub(p3, p4);
                let angle = terms.to_vec();
                let sin = self.trig_symbol(&angle, true, Some(sin_def));
                let cos = self.trig_symbol(&angle, false, Some(cos_def));
                (sin, cos)
            }
        };
        self.sums.insert(terms.to_vec(), out);
        out
    }

    /// `e` with fixed parameters folded and trig of linear angle sums named.
    pub fn lower(&mut self, e: ExprId) -> ExprId {
        if let Some(x) = self.lowered.get(&e) {
            return *x;
        }
        for n in self.arena.reachable(&[e]) {
            if self.lowered.contains_key(&n) {
                continue;
            }
            let node = self.arena.node(n).clone();
            let form = match node {
                Node::Sin(arg) | Node::Cos(arg) => self.linear_form(arg),
                _ => None,
            };
            let x = match (node, form) {
                (Node::Sin(_) | Node::Cos(_), Some((terms, c))) => {
                    let is_sin = matches!(self.arena.node(n), Node::Sin(_));
                    let mut terms = terms;
                    terms.sort_by_key(|(_, s)| *s);
                    let (s, co) = self.sin_cos(&terms);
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
                (Node::Sym(s), _) if self.fixed.contains_key(&s) => {
                    self.arena.float(self.fixed[&s])
                }
                (node, _) => {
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

    /// The trig value a term stands for, with its positive numeric factor: `k · s` or `s`.
    fn scaled_trig(&self, e: ExprId) -> Option<(f64, SymbolId)> {
        let a = &self.arena;
        match a.node(e) {
            Node::Sym(s) if self.trig.contains_key(s) => Some((1.0, *s)),
            Node::Mul(fs) if fs.len() == 2 => {
                let k = a.as_number(fs[0])?.to_f64();
                let s = a.as_symbol(fs[1])?;
                (k > 0.0 && self.trig.contains_key(&s)).then_some((k, s))
            }
            _ => None,
        }
    }

    /// `atan2(k s_θ, k c_θ) → θ` (k > 0) throughout a lowered angle; valid modulo 2π, so only
    /// for angles that are wrapped afterwards.
    pub fn simplify_angle(&mut self, e: ExprId) -> ExprId {
        let mut done: HashMap<ExprId, ExprId> = HashMap::new();
        for n in self.arena.reachable(&[e]) {
            let node = self.arena.node(n).clone();
            let x = match &node {
                Node::Atan2([y, x]) => {
                    let (y, x) = (done[y], done[x]);
                    match (self.scaled_trig(y), self.scaled_trig(x)) {
                        (Some((ky, sy)), Some((kx, sx)))
                            if ky == kx
                                && self.trig[&sy].is_sin
                                && !self.trig[&sx].is_sin
                                && self.trig[&sy].angle == self.trig[&sx].angle =>
                        {
                            let terms = self.trig[&sy].angle.clone();
                            let parts: Vec<ExprId> = terms
                                .iter()
                                .map(|(k, s)| {
                                    let k = self.arena.int(*k);
                                    let s = self.arena.sym(*s);
                                    self.arena.mul2(k, s)
                                })
                                .collect();
                            self.arena.add(&parts)
                        }
                        _ => self.arena.atan2(y, x),
                    }
                }
                other => {
                    let kids: Vec<ExprId> = other.children().iter().map(|c| done[c]).collect();
                    if kids.is_empty() {
                        n
                    } else {
                        self.arena.rebuild(n, &kids)
                    }
                }
            };
            done.insert(n, x);
        }
        done[&e]
    }

    /// The trig values `exprs` need, with the values their definitions need, in an order where
    /// each comes after what it uses.
    pub fn trig_needed(&self, exprs: &[ExprId]) -> Vec<SymbolId> {
        let mut need: std::collections::BTreeSet<SymbolId> = self
            .arena
            .free_symbols(exprs)
            .into_iter()
            .filter(|s| self.trig.contains_key(s))
            .collect();
        // Definitions only refer to trig values declared before them: one descending sweep.
        let ids: Vec<SymbolId> = need.iter().rev().copied().collect();
        let mut stack = ids;
        while let Some(s) = stack.pop() {
            if let Some(def) = self.trig[&s].definition {
                for d in self.arena.free_symbols(&[def]) {
                    if self.trig.contains_key(&d) && need.insert(d) {
                        stack.push(d);
                    }
                }
            }
        }
        need.into_iter().collect()
    }
}

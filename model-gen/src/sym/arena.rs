//! The expression arena: hash-consed nodes with copyable ids. Every constructor returns the
//! canonical form of what it was asked to build (flattened, like terms and like factors
//! collected, constants folded, operands ordered), so structurally equal expressions get the same
//! id and equality is an integer comparison.
//!
//! A node's children are always created before it, so child ids are smaller than parent ids:
//! ascending id order is a topological order. Every pass over a DAG (derivatives, evaluation,
//! substitution, expansion, printing, CSE) walks that order with an explicit work list instead
//! of recursing, so no expression is deep enough to overflow the stack.

use super::number::{Number, Rational};
use std::collections::{BTreeMap, HashMap, HashSet};

/// A handle to a node of an [`Arena`]. Copyable; equal ids mean equal expressions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ExprId(pub(crate) u32);

impl ExprId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// A handle to a symbol of an [`Arena`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SymbolId(pub(crate) u32);

impl SymbolId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What a symbol stands for. Coordinates, velocities and accelerations carry the coordinate's
/// index in model order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SymbolKind {
    Coordinate(usize),
    Velocity(usize),
    Acceleration(usize),
    Parameter,
    /// Anything else (test variables, emitter temporaries).
    Other,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Symbol {
    pub name: String,
    pub kind: SymbolKind,
}

/// A node. Invariants (kept by the constructors): `Add` and `Mul` have at least two operands,
/// none of them of the same variant, at most one numeric operand, placed first, the rest in
/// ascending id order; `Pow` has an exponent other than 0 and 1 and a base that is neither a
/// number, a product nor a power.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Node {
    Num(Number),
    Sym(SymbolId),
    Add(Box<[ExprId]>),
    Mul(Box<[ExprId]>),
    Pow(ExprId, i32),
    Sin(ExprId),
    Cos(ExprId),
    Sqrt(ExprId),
    Abs(ExprId),
    Atan2([ExprId; 2]),
}

impl Node {
    /// The operands of this node.
    pub fn children(&self) -> &[ExprId] {
        match self {
            Node::Num(_) | Node::Sym(_) => &[],
            Node::Add(v) | Node::Mul(v) => v,
            Node::Pow(b, _) => std::slice::from_ref(b),
            Node::Sin(a) | Node::Cos(a) | Node::Sqrt(a) | Node::Abs(a) => std::slice::from_ref(a),
            Node::Atan2(yx) => yx,
        }
    }
}

/// The arena owning every node and symbol of a derivation.
#[derive(Debug, Default, Clone)]
pub struct Arena {
    nodes: Vec<Node>,
    index: HashMap<Node, ExprId>,
    symbols: Vec<Symbol>,
    symbol_index: HashMap<String, SymbolId>,
    pub(crate) diff_memo: HashMap<(ExprId, SymbolId), ExprId>,
    pub(crate) expand_memo: HashMap<ExprId, ExprId>,
    /// When set, [`Arena::expand`] is the identity: for spatial mechanisms, multiplying rotation
    /// products out into sums of trig of angle sums costs more operations than the factored form
    /// that CSE shares.
    pub keep_factored: bool,
}

impl Arena {
    pub fn new() -> Arena {
        Arena::default()
    }

    /// Number of distinct nodes interned so far.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub fn node(&self, e: ExprId) -> &Node {
        &self.nodes[e.index()]
    }

    pub fn symbol(&self, s: SymbolId) -> &Symbol {
        &self.symbols[s.index()]
    }

    pub fn symbols(&self) -> impl Iterator<Item = (SymbolId, &Symbol)> {
        self.symbols
            .iter()
            .enumerate()
            .map(|(i, s)| (SymbolId(i as u32), s))
    }

    /// Interns a symbol by name (the kind of the first declaration wins) and returns it.
    pub fn declare(&mut self, name: &str, kind: SymbolKind) -> SymbolId {
        if let Some(&s) = self.symbol_index.get(name) {
            return s;
        }
        let s = SymbolId(self.symbols.len() as u32);
        self.symbols.push(Symbol {
            name: name.to_string(),
            kind,
        });
        self.symbol_index.insert(name.to_string(), s);
        s
    }

    /// A new symbol that no name lookup finds: for what the mechanics derives (coordinates,
    /// their rates, loop and target points), whose names are built from the spec's and could
    /// otherwise coincide with a parameter's (`x_dot` the parameter and the velocity of `x`).
    /// Only parameters, which spec expressions refer to by name, are interned by name.
    pub fn fresh_symbol(&mut self, name: &str, kind: SymbolKind) -> SymbolId {
        let s = SymbolId(self.symbols.len() as u32);
        self.symbols.push(Symbol {
            name: name.to_string(),
            kind,
        });
        s
    }

    /// The symbol called `name`, if declared.
    pub fn lookup(&self, name: &str) -> Option<SymbolId> {
        self.symbol_index.get(name).copied()
    }

    fn intern(&mut self, node: Node) -> ExprId {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        let id = ExprId(self.nodes.len() as u32);
        self.nodes.push(node.clone());
        self.index.insert(node, id);
        id
    }

    // ----- leaves -------------------------------------------------------------------------

    pub fn num(&mut self, n: Number) -> ExprId {
        // One representation per value: a float that is a short decimal becomes a rational.
        let n = match n {
            Number::Float(v) => Number::from_f64(v),
            r => r,
        };
        self.intern(Node::Num(n))
    }

    pub fn int(&mut self, n: i64) -> ExprId {
        self.num(Number::int(n))
    }

    pub fn rational(&mut self, num: i64, den: i64) -> ExprId {
        match Rational::new(num as i128, den as i128) {
            Some(r) => self.num(Number::Rational(r)),
            None => self.num(Number::Float(num as f64 / den as f64)),
        }
    }

    pub fn float(&mut self, v: f64) -> ExprId {
        self.num(Number::from_f64(v))
    }

    pub fn zero(&mut self) -> ExprId {
        self.int(0)
    }

    pub fn one(&mut self) -> ExprId {
        self.int(1)
    }

    pub fn sym(&mut self, s: SymbolId) -> ExprId {
        self.intern(Node::Sym(s))
    }

    /// Declares (or finds) a symbol and returns its expression.
    pub fn var(&mut self, name: &str, kind: SymbolKind) -> ExprId {
        let s = self.declare(name, kind);
        self.sym(s)
    }

    // ----- queries ------------------------------------------------------------------------

    pub fn as_number(&self, e: ExprId) -> Option<Number> {
        match self.node(e) {
            Node::Num(n) => Some(*n),
            _ => None,
        }
    }

    pub fn as_symbol(&self, e: ExprId) -> Option<SymbolId> {
        match self.node(e) {
            Node::Sym(s) => Some(*s),
            _ => None,
        }
    }

    pub fn is_zero(&self, e: ExprId) -> bool {
        self.as_number(e).is_some_and(Number::is_zero)
    }

    pub fn is_one(&self, e: ExprId) -> bool {
        self.as_number(e).is_some_and(Number::is_one)
    }

    /// Splits a term into its numeric coefficient and the rest (`3 x y` → (3, `x y`)).
    pub fn split_coefficient(&mut self, e: ExprId) -> (Number, ExprId) {
        match self.node(e).clone() {
            Node::Num(n) => (n, self.one()),
            Node::Mul(fs) => match self.as_number(fs[0]) {
                Some(c) => {
                    let rest = self.mul(&fs[1..]);
                    (c, rest)
                }
                None => (Number::ONE, e),
            },
            _ => (Number::ONE, e),
        }
    }

    /// True when the expression reads as a negation (`-x`, `-2 x y`, or a sum whose first
    /// non-constant term is negative): used to pick one sign for trig arguments.
    pub fn reads_negative(&self, e: ExprId) -> bool {
        match self.node(e) {
            Node::Num(n) => n.is_negative(),
            Node::Mul(fs) => self.as_number(fs[0]).is_some_and(Number::is_negative),
            // The sign of the term whose coefficient-free part sorts first: negation keeps those
            // parts and flips every coefficient, so exactly one of `e` and `-e` reads negative.
            Node::Add(ts) => ts
                .iter()
                .filter(|t| self.as_number(**t).is_none())
                .min_by(|a, b| self.term_key(a).cmp(self.term_key(b)))
                .is_some_and(|t| self.reads_negative(*t)),
            _ => false,
        }
    }

    /// The non-numeric factors of a term (`t` itself unless it is a product), used to order
    /// terms independently of their sign.
    fn term_key<'a>(&'a self, t: &'a ExprId) -> &'a [ExprId] {
        match self.node(*t) {
            Node::Mul(fs) if self.as_number(fs[0]).is_some() => &fs[1..],
            Node::Mul(fs) => fs,
            _ => std::slice::from_ref(t),
        }
    }

    /// Every node reachable from `roots`, in ascending id order (a topological order).
    pub fn reachable(&self, roots: &[ExprId]) -> Vec<ExprId> {
        let mut seen: HashSet<ExprId> = HashSet::new();
        let mut stack: Vec<ExprId> = roots.to_vec();
        while let Some(e) = stack.pop() {
            if seen.insert(e) {
                stack.extend_from_slice(self.node(e).children());
            }
        }
        let mut out: Vec<ExprId> = seen.into_iter().collect();
        out.sort_unstable();
        out
    }

    /// Like [`Arena::reachable`], without descending into the nodes of `stop` (which are
    /// included themselves): what remains to compute when `stop` is already computed.
    pub fn reachable_until(&self, roots: &[ExprId], stop: &HashSet<ExprId>) -> Vec<ExprId> {
        let mut seen: HashSet<ExprId> = HashSet::new();
        let mut stack: Vec<ExprId> = roots.to_vec();
        while let Some(e) = stack.pop() {
            if seen.insert(e) && !stop.contains(&e) {
                stack.extend_from_slice(self.node(e).children());
            }
        }
        let mut out: Vec<ExprId> = seen.into_iter().collect();
        out.sort_unstable();
        out
    }

    /// The symbols an expression depends on, in id order.
    pub fn free_symbols(&self, roots: &[ExprId]) -> Vec<SymbolId> {
        let mut out: Vec<SymbolId> = self
            .reachable(roots)
            .into_iter()
            .filter_map(|e| self.as_symbol(e))
            .collect();
        out.sort_unstable();
        out
    }

    /// Number of nodes of the expression counted as a tree (with repetition): a measure of
    /// expression swell. Saturates instead of overflowing.
    pub fn tree_size(&self, e: ExprId) -> u64 {
        let mut size: HashMap<ExprId, u64> = HashMap::new();
        for n in self.reachable(&[e]) {
            let s = self
                .node(n)
                .children()
                .iter()
                .fold(1u64, |acc, c| acc.saturating_add(size[c]));
            size.insert(n, s);
        }
        size[&e]
    }

    // ----- arithmetic ---------------------------------------------------------------------

    /// The canonical sum of `terms`.
    pub fn add(&mut self, terms: &[ExprId]) -> ExprId {
        let mut constant = Number::ZERO;
        let mut collected: BTreeMap<ExprId, Number> = BTreeMap::new();
        let mut stack: Vec<ExprId> = terms.iter().rev().copied().collect();
        while let Some(t) = stack.pop() {
            match self.node(t).clone() {
                Node::Add(inner) => stack.extend(inner.iter().rev().copied()),
                Node::Num(n) => constant = constant.add(n),
                _ => {
                    let (c, rest) = self.split_coefficient(t);
                    let entry = collected.entry(rest).or_insert(Number::ZERO);
                    *entry = entry.add(c);
                }
            }
        }
        let mut out: Vec<ExprId> = Vec::with_capacity(collected.len() + 1);
        for (rest, c) in collected {
            if c.is_zero() {
                continue;
            }
            if c.is_one() {
                out.push(rest);
            } else {
                let cn = self.num(c);
                out.push(self.mul(&[cn, rest]));
            }
        }
        out.sort_unstable();
        if !constant.is_zero() {
            out.insert(0, self.num(constant));
        }
        match out.len() {
            0 => self.zero(),
            1 => out[0],
            _ => self.intern(Node::Add(out.into_boxed_slice())),
        }
    }

    pub fn add2(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.add(&[a, b])
    }

    pub fn neg(&mut self, a: ExprId) -> ExprId {
        let m1 = self.int(-1);
        self.mul(&[m1, a])
    }

    pub fn sub(&mut self, a: ExprId, b: ExprId) -> ExprId {
        let nb = self.neg(b);
        self.add(&[a, nb])
    }

    /// The canonical product of `factors`.
    pub fn mul(&mut self, factors: &[ExprId]) -> ExprId {
        let mut coefficient = Number::ONE;
        let mut powers: BTreeMap<ExprId, i64> = BTreeMap::new();
        let mut stack: Vec<ExprId> = factors.iter().rev().copied().collect();
        while let Some(f) = stack.pop() {
            match self.node(f).clone() {
                Node::Mul(inner) => stack.extend(inner.iter().rev().copied()),
                Node::Num(n) => coefficient = coefficient.mul(n),
                Node::Pow(b, k) => *powers.entry(b).or_insert(0) += k as i64,
                _ => *powers.entry(f).or_insert(0) += 1,
            }
        }
        if coefficient.is_zero() {
            return self.zero();
        }
        let mut out: Vec<ExprId> = Vec::with_capacity(powers.len() + 1);
        for (base, k) in powers {
            if k == 0 {
                continue;
            }
            let f = match i32::try_from(k) {
                Ok(1) => base,
                Ok(k) => self.pow_node(base, k),
                // An exponent beyond i32 cannot come from mechanics; keep it exact as a product.
                Err(_) => {
                    let half = self.pow_node(base, (k / 2) as i32);
                    let rest = self.pow_node(base, (k - 2 * (k / 2)) as i32);
                    self.mul(&[half, half, rest])
                }
            };
            match self.node(f).clone() {
                // pow_node may have folded to a number or a product; merge those properly.
                Node::Num(n) => coefficient = coefficient.mul(n),
                Node::Mul(inner) => {
                    for g in inner.iter() {
                        match self.as_number(*g) {
                            Some(n) => coefficient = coefficient.mul(n),
                            None => out.push(*g),
                        }
                    }
                }
                _ => out.push(f),
            }
        }
        out.sort_unstable();
        if coefficient.is_zero() {
            return self.zero();
        }
        if out.windows(2).any(|w| w[0] == w[1]) {
            // Two bases folded into the same factor (sqrt(x)^2 next to x): merge them.
            let c = self.num(coefficient);
            out.push(c);
            return self.mul(&out);
        }
        if !coefficient.is_one() && out.len() == 1 && matches!(self.node(out[0]), Node::Add(_)) {
            // A number times a sum distributes (2 (x + y) = 2x + 2y, −(x + y) = −x − y), so
            // that differences of angle sums cancel term by term.
            let terms: Vec<ExprId> = self.node(out[0]).children().to_vec();
            let c = self.num(coefficient);
            let scaled: Vec<ExprId> = terms.iter().map(|t| self.mul(&[c, *t])).collect();
            return self.add(&scaled);
        }
        if !coefficient.is_one() {
            out.insert(0, self.num(coefficient));
        }
        match out.len() {
            0 => self.one(),
            1 => out[0],
            _ => self.intern(Node::Mul(out.into_boxed_slice())),
        }
    }

    pub fn mul2(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.mul(&[a, b])
    }

    pub fn div(&mut self, a: ExprId, b: ExprId) -> ExprId {
        let inv = self.pow(b, -1);
        self.mul(&[a, inv])
    }

    /// `base ^ k` for an integer exponent.
    pub fn pow(&mut self, base: ExprId, k: i32) -> ExprId {
        let p = self.pow_node(base, k);
        // Route through `mul` so that a folded product is canonical.
        match self.node(p) {
            Node::Mul(_) => {
                let fs: Vec<ExprId> = self.node(p).children().to_vec();
                self.mul(&fs)
            }
            _ => p,
        }
    }

    fn pow_node(&mut self, base: ExprId, k: i32) -> ExprId {
        if k == 0 {
            return self.one();
        }
        if k == 1 {
            return base;
        }
        match self.node(base).clone() {
            Node::Num(n) => {
                if n.is_zero() && k < 0 {
                    // 1/0: keep the non-finite value visible; the emitters refuse it.
                    return self.num(Number::Float(f64::INFINITY));
                }
                self.num(n.powi(k))
            }
            Node::Pow(b, m) => match m.checked_mul(k) {
                Some(mk) => self.pow_node(b, mk),
                None => self.intern(Node::Pow(base, k)),
            },
            Node::Mul(fs) => {
                let parts: Vec<ExprId> = fs.iter().map(|f| self.pow_node(*f, k)).collect();
                self.mul(&parts)
            }
            // sqrt(x)^(2j) = x^j on the real domain where sqrt(x) is defined.
            Node::Sqrt(x) if k % 2 == 0 => self.pow_node(x, k / 2),
            // |x|^(2j) = x^(2j).
            Node::Abs(x) if k % 2 == 0 => self.pow_node(x, k),
            _ => self.intern(Node::Pow(base, k)),
        }
    }

    // ----- functions ----------------------------------------------------------------------

    /// Snaps a float within rounding of 0 or ±1 (sin and cos of multiples of π/2).
    fn snap(v: f64) -> Number {
        if v.abs() < 4.0 * f64::EPSILON {
            Number::ZERO
        } else if (v - 1.0).abs() < 4.0 * f64::EPSILON {
            Number::ONE
        } else if (v + 1.0).abs() < 4.0 * f64::EPSILON {
            Number::int(-1)
        } else {
            Number::from_f64(v)
        }
    }

    /// One of `a` and `-a`, the same for both: the one that does not read negative, or the
    /// smaller id when both (or neither) do. Returns whether it is `-a`.
    pub fn sign_normal(&mut self, a: ExprId) -> (ExprId, bool) {
        let na = self.neg(a);
        match (self.reads_negative(a), self.reads_negative(na)) {
            (true, false) => (na, true),
            (false, true) => (a, false),
            _ => {
                if na < a {
                    (na, true)
                } else {
                    (a, false)
                }
            }
        }
    }

    pub fn sin(&mut self, a: ExprId) -> ExprId {
        if let Some(n) = self.as_number(a) {
            return self.num(Self::snap(n.to_f64().sin()));
        }
        let (a, flipped) = self.sign_normal(a);
        let s = self.intern(Node::Sin(a));
        if flipped { self.neg(s) } else { s }
    }

    pub fn cos(&mut self, a: ExprId) -> ExprId {
        if let Some(n) = self.as_number(a) {
            return self.num(Self::snap(n.to_f64().cos()));
        }
        let (a, _) = self.sign_normal(a);
        self.intern(Node::Cos(a))
    }

    pub fn sqrt(&mut self, a: ExprId) -> ExprId {
        match self.node(a).clone() {
            Node::Num(Number::Rational(r)) if r.numer() >= 0 => {
                let (n, d) = (isqrt(r.numer()), isqrt(r.denom()));
                match (n, d) {
                    (Some(n), Some(d)) => match Rational::new(n, d) {
                        Some(q) => self.num(Number::Rational(q)),
                        None => self.num(Number::Float(r.to_f64().sqrt())),
                    },
                    _ => self.num(Number::Float(r.to_f64().sqrt())),
                }
            }
            Node::Num(n) => self.num(Number::Float(n.to_f64().sqrt())),
            Node::Pow(x, 2) => self.abs(x),
            _ => self.intern(Node::Sqrt(a)),
        }
    }

    pub fn abs(&mut self, a: ExprId) -> ExprId {
        match self.node(a).clone() {
            Node::Num(n) => {
                if n.is_negative() {
                    self.num(n.neg())
                } else {
                    a
                }
            }
            Node::Abs(_) | Node::Sqrt(_) => a,
            Node::Pow(_, k) if k % 2 == 0 => a,
            _ => {
                let (a, _) = self.sign_normal(a);
                self.intern(Node::Abs(a))
            }
        }
    }

    pub fn atan2(&mut self, y: ExprId, x: ExprId) -> ExprId {
        if let (Some(a), Some(b)) = (self.as_number(y), self.as_number(x)) {
            return self.num(Number::from_f64(a.to_f64().atan2(b.to_f64())));
        }
        self.intern(Node::Atan2([y, x]))
    }

    /// Rebuilds node `e` with new children, through the canonical constructors.
    pub fn rebuild(&mut self, e: ExprId, children: &[ExprId]) -> ExprId {
        match self.node(e).clone() {
            Node::Num(_) | Node::Sym(_) => e,
            Node::Add(_) => self.add(children),
            Node::Mul(_) => self.mul(children),
            Node::Pow(_, k) => self.pow(children[0], k),
            Node::Sin(_) => self.sin(children[0]),
            Node::Cos(_) => self.cos(children[0]),
            Node::Sqrt(_) => self.sqrt(children[0]),
            Node::Abs(_) => self.abs(children[0]),
            Node::Atan2(_) => self.atan2(children[0], children[1]),
        }
    }

    /// Replaces every occurrence of the keys of `map` (usually symbols) by their values.
    pub fn substitute(&mut self, e: ExprId, map: &HashMap<ExprId, ExprId>) -> ExprId {
        let mut done: HashMap<ExprId, ExprId> = HashMap::new();
        for n in self.reachable(&[e]) {
            let r = if let Some(&v) = map.get(&n) {
                v
            } else {
                let kids: Vec<ExprId> = self.node(n).children().to_vec();
                if kids.is_empty() {
                    n
                } else {
                    let new: Vec<ExprId> = kids.iter().map(|k| done[k]).collect();
                    if new == kids {
                        n
                    } else {
                        self.rebuild(n, &new)
                    }
                }
            };
            done.insert(n, r);
        }
        done[&e]
    }
}

fn isqrt(n: i128) -> Option<i128> {
    if n < 0 {
        return None;
    }
    let r = (n as f64).sqrt().round() as i128;
    (r.max(0) - 1..=r + 1).find(|c| *c >= 0 && c.checked_mul(*c) == Some(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interning_gives_one_id_per_structure() {
        let mut a = Arena::new();
        let x = a.var("x", SymbolKind::Other);
        let y = a.var("y", SymbolKind::Other);
        let s1 = a.add(&[x, y]);
        let s2 = a.add(&[y, x]);
        assert_eq!(s1, s2);
        let two = a.int(2);
        let xx = a.add(&[x, x]);
        assert_eq!(xx, a.mul(&[two, x]));
        let p = a.mul(&[x, x, y]);
        let x2 = a.pow(x, 2);
        assert_eq!(p, a.mul(&[y, x2]));
    }

    #[test]
    fn like_terms_cancel() {
        let mut a = Arena::new();
        let x = a.var("x", SymbolKind::Other);
        let z = a.sub(x, x);
        assert!(a.is_zero(z));
        let inv = a.pow(x, -1);
        let one = a.mul(&[x, inv]);
        assert!(a.is_one(one));
    }

    #[test]
    fn trig_signs_are_canonical() {
        let mut a = Arena::new();
        let x = a.var("x", SymbolKind::Other);
        let nx = a.neg(x);
        let c1 = a.cos(nx);
        assert_eq!(c1, a.cos(x));
        let s = a.sin(nx);
        let sx = a.sin(x);
        assert_eq!(s, a.neg(sx));
    }

    #[test]
    fn sqrt_folds_perfect_squares() {
        let mut a = Arena::new();
        let n = a.rational(9, 4);
        let r = a.sqrt(n);
        assert_eq!(
            a.as_number(r),
            Some(Number::Rational(Rational::new(3, 2).unwrap()))
        );
    }
}

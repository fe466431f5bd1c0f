//! Common-subexpression elimination into SSA. Hash-consing already shares every repeated
//! subexpression as one node; CSE decides which shared nodes become `let` temporaries (those used
//! more than once, every trig call and square root, and any node whose inline depth would exceed
//! [`MAX_INLINE_DEPTH`]), orders them topologically, and counts the operations of the result.

use super::arena::{Arena, ExprId, Node};
use std::collections::HashMap;

/// No statement of the emitted code nests deeper than this.
pub const MAX_INLINE_DEPTH: usize = 24;

/// Operation counts of straight-line code.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OpCounts {
    pub adds: usize,
    pub muls: usize,
    pub divs: usize,
    pub trig: usize,
    pub sqrts: usize,
}

impl OpCounts {
    pub fn total(&self) -> usize {
        self.adds + self.muls + self.divs + self.trig + self.sqrts
    }

    pub fn plus(self, o: OpCounts) -> OpCounts {
        OpCounts {
            adds: self.adds + o.adds,
            muls: self.muls + o.muls,
            divs: self.divs + o.divs,
            trig: self.trig + o.trig,
            sqrts: self.sqrts + o.sqrts,
        }
    }
}

impl std::fmt::Display for OpCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} add, {} mul, {} div, {} trig, {} sqrt",
            self.adds, self.muls, self.divs, self.trig, self.sqrts
        )
    }
}

/// Straight-line code: temporaries in evaluation order, then the outputs.
#[derive(Debug, Clone)]
pub struct Ssa {
    /// Nodes bound to `let` temporaries, in a valid evaluation order.
    pub temps: Vec<ExprId>,
    /// The roots, in the order given.
    pub outputs: Vec<ExprId>,
    pub counts: OpCounts,
}

impl Ssa {
    /// True when `e` is bound to a temporary.
    pub fn temp_index(&self) -> HashMap<ExprId, usize> {
        self.temps
            .iter()
            .enumerate()
            .map(|(i, e)| (*e, i))
            .collect()
    }
}

/// The operations one node costs when printed with its children as operands.
pub fn node_cost(arena: &Arena, e: ExprId) -> OpCounts {
    node_cost_with(arena, e, &|_| false)
}

/// [`node_cost`] when the nodes for which `named` holds are bound to temporaries: a reciprocal
/// bound to a name (`let t = 1.0 / x;`) is a factor like any other where it is used, so the one
/// division is counted once, where the temporary is computed.
pub fn node_cost_with(arena: &Arena, e: ExprId, named: &dyn Fn(ExprId) -> bool) -> OpCounts {
    let mut c = OpCounts::default();
    match arena.node(e) {
        Node::Num(_) | Node::Sym(_) | Node::Abs(_) => {}
        Node::Add(ts) => c.adds = ts.len() - 1,
        Node::Mul(fs) => {
            let coefficient = arena.as_number(fs[0]).is_some();
            let mut numer = 0usize;
            let mut denom_muls = 0usize;
            let mut has_denom = false;
            for f in fs.iter().skip(usize::from(coefficient)) {
                match arena.node(*f) {
                    Node::Pow(_, k) if *k < 0 && !named(*f) => {
                        if has_denom {
                            denom_muls += 1;
                        }
                        has_denom = true;
                    }
                    _ => numer += 1,
                }
            }
            // A coefficient of ±1 is free (a sign); others are one multiplication.
            let coef_mul = coefficient
                && arena
                    .as_number(fs[0])
                    .is_some_and(|n| !(n.is_one() || n.neg().is_one()));
            c.muls = (numer + usize::from(coef_mul)).saturating_sub(1) + denom_muls;
            c.divs = usize::from(has_denom);
        }
        Node::Pow(_, k) => {
            let m = k.unsigned_abs() as usize;
            c.muls = m.saturating_sub(1);
            if *k < 0 {
                c.divs = 1;
            }
        }
        Node::Sin(_) | Node::Cos(_) | Node::Atan2(_) => c.trig = 1,
        Node::Sqrt(_) => c.sqrts = 1,
    }
    c
}

impl Arena {
    /// Eliminates common subexpressions of `roots` into SSA.
    pub fn cse(&self, roots: &[ExprId]) -> Ssa {
        self.cse_with(roots, &std::collections::HashSet::new())
    }

    /// [`Arena::cse`] where the nodes of `known` are already bound to names (by an earlier
    /// stage of the same function): they are leaves here, neither recomputed nor counted.
    pub fn cse_with(&self, roots: &[ExprId], known: &std::collections::HashSet<ExprId>) -> Ssa {
        let order = self.reachable_until(roots, known);
        let mut uses: HashMap<ExprId, usize> = HashMap::new();
        for &n in &order {
            if known.contains(&n) {
                continue;
            }
            for c in self.node(n).children() {
                *uses.entry(*c).or_insert(0) += 1;
            }
        }
        for r in roots {
            *uses.entry(*r).or_insert(0) += 1;
        }
        let leaf =
            |e: ExprId| known.contains(&e) || matches!(self.node(e), Node::Num(_) | Node::Sym(_));
        let mut depth: HashMap<ExprId, usize> = HashMap::new();
        let mut temps = Vec::new();
        for &n in &order {
            if leaf(n) {
                depth.insert(n, 0);
                continue;
            }
            let d = 1 + self
                .node(n)
                .children()
                .iter()
                .map(|c| depth[c])
                .max()
                .unwrap_or(0);
            let shared = uses.get(&n).copied().unwrap_or(0) > 1;
            let call = matches!(
                self.node(n),
                Node::Sin(_) | Node::Cos(_) | Node::Sqrt(_) | Node::Atan2(_)
            );
            if shared || call || d > MAX_INLINE_DEPTH {
                temps.push(n);
                depth.insert(n, 0);
            } else {
                depth.insert(n, d);
            }
        }
        // Temporaries of this stage and values bound by earlier ones are both names here.
        let named: std::collections::HashSet<ExprId> =
            temps.iter().chain(known.iter()).copied().collect();
        let is_named = |e: ExprId| named.contains(&e);
        let mut counts = OpCounts::default();
        for &n in &order {
            if !leaf(n) {
                counts = counts.plus(node_cost_with(self, n, &is_named));
            }
        }
        Ssa {
            temps,
            outputs: roots.to_vec(),
            counts,
        }
    }
}

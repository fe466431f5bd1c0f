//! Simplification for readable mechanics: products are multiplied out and products of sines and
//! cosines are turned into sines and cosines of sums and differences of their arguments
//! (cos a cos b = ½[cos(a−b) + cos(a+b)], and so on). In that form a sum collects like terms by
//! itself: sin² + cos² = 1 falls out, and `C1 C13 + S1 S13` becomes `C3`, so mass-matrix entries of
//! a linkage come out in the relative angles the paper writes.
//!
//! Invariant of an expanded expression: a sum of monomials, each monomial with at most one trig
//! factor (a `Sin` or `Cos` to the first power). Negative powers (denominators) are not expanded.

use super::arena::{Arena, ExprId, Node};

/// The most terms one multiplication step of an expansion may form, and a tenth of the most one
/// product may form over all its steps (products of sums with more stay factored). The shipped
/// specs' largest step forms a few hundred.
pub const EXPANSION_BUDGET: usize = 20_000;

impl Arena {
    /// The expanded, trig-linearised form of `e` (memoised).
    pub fn expand(&mut self, e: ExprId) -> ExprId {
        if self.keep_factored {
            return e;
        }
        if let Some(&x) = self.expand_memo.get(&e) {
            return x;
        }
        for n in self.reachable(&[e]) {
            if self.expand_memo.contains_key(&n) {
                continue;
            }
            let x = self.expand_node(n);
            self.expand_memo.insert(n, x);
            // The expanded form is its own expansion.
            self.expand_memo.entry(x).or_insert(x);
        }
        self.expand_memo[&e]
    }

    fn expand_node(&mut self, n: ExprId) -> ExprId {
        let kids: Vec<ExprId> = self
            .node(n)
            .children()
            .iter()
            .map(|c| self.expand_memo[c])
            .collect();
        match self.node(n).clone() {
            Node::Num(_) | Node::Sym(_) => n,
            Node::Add(_) => self.add(&kids),
            Node::Mul(_) => self.expand_product(&kids),
            Node::Pow(_, k) if k > 1 => {
                let base = kids[0];
                let factors = vec![base; k as usize];
                self.expand_product(&factors)
            }
            _ => self.rebuild(n, &kids),
        }
    }

    /// Terms of an expanded expression.
    fn terms_of(&self, e: ExprId) -> Vec<ExprId> {
        match self.node(e) {
            Node::Add(ts) => ts.to_vec(),
            _ => vec![e],
        }
    }

    /// Multiplies expanded factors out into an expanded sum.
    fn expand_product(&mut self, factors: &[ExprId]) -> ExprId {
        let mut acc: Vec<ExprId> = vec![self.one()];
        let mut work = 0usize;
        for (i, &f) in factors.iter().enumerate() {
            let fts = self.terms_of(f);
            // Beyond the budget the rest of the product stays factored: the value is the same,
            // only not multiplied out (a spec's `((a + b)^60)^60` must not take minutes and
            // gigabytes to read).
            let step = acc.len().saturating_mul(fts.len());
            work = work.saturating_add(step);
            if step > EXPANSION_BUDGET || work > 10 * EXPANSION_BUDGET {
                let mut rest = vec![self.add(&acc)];
                rest.extend_from_slice(&factors[i..]);
                return self.mul(&rest);
            }
            let mut next = Vec::with_capacity(acc.len() * fts.len());
            for &a in &acc {
                for &b in &fts {
                    next.extend(self.multiply_monomials(a, b));
                }
            }
            // Collect as we go so that cancellations keep the intermediate small.
            let s = self.add(&next);
            acc = self.terms_of(s);
        }
        self.add(&acc)
    }

    /// Splits a monomial into its trig factor (if any) and the rest.
    fn split_trig(&mut self, m: ExprId) -> (Option<ExprId>, ExprId) {
        match self.node(m).clone() {
            Node::Sin(_) | Node::Cos(_) => (Some(m), self.one()),
            Node::Mul(fs) => {
                let pos = fs
                    .iter()
                    .position(|f| matches!(self.node(*f), Node::Sin(_) | Node::Cos(_)));
                match pos {
                    Some(i) => {
                        let rest: Vec<ExprId> = fs
                            .iter()
                            .enumerate()
                            .filter(|(j, _)| *j != i)
                            .map(|(_, f)| *f)
                            .collect();
                        let r = self.mul(&rest);
                        (Some(fs[i]), r)
                    }
                    None => (None, m),
                }
            }
            _ => (None, m),
        }
    }

    /// The product of two monomials as a list of monomials, linearising trig products.
    fn multiply_monomials(&mut self, a: ExprId, b: ExprId) -> Vec<ExprId> {
        let (ta, ra) = self.split_trig(a);
        let (tb, rb) = self.split_trig(b);
        let rest = self.mul(&[ra, rb]);
        match (ta, tb) {
            (None, None) => vec![rest],
            (Some(t), None) | (None, Some(t)) => vec![self.mul(&[rest, t])],
            (Some(x), Some(y)) => {
                let half = self.rational(1, 2);
                let mhalf = self.rational(-1, 2);
                let (nx, ny) = (self.node(x).clone(), self.node(y).clone());
                let (u, v) = (nx.children()[0], ny.children()[0]);
                let diff = self.sub(u, v);
                let sum = self.add2(u, v);
                let parts: Vec<(ExprId, ExprId)> = match (nx, ny) {
                    // cos u cos v = ½ cos(u−v) + ½ cos(u+v)
                    (Node::Cos(_), Node::Cos(_)) => {
                        vec![(half, self.cos(diff)), (half, self.cos(sum))]
                    }
                    // sin u sin v = ½ cos(u−v) − ½ cos(u+v)
                    (Node::Sin(_), Node::Sin(_)) => {
                        vec![(half, self.cos(diff)), (mhalf, self.cos(sum))]
                    }
                    // sin u cos v = ½ sin(u+v) + ½ sin(u−v)
                    (Node::Sin(_), Node::Cos(_)) => {
                        vec![(half, self.sin(sum)), (half, self.sin(diff))]
                    }
                    // cos u sin v = ½ sin(u+v) − ½ sin(u−v)
                    _ => vec![(half, self.sin(sum)), (mhalf, self.sin(diff))],
                };
                parts
                    .into_iter()
                    .map(|(c, t)| self.mul(&[c, rest, t]))
                    .collect()
            }
        }
    }
}

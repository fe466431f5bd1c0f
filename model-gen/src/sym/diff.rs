//! Symbolic derivatives, memoised per (node, symbol) in the arena, so the many partial derivatives
//! a Lagrangian needs (∂K/∂q̇, ∂M/∂q, ∂Φ/∂q) share their work. Computed bottom-up in ascending id
//! order: no recursion.

use super::arena::{Arena, ExprId, Node, SymbolId};

impl Arena {
    /// ∂e/∂s.
    pub fn diff(&mut self, e: ExprId, s: SymbolId) -> ExprId {
        if let Some(&d) = self.diff_memo.get(&(e, s)) {
            return d;
        }
        for n in self.reachable(&[e]) {
            if self.diff_memo.contains_key(&(n, s)) {
                continue;
            }
            let d = self.diff_node(n, s);
            self.diff_memo.insert((n, s), d);
        }
        self.diff_memo[&(e, s)]
    }

    /// The derivative of one node, its children's derivatives already memoised.
    fn diff_node(&mut self, n: ExprId, s: SymbolId) -> ExprId {
        let d = |arena: &Arena, c: ExprId| arena.diff_memo[&(c, s)];
        match self.node(n).clone() {
            Node::Num(_) => self.zero(),
            Node::Sym(t) => {
                if t == s {
                    self.one()
                } else {
                    self.zero()
                }
            }
            Node::Add(ts) => {
                let ds: Vec<ExprId> = ts.iter().map(|t| d(self, *t)).collect();
                self.add(&ds)
            }
            Node::Mul(fs) => {
                let mut terms = Vec::new();
                for i in 0..fs.len() {
                    let di = d(self, fs[i]);
                    if self.is_zero(di) {
                        continue;
                    }
                    let mut prod: Vec<ExprId> = Vec::with_capacity(fs.len());
                    prod.push(di);
                    prod.extend(
                        fs.iter()
                            .enumerate()
                            .filter(|(j, _)| *j != i)
                            .map(|(_, f)| *f),
                    );
                    terms.push(self.mul(&prod));
                }
                self.add(&terms)
            }
            Node::Pow(b, k) => {
                let db = d(self, b);
                if self.is_zero(db) {
                    return self.zero();
                }
                let kk = self.int(k as i64);
                let p = self.pow(b, k - 1);
                self.mul(&[kk, p, db])
            }
            Node::Sin(a) => {
                let da = d(self, a);
                if self.is_zero(da) {
                    return self.zero();
                }
                let c = self.cos(a);
                self.mul(&[c, da])
            }
            Node::Cos(a) => {
                let da = d(self, a);
                if self.is_zero(da) {
                    return self.zero();
                }
                let sn = self.sin(a);
                let m1 = self.int(-1);
                self.mul(&[m1, sn, da])
            }
            Node::Sqrt(a) => {
                let da = d(self, a);
                if self.is_zero(da) {
                    return self.zero();
                }
                let half = self.rational(1, 2);
                let inv = self.pow(n, -1);
                self.mul(&[half, inv, da])
            }
            Node::Abs(a) => {
                let da = d(self, a);
                if self.is_zero(da) {
                    return self.zero();
                }
                // d|a| = sign(a) da = a / |a| da, away from a = 0.
                let inv = self.pow(n, -1);
                self.mul(&[a, inv, da])
            }
            Node::Atan2([y, x]) => {
                let (dy, dx) = (d(self, y), d(self, x));
                if self.is_zero(dy) && self.is_zero(dx) {
                    return self.zero();
                }
                let xdy = self.mul(&[x, dy]);
                let ydx = self.mul(&[y, dx]);
                let num = self.sub(xdy, ydx);
                let x2 = self.pow(x, 2);
                let y2 = self.pow(y, 2);
                let r2 = self.add(&[x2, y2]);
                self.div(num, r2)
            }
        }
    }

    /// The total time derivative `Σ ∂e/∂q_i q̇_i + Σ ∂e/∂q̇_i q̈_i` for the given
    /// (coordinate, velocity, acceleration) symbol triples.
    pub fn time_derivative(
        &mut self,
        e: ExprId,
        chain: &[(SymbolId, SymbolId, SymbolId)],
    ) -> ExprId {
        let mut terms = Vec::new();
        for &(q, qd, qdd) in chain {
            let dq = self.diff(e, q);
            if !self.is_zero(dq) {
                let v = self.sym(qd);
                terms.push(self.mul(&[dq, v]));
            }
            let dqd = self.diff(e, qd);
            if !self.is_zero(dqd) {
                let a = self.sym(qdd);
                terms.push(self.mul(&[dqd, a]));
            }
        }
        self.add(&terms)
    }
}

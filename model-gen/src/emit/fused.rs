//! The reduction onto the actuated coordinates in closed form, as one expression DAG per
//! emitted function: S = [I; −Φ_p⁻¹ Φ_a] and Ṡq̇_a from the adjugate and determinant of each
//! loop step's passive block (one division per block; the determinant is that loop's
//! parallel-singularity measure), then M_r = SᵀMS, h_r = Sᵀ(M Ṡq̇_a + C q̇ + G) and the rest with
//! structural zeros dropped by the engine. Hash-consing shares every repeated subexpression, and
//! the emitter's CSE turns the DAG into straight-line code with one sine and cosine per angle —
//! no separate calls, no numeric elimination, no dense products with zeros.
//!
//! The passive block is solved block by block in loop-step order: a step's equations involve
//! only its own and earlier steps' unknowns (the loop planner solves them in that order), so Φ_p
//! is block lower triangular. Closed form is used while every block has at most
//! [`MAX_CLOSED_FORM`] unknowns and the structure holds; otherwise [`Reduction::build`] returns
//! `None` and the emitter keeps the kernel's numeric factorisation.

use super::lower::Lowering;
use crate::mechanics::{Model, rnea};
use crate::sym::{Arena, ExprId};
use std::collections::HashMap;

/// The largest passive block (and reduced mass matrix) inverted in closed form. A 3×3 adjugate
/// costs 9 cofactors of 2 products each; beyond that a fixed-size elimination is cheaper.
pub const MAX_CLOSED_FORM: usize = 3;

/// A square block and how to check it: its determinant and Σ entries² (the scale the
/// determinant is compared with, so that the check is independent of units).
#[derive(Debug, Clone)]
pub struct Pivot {
    pub det: ExprId,
    pub frobenius_sq: ExprId,
    pub size: usize,
}

/// How the generalized forces M q̈ + C q̇ + G are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForceForm {
    /// From the Lagrangian's M, C and G (folded constants make this the cheapest for small
    /// closed chains such as the paper's five-bar).
    Lagrange,
    /// Newton–Euler with world-frame vectors (cheap for planar chains, where world angles are
    /// named sums).
    NewtonEulerWorld,
    /// Newton–Euler in each body's own frame (cheap for spatial chains).
    NewtonEulerLocal,
}

/// The closed-form reduction of one model, over the lowered arena.
pub struct Reduction {
    /// S, N × NA.
    pub s: Vec<Vec<ExprId>>,
    /// q̇ = S q̇_a (in terms of q and the actuated velocity symbols).
    pub qd: Vec<ExprId>,
    /// Ṡ q̇_a.
    pub sqd: Vec<ExprId>,
    /// One pivot per loop step.
    pub pivots: Vec<Pivot>,
    /// Lowered M, C q̇ and G at q̇ = S q̇_a.
    pub mass: Vec<Vec<ExprId>>,
    pub coriolis_qd: Vec<ExprId>,
    pub gravity: Vec<ExprId>,
    /// Lowered drive inertia (on M's diagonal) and joint friction at q̇ = S q̇_a.
    pub drive_inertia: Vec<ExprId>,
    pub friction: Vec<ExprId>,
    /// Lowered Φ_q, and the loop steps as (closure rows, unknown columns).
    jac: Vec<Vec<ExprId>>,
    steps: Vec<(Vec<usize>, Vec<usize>)>,
    inverses: Vec<ExprId>,
    /// Substitution of the passive velocity symbols by their expressions.
    velocity: HashMap<ExprId, ExprId>,
    /// M q̈ + C q̇ + G by the recursive Newton–Euler pass, lowered, over the velocity and
    /// acceleration symbols of every coordinate; and those acceleration symbols.
    /// How [`Reduction::forces`] computes M q̈ + C q̇ + G: whichever costs fewer operations
    /// for this spec.
    pub forces_by: ForceForm,
}

/// det and adjugate of a k × k block (k ≤ 3).
fn det_adj(a: &mut Arena, b: &[Vec<ExprId>]) -> (ExprId, Vec<Vec<ExprId>>) {
    match b.len() {
        1 => (b[0][0], vec![vec![a.one()]]),
        2 => {
            let (p, q, r, s) = (b[0][0], b[0][1], b[1][0], b[1][1]);
            let ps = a.mul2(p, s);
            let qr = a.mul2(q, r);
            let det = a.sub(ps, qr);
            let (nq, nr) = (a.neg(q), a.neg(r));
            (det, vec![vec![s, nq], vec![nr, p]])
        }
        _ => {
            // Cofactor C_ij = (−1)^(i+j) det(minor_ij); adj = Cᵀ.
            let mut cof = vec![vec![a.zero(); 3]; 3];
            for (i, row) in cof.iter_mut().enumerate() {
                for (j, c) in row.iter_mut().enumerate() {
                    let rs: Vec<usize> = (0..3).filter(|r| *r != i).collect();
                    let cs: Vec<usize> = (0..3).filter(|k| *k != j).collect();
                    let x = a.mul2(b[rs[0]][cs[0]], b[rs[1]][cs[1]]);
                    let y = a.mul2(b[rs[0]][cs[1]], b[rs[1]][cs[0]]);
                    let m = a.sub(x, y);
                    *c = if (i + j) % 2 == 0 { m } else { a.neg(m) };
                }
            }
            let terms: Vec<ExprId> = (0..3).map(|j| a.mul2(b[0][j], cof[0][j])).collect();
            let det = a.add(&terms);
            let adj = (0..3)
                .map(|i| (0..3).map(|j| cof[j][i]).collect())
                .collect();
            (det, adj)
        }
    }
}

fn frobenius_sq(a: &mut Arena, b: &[Vec<ExprId>]) -> ExprId {
    let squares: Vec<ExprId> = b.iter().flatten().map(|e| a.pow(*e, 2)).collect();
    a.add(&squares)
}

/// Σ_k m[i][k] v[k].
fn mat_vec(a: &mut Arena, m: &[Vec<ExprId>], v: &[ExprId]) -> Vec<ExprId> {
    m.iter()
        .map(|row| {
            let terms: Vec<ExprId> = row.iter().zip(v).map(|(x, y)| a.mul2(*x, *y)).collect();
            a.add(&terms)
        })
        .collect()
}

impl Reduction {
    /// The closed-form reduction, or `None` where the numeric factorisation is kept.
    pub fn build(model: &Model, low: &mut Lowering) -> Option<Reduction> {
        let n = model.n();
        let na = model.na();
        // Loop steps: closure rows and unknown columns, in solve order.
        let mut steps = Vec::new();
        let mut labels = Vec::new();
        for step in &model.loops {
            let names: Vec<String> = step
                .closures()
                .iter()
                .map(|c| model.linkage.closures[*c].name.to_lowercase())
                .collect();
            labels.push(format!("det_{}", names.join("_")));
            let rows = step.rows(&model.closures.rows);
            let mut cols = step.unknowns();
            cols.sort_unstable();
            if rows.len() != cols.len() || rows.len() > MAX_CLOSED_FORM {
                return None;
            }
            steps.push((rows, cols));
        }
        let jac: Vec<Vec<ExprId>> = model
            .closures
            .jacobian
            .iter()
            .map(|row| row.iter().map(|e| low.lower(*e)).collect())
            .collect();
        // Block lower triangular: a step's rows do not involve later steps' unknowns.
        for (k, (rows, _)) in steps.iter().enumerate() {
            for (_, later) in &steps[k + 1..] {
                if rows
                    .iter()
                    .any(|r| later.iter().any(|c| !low.arena.is_zero(jac[*r][*c])))
                {
                    return None;
                }
            }
        }
        let covered: usize = steps.iter().map(|(_, c)| c.len()).sum();
        if covered != n - na || jac.len() != n - na {
            return None;
        }
        let mut pivots = Vec::new();
        let mut inverses = Vec::new();
        let mut adjugates = Vec::new();
        for ((rows, cols), label) in steps.iter().zip(&labels) {
            let block: Vec<Vec<ExprId>> = rows
                .iter()
                .map(|r| cols.iter().map(|c| jac[*r][*c]).collect())
                .collect();
            let (det, adj) = det_adj(&mut low.arena, &block);
            // Named: the loop's determinant is read by the inverse and by the pivot check.
            let det = low.define(label, det);
            // The scale from the model's own (unlowered) entries, expanded so that sin² + cos²
            // = 1 falls out: for a 2R dyad it is a constant, r1² + r2².
            let raw: Vec<Vec<ExprId>> = rows
                .iter()
                .map(|r| {
                    cols.iter()
                        .map(|c| model.closures.jacobian[*r][*c])
                        .collect()
                })
                .collect();
            let frob_raw = frobenius_sq(&mut low.arena, &raw);
            let frob_expanded = low.arena.expand(frob_raw);
            let frob = low.lower(frob_expanded);
            let a = &mut low.arena;
            inverses.push(a.pow(det, -1));
            adjugates.push(adj);
            pivots.push(Pivot {
                det,
                frobenius_sq: frob,
                size: rows.len(),
            });
        }
        let mut r = Reduction {
            s: Vec::new(),
            qd: Vec::new(),
            sqd: Vec::new(),
            pivots,
            mass: Vec::new(),
            coriolis_qd: Vec::new(),
            gravity: Vec::new(),
            drive_inertia: Vec::new(),
            friction: Vec::new(),
            jac,
            steps,
            inverses,
            velocity: HashMap::new(),
            forces_by: ForceForm::Lagrange,
        };
        // S: identity on the actuated rows, Φ_p X = −Φ_a for the passive ones.
        let mut s = vec![vec![low.arena.zero(); na]; n];
        for (i, row) in s.iter_mut().enumerate().take(na) {
            row[i] = low.arena.one();
        }
        // Column by column: `c` indexes the Jacobian's columns and S's alike.
        #[allow(clippy::needless_range_loop)]
        for c in 0..na {
            let rhs: Vec<ExprId> = (0..r.jac.len())
                .map(|row| low.arena.neg(r.jac[row][c]))
                .collect();
            let x = r.forward_solve(&mut low.arena, &adjugates, &rhs);
            for (u, v) in x {
                // Named: ∂q̇_u/∂q̇_c, used wherever S is.
                let label = format!(
                    "d{}_d{}",
                    model.coordinates[u].name.to_lowercase(),
                    model.coordinates[c].name.to_lowercase()
                );
                s[u][c] = low.define(&label, v);
            }
        }
        let qd_a: Vec<ExprId> = model.coordinates[..na]
            .iter()
            .map(|c| low.arena.sym(c.qd))
            .collect();
        let qd = mat_vec(&mut low.arena, &s, &qd_a);
        for (c, v) in model.coordinates.iter().zip(&qd).skip(na) {
            let sym = low.arena.sym(c.qd);
            r.velocity.insert(sym, *v);
        }
        // Ṡq̇_a: Φ_p q̈_p = −Φ̇_q q̇ at q̇ = S q̇_a.
        let bias: Vec<ExprId> = model
            .closures
            .bias
            .iter()
            .map(|e| {
                let l = low.lower(*e);
                let b = r.at_velocity(&mut low.arena, l);
                low.arena.neg(b)
            })
            .collect();
        let mut sqd = vec![low.arena.zero(); n];
        for (u, v) in r.forward_solve(&mut low.arena, &adjugates, &bias) {
            let label = format!("{}_ddot_bias", model.coordinates[u].name.to_lowercase());
            sqd[u] = low.define(&label, v);
        }
        // M, C q̇, G.
        let mass: Vec<Vec<ExprId>> = model
            .dynamics
            .mass_matrix
            .iter()
            .map(|row| row.iter().map(|e| low.lower(*e)).collect())
            .collect();
        let coriolis: Vec<Vec<ExprId>> = model
            .dynamics
            .coriolis
            .iter()
            .map(|row| row.iter().map(|e| low.lower(*e)).collect())
            .collect();
        let qd_all: Vec<ExprId> = model
            .coordinates
            .iter()
            .map(|c| low.arena.sym(c.qd))
            .collect();
        let cqd_tree = mat_vec(&mut low.arena, &coriolis, &qd_all);
        r.coriolis_qd = cqd_tree
            .iter()
            .map(|e| r.at_velocity(&mut low.arena, *e))
            .collect();
        r.gravity = model
            .dynamics
            .gravity
            .iter()
            .map(|e| low.lower(*e))
            .collect();
        r.drive_inertia = model
            .dynamics
            .drive_inertia
            .iter()
            .map(|e| low.lower(*e))
            .collect();
        r.friction = model
            .dynamics
            .friction
            .iter()
            .map(|e| {
                let l = low.lower(*e);
                r.at_velocity(&mut low.arena, l)
            })
            .collect();
        r.mass = mass;
        r.qd = qd;
        // The folded Lagrangian terms of a small closed chain can be cheaper than the
        // recursion (the paper's five-bar); for serial chains the recursion wins by far.
        // Measure both on τ at the acceleration symbols and keep the cheaper.
        let qdd_syms: Vec<ExprId> = model
            .coordinates
            .iter()
            .map(|c| low.arena.sym(c.qdd))
            .collect();
        let mut best = (usize::MAX, ForceForm::Lagrange);
        for form in [
            ForceForm::Lagrange,
            ForceForm::NewtonEulerWorld,
            ForceForm::NewtonEulerLocal,
        ] {
            r.forces_by = form;
            let tau = r.forces(low, model, &qdd_syms);
            let cost = total_cost(low, &tau);
            if cost < best.0 {
                best = (cost, form);
            }
        }
        r.forces_by = best.1;
        r.s = s;
        r.sqd = sqd;
        Some(r)
    }

    /// `e` with the passive velocities replaced by their expressions in q̇_a.
    pub fn at_velocity(&self, a: &mut Arena, e: ExprId) -> ExprId {
        if self.velocity.is_empty() {
            e
        } else {
            a.substitute(e, &self.velocity)
        }
    }

    /// Φ_p x = rhs by forward substitution over the loop steps: (unknown, value) pairs.
    fn forward_solve(
        &self,
        a: &mut Arena,
        adjugates: &[Vec<Vec<ExprId>>],
        rhs: &[ExprId],
    ) -> Vec<(usize, ExprId)> {
        let mut x: HashMap<usize, ExprId> = HashMap::new();
        for (k, (rows, cols)) in self.steps.iter().enumerate() {
            // What this step's equations still need once the earlier unknowns are known.
            let local: Vec<ExprId> = rows
                .iter()
                .map(|r| {
                    let mut terms = vec![rhs[*r]];
                    for (_, earlier) in &self.steps[..k] {
                        for c in earlier {
                            let t = a.mul2(self.jac[*r][*c], x[c]);
                            terms.push(a.neg(t));
                        }
                    }
                    a.add(&terms)
                })
                .collect();
            let adj_rhs = mat_vec(a, &adjugates[k], &local);
            for (i, c) in cols.iter().enumerate() {
                let v = a.mul2(adj_rhs[i], self.inverses[k]);
                x.insert(*c, v);
            }
        }
        let mut out: Vec<(usize, ExprId)> = x.into_iter().collect();
        out.sort_unstable();
        out
    }

    /// Φ_pᵀ λ = f_p by back substitution over the loop steps (Φ_pᵀ is block upper
    /// triangular): λ in closure-row order. `f` is indexed by coordinate.
    pub fn transpose_solve(&self, a: &mut Arena, model: &Model, f: &[ExprId]) -> Vec<ExprId> {
        let mut lambda: HashMap<usize, ExprId> = HashMap::new();
        for k in (0..self.steps.len()).rev() {
            let (rows, cols) = &self.steps[k];
            // Bᵀ λ_k = f_k − Σ_{later j} (J_{j,k})ᵀ λ_j.
            let local: Vec<ExprId> = cols
                .iter()
                .map(|c| {
                    let mut terms = vec![f[*c]];
                    for (later_rows, _) in &self.steps[k + 1..] {
                        for r in later_rows {
                            let t = a.mul2(self.jac[*r][*c], lambda[r]);
                            terms.push(a.neg(t));
                        }
                    }
                    a.add(&terms)
                })
                .collect();
            // (Bᵀ)⁻¹ = adj(B)ᵀ / det B.
            let block: Vec<Vec<ExprId>> = rows
                .iter()
                .map(|r| cols.iter().map(|c| self.jac[*r][*c]).collect())
                .collect();
            let (_, adj) = det_adj(a, &block);
            let adj_t: Vec<Vec<ExprId>> = (0..adj.len())
                .map(|i| (0..adj.len()).map(|j| adj[j][i]).collect())
                .collect();
            let v = mat_vec(a, &adj_t, &local);
            for (i, r) in rows.iter().enumerate() {
                let x = a.mul2(v[i], self.inverses[k]);
                lambda.insert(*r, x);
            }
        }
        (0..model.nc())
            .map(|r| lambda.get(&r).copied().unwrap_or_else(|| a.zero()))
            .collect()
    }

    /// M_r = SᵀMS.
    pub fn reduced_mass(&self, a: &mut Arena) -> Vec<Vec<ExprId>> {
        let na = self.s.first().map_or(0, Vec::len);
        let ms: Vec<Vec<ExprId>> = self
            .mass
            .iter()
            .map(|row| {
                (0..na)
                    .map(|j| {
                        let t: Vec<ExprId> = row
                            .iter()
                            .zip(&self.s)
                            .map(|(m, s)| a.mul2(*m, s[j]))
                            .collect();
                        a.add(&t)
                    })
                    .collect()
            })
            .collect();
        (0..na)
            .map(|i| {
                (0..na)
                    .map(|j| {
                        let t: Vec<ExprId> = self
                            .s
                            .iter()
                            .zip(&ms)
                            .map(|(s, m)| a.mul2(s[i], m[j]))
                            .collect();
                        a.add(&t)
                    })
                    .collect()
            })
            .collect()
    }

    /// Sᵀ v.
    pub fn project(&self, a: &mut Arena, v: &[ExprId]) -> Vec<ExprId> {
        let na = self.s.first().map_or(0, Vec::len);
        (0..na)
            .map(|i| {
                let t: Vec<ExprId> = self
                    .s
                    .iter()
                    .zip(v)
                    .map(|(s, x)| a.mul2(s[i], *x))
                    .collect();
                a.add(&t)
            })
            .collect()
    }

    /// M w + C q̇ + G + τ_f: the generalized forces of the motion with accelerations `w`, by
    /// the Newton–Euler pass (no mass matrix, no Christoffel symbols) plus the drives'
    /// inertia, or the Lagrangian terms (whose M holds it); the joint friction in both.
    pub fn forces(&self, low: &mut Lowering, model: &Model, w: &[ExprId]) -> Vec<ExprId> {
        let rigid = self.rigid_forces(low, model, w);
        let a = &mut low.arena;
        rigid
            .iter()
            .zip(&self.friction)
            .map(|(f, t)| a.add2(*f, *t))
            .collect()
    }

    /// M w + C q̇ + G without friction.
    fn rigid_forces(&self, low: &mut Lowering, model: &Model, w: &[ExprId]) -> Vec<ExprId> {
        // The Newton–Euler passes run at q̇ = S q̇_a and q̈ = `w`, each body's vectors named.
        let raw = match self.forces_by {
            ForceForm::Lagrange => return self.lagrange_forces(&mut low.arena, w),
            ForceForm::NewtonEulerWorld => rnea::generalized_forces(
                low,
                &model.linkage,
                &model.coordinates,
                &model.tree,
                &model.dynamics.com,
                &self.qd,
                w,
            ),
            ForceForm::NewtonEulerLocal => rnea::generalized_forces_local(
                low,
                &model.linkage,
                &model.coordinates,
                &model.tree,
                &self.qd,
                w,
            ),
        };
        let lowered: Vec<ExprId> = raw.iter().map(|e| low.lower(*e)).collect();
        let a = &mut low.arena;
        lowered
            .iter()
            .zip(&self.drive_inertia)
            .zip(w)
            .map(|((f, i), w)| {
                if a.is_zero(*i) {
                    *f
                } else {
                    let t = a.mul2(*i, *w);
                    a.add2(*f, t)
                }
            })
            .collect()
    }

    /// M w + C q̇ + G from the Lagrangian's M, C and G.
    fn lagrange_forces(&self, a: &mut Arena, w: &[ExprId]) -> Vec<ExprId> {
        let mw = mat_vec(a, &self.mass, w);
        mw.iter()
            .zip(&self.coriolis_qd)
            .zip(&self.gravity)
            .map(|((m, c), g)| a.add(&[*m, *c, *g]))
            .collect()
    }

    /// q̈ = S q̈_a + Ṡq̇_a, with q̈_a the actuated acceleration symbols.
    pub fn accelerations(&self, a: &mut Arena, qdd_a: &[ExprId]) -> Vec<ExprId> {
        let sq = mat_vec(a, &self.s, qdd_a);
        sq.iter()
            .zip(&self.sqd)
            .map(|(x, y)| a.add2(*x, *y))
            .collect()
    }
}

/// Named values are the pass's intermediate vectors, lowered as they are named.
impl rnea::Namer for Lowering {
    fn arena(&mut self) -> &mut Arena {
        &mut self.arena
    }
    fn name(&mut self, label: &str, e: ExprId) -> ExprId {
        let l = self.lower(e);
        self.define(label, l)
    }
}

/// The operations of straight-line code for `exprs`, the named values they need included
/// (each stage counted over what earlier stages did not compute).
fn total_cost(low: &Lowering, exprs: &[ExprId]) -> usize {
    let mut known = std::collections::HashSet::new();
    let mut total = 0;
    for stage in low.defs_needed(exprs) {
        let roots: Vec<ExprId> = stage.iter().map(|s| low.defs[s]).collect();
        let ssa = low.arena.cse_with(&roots, &known);
        total += ssa.counts.total();
        known.extend(ssa.temps);
        known.extend(roots);
    }
    total + low.arena.cse_with(exprs, &known).counts.total()
}

/// det, adjugate and pivot of a small symmetric positive matrix (the reduced mass matrix), for
/// forward dynamics in closed form: x = adj(M) v / det M.
pub fn solve_small(a: &mut Arena, m: &[Vec<ExprId>], v: &[ExprId]) -> (Vec<ExprId>, Pivot) {
    let (det, adj) = det_adj(a, m);
    let frob = frobenius_sq(a, m);
    let inv = a.pow(det, -1);
    let av = mat_vec(a, &adj, v);
    let x = av.iter().map(|e| a.mul2(*e, inv)).collect();
    (
        x,
        Pivot {
            det,
            frobenius_sq: frob,
            size: m.len(),
        },
    )
}

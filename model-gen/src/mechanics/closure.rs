//! Loop closures: the equations Φ(q) of each cut joint (rows per closure in the order of
//! [`model_spec::CutJoint`]: a pin or ball p_a − p_b, 2 rows in the plane and 3 in space; a
//! planar slot the one row (R_b n)·(p_a − p_b); a spatial revolute p_a − p_b then
//! (R_a u_a)·(R_b e₁) and (R_a u_a)·(R_b e₂)), the constraint Jacobian Φ_q, and the bias Φ̇_q q̇
//! that the acceleration-level constraint Φ_q q̈ + Φ̇_q q̇ = 0 needs. Also the loop structure:
//! which joints each loop contains.
//!
//! When the rows outnumber the passive coordinates, the rows found dependent at assembled
//! states ([`super::redundancy`]) are dropped: Φ, Φ_q, Φ̇_q q̇ and λ are the kept rows only
//! (each closure's kept rows in its own order), and the dropped rows' residuals stay here,
//! for the loop solves to check (the kept rows alone can have roots the mechanism does not).
//! Their multipliers are taken as zero: with rigid links the split of a load between
//! dependent rows is statically indeterminate, and the kept rows carry all of it.

use crate::sym::{Arena, ExprId};
use model_spec::{CutJoint, Linkage};

use super::kinematics::{TreeKinematics, V3, mat_vec, path_to_ground, vec3};
use super::redundancy::{self, RedundancyError};
use super::symbols::{CoordinateSymbols, ParameterSymbol};

#[derive(Debug, Clone)]
pub struct ClosureModel {
    /// Φ, all closures stacked (NC entries).
    pub residual: Vec<ExprId>,
    /// Φ_q, NC × N.
    pub jacobian: Vec<Vec<ExprId>>,
    /// Φ̇_q q̇, NC entries.
    pub bias: Vec<ExprId>,
    /// For each closure: the rows of its equations in the stacked Φ.
    pub rows: Vec<std::ops::Range<usize>>,
    /// For each closure: world positions of its two points.
    pub points: Vec<(V3, V3)>,
    /// For each closure: which of its equations (0-based, in the order of
    /// [`model_spec::CutJoint`]) are rows of Φ; all of them unless some were dependent.
    pub kept: Vec<Vec<usize>>,
    /// The rows dropped as dependent, with their residuals.
    pub dependent: Vec<DependentRow>,
    /// How the rank was found, when it was (the count said over-constrained).
    pub rank: Option<RankFinding>,
}

/// A closure equation dropped as dependent on the kept ones.
#[derive(Debug, Clone, PartialEq)]
pub struct DependentRow {
    pub closure: usize,
    /// The equation's index within its closure (0-based).
    pub equation: usize,
    pub residual: ExprId,
}

/// The rank analysis' outcome, for `check` and the report.
#[derive(Debug, Clone, PartialEq)]
pub struct RankFinding {
    /// Closure equations as written (every closure's), and their rank.
    pub equations: usize,
    pub rank: usize,
    /// Assembled states the rank was found at.
    pub states: usize,
}

/// What each equation of a cut joint is, in its row order: for messages and the report.
pub fn equation_names(joint: &CutJoint, kind: model_spec::Kind) -> Vec<&'static str> {
    match joint {
        CutJoint::Pin if kind == model_spec::Kind::Planar => vec!["gap x", "gap y"],
        CutJoint::Pin => vec!["gap x", "gap y", "gap z"],
        CutJoint::Slot { .. } => vec!["gap along the slot's normal"],
        CutJoint::Revolute { .. } => vec!["gap x", "gap y", "gap z", "axis · e₁", "axis · e₂"],
    }
}

impl ClosureModel {
    /// The dependent rows of the closures in `which`.
    pub fn dependent_of(&self, which: &[usize]) -> Vec<ExprId> {
        self.dependent
            .iter()
            .filter(|d| which.contains(&d.closure))
            .map(|d| d.residual)
            .collect()
    }
}

/// The joints of a closure's loop, split by side: the joints on the path from the ground to each
/// point that are not shared by both paths.
pub fn loop_sides(linkage: &Linkage, closure: usize) -> (Vec<usize>, Vec<usize>) {
    let c = &linkage.closures[closure];
    let pa = path_to_ground(linkage, c.a.body);
    let pb = path_to_ground(linkage, c.b.body);
    let common = pa.iter().zip(&pb).take_while(|(x, y)| x == y).count();
    (pa[common..].to_vec(), pb[common..].to_vec())
}

pub fn derive(
    arena: &mut Arena,
    linkage: &Linkage,
    parameters: &[ParameterSymbol],
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
) -> Result<ClosureModel, RedundancyError> {
    let dims = match linkage.kind {
        model_spec::Kind::Planar => 2,
        model_spec::Kind::Spatial => 3,
    };
    let mut residual = Vec::new();
    let mut rows = Vec::new();
    let mut points = Vec::new();
    for c in &linkage.closures {
        let la = vec3(arena, &c.a.position);
        let lb = vec3(arena, &c.b.position);
        let pa = tree.point(arena, c.a.body, &la);
        let pb = tree.point(arena, c.b.body, &lb);
        let start = residual.len();
        let gap: Vec<ExprId> = (0..dims)
            .map(|d| {
                let e = arena.sub(pa[d], pb[d]);
                arena.expand(e)
            })
            .collect();
        match &c.joint {
            CutJoint::Pin => residual.extend(gap),
            CutJoint::Slot { .. } => {
                let n = c.joint.slot_normal().unwrap_or([0.0, 1.0, 0.0]);
                let n = world_direction(arena, tree, c.b.body, n);
                residual.push(dot(arena, &n[..2], &gap));
            }
            CutJoint::Revolute {
                axis_a, normals_b, ..
            } => {
                residual.extend(gap);
                let ua = world_direction(arena, tree, c.a.body, *axis_a);
                for e in normals_b {
                    let e = world_direction(arena, tree, c.b.body, *e);
                    residual.push(dot(arena, &ua, &e));
                }
            }
        }
        rows.push(start..residual.len());
        points.push((pa, pb));
    }
    let mut kept: Vec<Vec<usize>> = rows.iter().map(|r| (0..r.len()).collect()).collect();
    let mut dependent = Vec::new();
    let mut rank = None;
    if redundancy::over_constrained_by_count(linkage, residual.len()) {
        let jacobian: Vec<Vec<ExprId>> = residual
            .iter()
            .map(|x| {
                coords
                    .iter()
                    .map(|c| {
                        let d = arena.diff(*x, c.q);
                        arena.expand(d)
                    })
                    .collect()
            })
            .collect();
        let selection =
            redundancy::select_rows(arena, linkage, parameters, coords, &residual, &jacobian)?;
        rank = Some(RankFinding {
            equations: residual.len(),
            rank: selection.rank,
            states: selection.states,
        });
        let mut stacked = Vec::new();
        let mut ranges = Vec::new();
        for (c, range) in rows.iter().enumerate() {
            let start = stacked.len();
            kept[c].clear();
            for (e, row) in range.clone().enumerate() {
                if selection.kept.contains(&row) {
                    kept[c].push(e);
                    stacked.push(residual[row]);
                } else {
                    dependent.push(DependentRow {
                        closure: c,
                        equation: e,
                        residual: residual[row],
                    });
                }
            }
            ranges.push(start..stacked.len());
        }
        residual = stacked;
        rows = ranges;
    }
    let (jacobian, bias) = jacobian_with_bias(arena, &residual, coords);
    Ok(ClosureModel {
        residual,
        jacobian,
        bias,
        rows,
        points,
        kept,
        dependent,
        rank,
    })
}

/// A direction fixed in a body (constant components in its frame), in world axes.
fn world_direction(arena: &mut Arena, tree: &TreeKinematics, body: usize, v: [f64; 3]) -> V3 {
    let local = v.map(|x| arena.float(x));
    let w = mat_vec(arena, &tree.bodies[body].rotation, &local);
    w.map(|x| arena.expand(x))
}

fn dot(arena: &mut Arena, a: &[ExprId], b: &[ExprId]) -> ExprId {
    let terms: Vec<ExprId> = a.iter().zip(b).map(|(x, y)| arena.mul2(*x, *y)).collect();
    let s = arena.add(&terms);
    arena.expand(s)
}

/// The Jacobian ∂f/∂q of a vector of expressions and its bias (d/dt ∂f/∂q) q̇: shared by the
/// closures (Φ_q, Φ̇_q q̇) and the task points (J, J̇ q̇).
pub fn jacobian_with_bias(
    arena: &mut Arena,
    f: &[ExprId],
    coords: &[CoordinateSymbols],
) -> (Vec<Vec<ExprId>>, Vec<ExprId>) {
    let jacobian: Vec<Vec<ExprId>> = f
        .iter()
        .map(|x| {
            coords
                .iter()
                .map(|c| {
                    let d = arena.diff(*x, c.q);
                    arena.expand(d)
                })
                .collect()
        })
        .collect();
    let bias = jacobian
        .iter()
        .map(|row| second_order_bias(arena, row, coords))
        .collect();
    (jacobian, bias)
}

/// Given a row of a Jacobian (∂f/∂q), the bias term (d/dt ∂f/∂q) q̇ = Σ_k ∂(∂f/∂q · q̇)/∂q_k q̇_k.
pub fn second_order_bias(
    arena: &mut Arena,
    row: &[ExprId],
    coords: &[CoordinateSymbols],
) -> ExprId {
    let terms: Vec<ExprId> = row
        .iter()
        .zip(coords)
        .map(|(j, c)| {
            let qd = arena.sym(c.qd);
            arena.mul2(*j, qd)
        })
        .collect();
    let jqd = arena.add(&terms);
    let mut out = Vec::new();
    for c in coords {
        let d = arena.diff(jqd, c.q);
        if arena.is_zero(d) {
            continue;
        }
        let qd = arena.sym(c.qd);
        out.push(arena.mul2(d, qd));
    }
    let s = arena.add(&out);
    arena.expand(s)
}

//! Forward kinematics of the loops: how the passive coordinates follow from the actuated ones.
//! Closures are solved in dependency order (a loop whose other coordinates are all known comes
//! first: the device loop before the leg loop); a planar pin loop with two unknown revolutes is
//! a closed-form dyad with an explicit assembly mode; anything else (slots, spatial cuts, other
//! joint types, coupled loops) becomes a fixed-iteration Newton solve, emitted with its own
//! residual and Jacobian. A loop is solved on its own when it has exactly as many unknowns as
//! its cut has equations.

use crate::sym::{Arena, ExprId};
use model_spec::{AssemblyMode, CutJoint, JointType, Kind, Linkage};
use std::collections::HashMap;

use super::closure::{ClosureModel, loop_sides};
use super::dyad::{Dyad, DyadShape, diff2, direction, norm_sq, x_symbols};
use super::kinematics::{TreeKinematics, V3, path_to_ground};
use super::symbols::CoordinateSymbols;

/// One step of the passive-coordinate solve.
#[derive(Debug, Clone)]
pub enum LoopSolve {
    Dyad {
        closure: usize,
        dyad: Dyad,
        mode: AssemblyMode,
    },
    Newton {
        closures: Vec<usize>,
        /// Coordinate indices solved by this step.
        unknowns: Vec<usize>,
        residual: Vec<ExprId>,
        /// ∂residual/∂unknowns.
        jacobian: Vec<Vec<ExprId>>,
        /// The mode to land in, columns in model order ([`LoopSolve::assembly_mode`]).
        mode: AssemblyMode,
        /// The residuals of this step's closure rows dropped as dependent
        /// ([`ClosureModel::dependent`]): zero at a true solution, checked once it converges.
        dependent: Vec<ExprId>,
    },
}

impl LoopSolve {
    /// The assembly mode this step must land in, as the sign of det ∂Φ/∂q_p with its columns
    /// in model order (what the solvers compute). The spec declares each loop's mode with the
    /// columns in its own order ([`spec_order_is_odd`]); a coupled group of loops (whose
    /// Jacobian does not split into one block per loop) has the product of their declared
    /// modes, which is the sign of the group's determinant whenever the group does split.
    pub fn assembly_mode(&self) -> AssemblyMode {
        match self {
            LoopSolve::Dyad { mode, .. } | LoopSolve::Newton { mode, .. } => *mode,
        }
    }

    pub fn unknowns(&self) -> Vec<usize> {
        match self {
            LoopSolve::Dyad { dyad, .. } => dyad.unknowns.to_vec(),
            LoopSolve::Newton { unknowns, .. } => unknowns.clone(),
        }
    }

    /// The closures this step solves.
    pub fn closures(&self) -> Vec<usize> {
        match self {
            LoopSolve::Dyad { closure, .. } => vec![*closure],
            LoopSolve::Newton { closures, .. } => closures.clone(),
        }
    }

    /// The rows of Φ this step solves (its closures' equations, in closure order), given each
    /// closure's rows (`ClosureModel::rows`).
    pub fn rows(&self, closure_rows: &[std::ops::Range<usize>]) -> Vec<usize> {
        self.closures()
            .iter()
            .flat_map(|c| closure_rows[*c].clone())
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    #[error(
        "the loop closures cannot be solved for the passive coordinates: {unknowns} unknowns against {equations} equations"
    )]
    Unbalanced { unknowns: usize, equations: usize },
}

fn substitute_v3(arena: &mut Arena, v: &V3, map: &HashMap<ExprId, ExprId>) -> V3 {
    let mut out = *v;
    for x in out.iter_mut() {
        let s = arena.substitute(*x, map);
        *x = arena.expand(s);
    }
    out
}

pub fn plan(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    closures: &ClosureModel,
) -> Result<Vec<LoopSolve>, LoopError> {
    let coordinate_of_joint = |j: usize| coords.iter().position(|c| c.joint == j).unwrap_or(0);
    let mut known: Vec<bool> = coords.iter().map(|c| c.actuated).collect();
    let mut remaining: Vec<usize> = (0..linkage.closures.len()).collect();
    let mut steps = Vec::new();
    loop {
        let mut progressed = false;
        for k in 0..remaining.len() {
            let c = remaining[k];
            let cl = &linkage.closures[c];
            let (side_a, side_b) = loop_sides(linkage, c);
            let mut all: Vec<usize> = path_to_ground(linkage, cl.a.body);
            all.extend(path_to_ground(linkage, cl.b.body));
            let unknown_joints: Vec<usize> = side_a
                .iter()
                .chain(&side_b)
                .copied()
                .filter(|j| !known[coordinate_of_joint(*j)])
                .collect();
            let blocked = all
                .iter()
                .any(|j| !known[coordinate_of_joint(*j)] && !unknown_joints.contains(j));
            if blocked || unknown_joints.len() != closures.rows[c].len() {
                continue;
            }
            let step = closed_form(
                arena,
                linkage,
                coords,
                tree,
                closures,
                c,
                &side_a,
                &side_b,
                &unknown_joints,
            )
            .unwrap_or_else(|| {
                newton(
                    linkage,
                    coords,
                    closures,
                    vec![c],
                    unknown_joints
                        .iter()
                        .map(|j| coordinate_of_joint(*j))
                        .collect(),
                )
            });
            for u in step.unknowns() {
                known[u] = true;
            }
            steps.push(step);
            remaining.remove(k);
            progressed = true;
            break;
        }
        if !progressed {
            break;
        }
    }
    if !remaining.is_empty() {
        let unknowns: Vec<usize> = (0..coords.len()).filter(|i| !known[*i]).collect();
        let equations = remaining.iter().map(|c| closures.rows[*c].len()).sum();
        if unknowns.len() != equations {
            return Err(LoopError::Unbalanced {
                unknowns: unknowns.len(),
                equations,
            });
        }
        steps.push(newton(linkage, coords, closures, remaining, unknowns));
    } else if known.iter().any(|k| !k) {
        return Err(LoopError::Unbalanced {
            unknowns: known.iter().filter(|k| !**k).count(),
            equations: 0,
        });
    }
    Ok(steps)
}

/// The declared modes of `which` as one mode with the determinant's columns in model order:
/// their product, flipped when the spec's column order is an odd permutation of model order.
fn model_order_mode(
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    which: &[usize],
    unknowns: &[usize],
) -> AssemblyMode {
    let negatives = which
        .iter()
        .filter(|c| linkage.closures[**c].assembly_mode == AssemblyMode::Negative)
        .count();
    let odd = (negatives % 2 == 1) != spec_order_is_odd(linkage, coords, which, unknowns);
    if odd {
        AssemblyMode::Negative
    } else {
        AssemblyMode::Positive
    }
}

/// Whether the spec's column order of a step's mode determinant is an odd permutation of
/// model order. The spec's order (docs/spec-format.md, "Assembly modes") takes the unknowns as
/// they are met along each closure's tree path from the ground to its point `a`, then to its
/// point `b`, proximal joint first, closures in spec order: it depends on the mechanism and on
/// which end is `a`, not on the order in which the joints are listed nor on their names. Model
/// order is the listing order (actuated first), so without this a mode's meaning flipped when
/// two joints were listed the other way round.
pub fn spec_order_is_odd(
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    which: &[usize],
    unknowns: &[usize],
) -> bool {
    let coordinate_of_joint = |j: usize| coords.iter().position(|c| c.joint == j);
    let mut order: Vec<usize> = Vec::with_capacity(unknowns.len());
    for c in which {
        let closure = &linkage.closures[*c];
        for body in [closure.a.body, closure.b.body] {
            for k in path_to_ground(linkage, body)
                .into_iter()
                .filter_map(coordinate_of_joint)
            {
                if unknowns.contains(&k) && !order.contains(&k) {
                    order.push(k);
                }
            }
        }
    }
    // Unknowns off every path (none in a valid loop) keep their model order, last.
    let mut rest: Vec<usize> = unknowns
        .iter()
        .filter(|k| !order.contains(k))
        .copied()
        .collect();
    rest.sort_unstable();
    order.extend(rest);
    let inversions = (0..order.len())
        .flat_map(|i| (i + 1..order.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| order[i] > order[j])
        .count();
    inversions % 2 == 1
}

fn newton(
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    closures: &ClosureModel,
    which: Vec<usize>,
    unknowns: Vec<usize>,
) -> LoopSolve {
    let rows: Vec<usize> = which
        .iter()
        .flat_map(|c| closures.rows[*c].clone())
        .collect();
    let residual: Vec<ExprId> = rows.iter().map(|r| closures.residual[*r]).collect();
    let jacobian = rows
        .iter()
        .map(|r| unknowns.iter().map(|u| closures.jacobian[*r][*u]).collect())
        .collect();
    let mode = model_order_mode(linkage, coords, &which, &unknowns);
    let dependent = closures.dependent_of(&which);
    LoopSolve::Newton {
        closures: which,
        unknowns,
        residual,
        jacobian,
        mode,
        dependent,
    }
}

#[allow(clippy::too_many_arguments)]
fn closed_form(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    closures: &ClosureModel,
    c: usize,
    side_a: &[usize],
    side_b: &[usize],
    unknown_joints: &[usize],
) -> Option<LoopSolve> {
    // Only a pin is a circle intersection: a slot or a spatial cut goes through Newton.
    if linkage.kind != Kind::Planar
        || linkage.closures[c].joint != CutJoint::Pin
        || closures.rows[c].len() != 2
        || unknown_joints
            .iter()
            .any(|j| linkage.joints[*j].joint_type != JointType::Revolute)
    {
        return None;
    }
    let coordinate_of_joint = |j: usize| coords.iter().position(|c| c.joint == j).unwrap_or(0);
    let zero = arena.zero();
    let (pa, pb) = closures.points[c];
    let tag = format!("loop_{}", linkage.closures[c].name);
    let xs = x_symbols(arena, &tag);
    let x = [arena.sym(xs[0]), arena.sym(xs[1]), zero];
    let (ua, ub) = (unknown_joints[0], unknown_joints[1]);
    let in_a = |j: usize| side_a.contains(&j);
    let dyad = if in_a(ua) != in_a(ub) {
        // Split: one unknown each side; X is the pinned point.
        let (ja, jb) = if in_a(ua) { (ua, ub) } else { (ub, ua) };
        let (qa, qb) = (coordinate_of_joint(ja), coordinate_of_joint(jb));
        let ca = tree.joint_frames[ja].position;
        let cb = tree.joint_frames[jb].position;
        let sa = arena.sym(coords[qa].q);
        let sb = arena.sym(coords[qb].q);
        let pa0 = substitute_v3(arena, &pa, &HashMap::from([(sa, zero)]));
        let pb0 = substitute_v3(arena, &pb, &HashMap::from([(sb, zero)]));
        let ra = diff2(arena, &pa0, &ca);
        let rb = diff2(arena, &pb0, &cb);
        let xa = diff2(arena, &x, &ca);
        let xb = diff2(arena, &x, &cb);
        let (da, d0a) = (direction(arena, xa), direction(arena, ra));
        let (db, d0b) = (direction(arena, xb), direction(arena, rb));
        Dyad {
            shape: DyadShape::Split,
            unknowns: [qa, qb],
            centre1: [ca[0], ca[1]],
            centre2: [cb[0], cb[1]],
            radius1_sq: norm_sq(arena, ra),
            radius2_sq: norm_sq(arena, rb),
            x_symbols: xs,
            angles: [arena.sub(da, d0a), arena.sub(db, d0b)],
            // h > 0 gives det < 0 with the unknowns ordered (side a, side b).
            positive_is_plus: qa > qb,
        }
    } else {
        // Serial: both unknowns on one side, in the order of the path from the ground.
        let side = if in_a(ua) { side_a } else { side_b };
        let point = if in_a(ua) { pa } else { pb };
        let other = if in_a(ua) { pb } else { pa };
        let p1 = side.iter().position(|j| *j == ua)?;
        let p2 = side.iter().position(|j| *j == ub)?;
        let (j1, j2) = if p1 < p2 { (ua, ub) } else { (ub, ua) };
        let (q1, q2) = (coordinate_of_joint(j1), coordinate_of_joint(j2));
        let (s1, s2) = (arena.sym(coords[q1].q), arena.sym(coords[q2].q));
        let c1 = tree.joint_frames[j1].position;
        let j2pos = tree.joint_frames[j2].position;
        let j2_0 = substitute_v3(arena, &j2pos, &HashMap::from([(s1, zero)]));
        let p_00 = substitute_v3(arena, &point, &HashMap::from([(s1, zero), (s2, zero)]));
        let p_u2_0 = substitute_v3(arena, &point, &HashMap::from([(s2, zero)]));
        let r1 = diff2(arena, &j2_0, &c1);
        let r2 = diff2(arena, &p_00, &j2_0);
        let x1 = diff2(arena, &x, &c1);
        let tx = diff2(arena, &other, &x);
        let ref2 = diff2(arena, &p_u2_0, &j2pos);
        let (d1, d01) = (direction(arena, x1), direction(arena, r1));
        let (d2, d02) = (direction(arena, tx), direction(arena, ref2));
        Dyad {
            shape: DyadShape::Serial,
            unknowns: [q1, q2],
            centre1: [c1[0], c1[1]],
            centre2: [other[0], other[1]],
            radius1_sq: norm_sq(arena, r1),
            radius2_sq: norm_sq(arena, r2),
            x_symbols: xs,
            angles: [arena.sub(d1, d01), arena.sub(d2, d02)],
            positive_is_plus: q1 > q2,
        }
    };
    let mode = model_order_mode(linkage, coords, &[c], &dyad.unknowns);
    Some(LoopSolve::Dyad {
        closure: c,
        dyad,
        mode,
    })
}

//! Task points (the foot): world position, the Jacobian with respect to all tree coordinates and
//! its bias J̇ q̇ (the emitted code projects both onto the actuated coordinates with S), the serial
//! singularity measure of each chain reaching the point, and closed-form inverse kinematics where
//! every chain to the point is a 2R dyad from the ground (the paper's Eq. 9, corrected: errata 5).

use crate::sym::{Arena, ExprId, SymbolId, SymbolKind};
use model_spec::{JointType, Kind, Linkage};
use std::collections::HashMap;

use super::closure::jacobian_with_bias;
use super::dyad::{Dyad, DyadShape, diff2, direction, norm_sq, x_symbols};
use super::kinematics::{TreeKinematics, V3, path_to_ground, vec3};
use super::symbols::CoordinateSymbols;

/// A chain from the ground to the task point: a 2R dyad with the target as its far centre.
#[derive(Debug, Clone)]
pub struct IkChain {
    /// Name of the body whose point is pinned to the target.
    pub body: String,
    pub dyad: Dyad,
    /// Serial singularity measure: sin of the elbow angle, (J2 − J1) × (P − J2) / (r1 r2), over
    /// the tree coordinates.
    pub serial_measure: ExprId,
}

#[derive(Debug, Clone)]
pub struct TaskModel {
    pub name: String,
    /// World position (2 planar, 3 spatial).
    pub position: Vec<ExprId>,
    /// ∂position/∂q over all tree coordinates.
    pub jacobian: Vec<Vec<ExprId>>,
    /// J̇ q̇ over the tree coordinates.
    pub bias: Vec<ExprId>,
    /// Closed-form IK, when every chain to the point is a 2R dyad and together they cover every
    /// coordinate.
    pub ik: Option<Vec<IkChain>>,
    /// Symbols of the IK target.
    pub target: [SymbolId; 2],
}

fn substitute_v3(arena: &mut Arena, v: &V3, map: &HashMap<ExprId, ExprId>) -> V3 {
    let mut out = *v;
    for x in out.iter_mut() {
        let s = arena.substitute(*x, map);
        *x = arena.expand(s);
    }
    out
}

pub fn derive(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
) -> Vec<TaskModel> {
    let dims = match linkage.kind {
        Kind::Planar => 2,
        Kind::Spatial => 3,
    };
    let mut out = Vec::new();
    for task in &linkage.task_points {
        let local = vec3(arena, &task.at.position);
        let p = tree.point(arena, task.at.body, &local);
        let position: Vec<ExprId> = p[..dims].to_vec();
        let (jacobian, bias) = jacobian_with_bias(arena, &position, coords);
        let target = [
            arena.fresh_symbol(&format!("{}_target_x", task.name), SymbolKind::Other),
            arena.fresh_symbol(&format!("{}_target_y", task.name), SymbolKind::Other),
        ];
        let ik = if linkage.kind == Kind::Planar {
            inverse_kinematics(
                arena,
                linkage,
                coords,
                tree,
                task.at.body,
                &local,
                target,
                &task.name,
            )
        } else {
            None
        };
        out.push(TaskModel {
            name: task.name.clone(),
            position,
            jacobian,
            bias,
            ik,
            target,
        });
    }
    out
}

/// Points pinned to the task point through closures, as (body, local position).
fn coincident_points(
    arena: &mut Arena,
    linkage: &Linkage,
    body: usize,
    local: &V3,
) -> Vec<(usize, V3)> {
    let mut set: Vec<(usize, V3)> = vec![(body, *local)];
    loop {
        let mut grew = false;
        // A slot's points do not coincide (point `a` runs along b's line): it pins nothing.
        for c in linkage
            .closures
            .iter()
            .filter(|c| !matches!(c.joint, model_spec::CutJoint::Slot { .. }))
        {
            let la = vec3(arena, &c.a.position);
            let lb = vec3(arena, &c.b.position);
            let has =
                |s: &Vec<(usize, V3)>, b: usize, l: &V3| s.iter().any(|(x, y)| *x == b && y == l);
            if has(&set, c.a.body, &la) && !has(&set, c.b.body, &lb) {
                set.push((c.b.body, lb));
                grew = true;
            }
            if has(&set, c.b.body, &lb) && !has(&set, c.a.body, &la) {
                set.push((c.a.body, la));
                grew = true;
            }
        }
        if !grew {
            return set;
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn inverse_kinematics(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    body: usize,
    local: &V3,
    target: [SymbolId; 2],
    name: &str,
) -> Option<Vec<IkChain>> {
    let coordinate_of_joint = |j: usize| coords.iter().position(|c| c.joint == j).unwrap_or(0);
    let zero = arena.zero();
    let t = [arena.sym(target[0]), arena.sym(target[1]), zero];
    let mut chains = Vec::new();
    let mut covered = vec![false; coords.len()];
    for (k, (b, l)) in coincident_points(arena, linkage, body, local)
        .into_iter()
        .enumerate()
    {
        let path = path_to_ground(linkage, b);
        if path.len() != 2
            || path
                .iter()
                .any(|j| linkage.joints[*j].joint_type != JointType::Revolute)
        {
            return None;
        }
        let (j1, j2) = (path[0], path[1]);
        let (q1, q2) = (coordinate_of_joint(j1), coordinate_of_joint(j2));
        let (s1, s2) = (arena.sym(coords[q1].q), arena.sym(coords[q2].q));
        let point = tree.point(arena, b, &l);
        let c1 = tree.joint_frames[j1].position;
        let j2pos = tree.joint_frames[j2].position;
        let j2_0 = substitute_v3(arena, &j2pos, &HashMap::from([(s1, zero)]));
        let p_00 = substitute_v3(arena, &point, &HashMap::from([(s1, zero), (s2, zero)]));
        let p_u2_0 = substitute_v3(arena, &point, &HashMap::from([(s2, zero)]));
        let xs = x_symbols(arena, &format!("ik_{name}_{k}"));
        let x = [arena.sym(xs[0]), arena.sym(xs[1]), zero];
        let r1 = diff2(arena, &j2_0, &c1);
        let r2 = diff2(arena, &p_00, &j2_0);
        let x1 = diff2(arena, &x, &c1);
        let tx = diff2(arena, &t, &x);
        let ref2 = diff2(arena, &p_u2_0, &j2pos);
        let (d1, d01) = (direction(arena, x1), direction(arena, r1));
        let (d2, d02) = (direction(arena, tx), direction(arena, ref2));
        let radius1_sq = norm_sq(arena, r1);
        let radius2_sq = norm_sq(arena, r2);
        // sin of the elbow: (J2 − J1) × (P − J2) / (r1 r2), over the tree coordinates.
        let a = diff2(arena, &j2pos, &c1);
        let bvec = diff2(arena, &point, &j2pos);
        let cross1 = arena.mul2(a[0], bvec[1]);
        let cross2 = arena.mul2(a[1], bvec[0]);
        let cross = arena.sub(cross1, cross2);
        let r12 = arena.mul2(radius1_sq, radius2_sq);
        let norm = arena.sqrt(r12);
        let measure = arena.div(cross, norm);
        let serial_measure = arena.expand(measure);
        covered[q1] = true;
        covered[q2] = true;
        chains.push(IkChain {
            body: linkage.bodies[b].name.clone(),
            dyad: Dyad {
                shape: DyadShape::Serial,
                unknowns: [q1, q2],
                centre1: [c1[0], c1[1]],
                centre2: [t[0], t[1]],
                radius1_sq,
                radius2_sq,
                x_symbols: xs,
                angles: [arena.sub(d1, d01), arena.sub(d2, d02)],
                positive_is_plus: q1 > q2,
            },
            serial_measure,
        });
    }
    covered.iter().all(|c| *c).then_some(chains)
}

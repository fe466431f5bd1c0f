//! The mass matrix by a composite-rigid-body pass (Walker and Orin's method 3; Featherstone's
//! CRBA), built as an expression DAG: for each joint k, the bodies it carries form one
//! composite rigid body — mass, first moment and rotational inertia about the joint's point —
//! and the momentum that composite has when joint k moves at unit rate, projected on the motion
//! of joint k and of each joint between it and the ground, is column k of M. Each entry then
//! costs a fixed number of operations on top of the composites, whose sums over their bodies
//! total n² terms at most: M grows about as n² rather than the n³ of the Jacobian form
//! Σ mJᵀJ + JωᵀIJω that [`super::dynamics`] expands for short, readable mechanisms.
//!
//! Vectors are in the world frame and moments are about the world origin, so each body's share
//! (m, m c, I + m(|c|²E − c cᵀ)) is formed once and every composite is a plain sum of shares:
//! about each joint's own point, every body would need its offset from every joint, n² vectors
//! that the engine's flat sums cannot share.

use super::dynamics::{body_inertia, planar_izz};
use super::kinematics::{M3, TreeKinematics, V3, mat_mul, path_to_ground};
use super::rnea::{cross, dot, rotate};
use super::symbols::{CoordinateSymbols, translate};
use crate::sym::{Arena, ExprId};
use model_spec::{JointType, Kind, Linkage};

/// A body's inertia tensor about its centre of mass in world axes, R I Rᵀ (a planar body's
/// I_zz needs no rotation: it turns about z).
fn world_inertia(a: &mut Arena, linkage: &Linkage, tree: &TreeKinematics, body: usize) -> M3 {
    let z = a.zero();
    let b = &linkage.bodies[body];
    if linkage.kind == Kind::Planar {
        let izz = planar_izz(a, &b.inertia);
        return [[z, z, z], [z, z, z], [z, z, izz]];
    }
    let local = body_inertia(a, &b.inertia);
    let r = tree.bodies[body].rotation;
    let rt = [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[j][i]));
    let ri = mat_mul(a, &r, &local);
    mat_mul(a, &ri, &rt)
}

/// A body's own share of a composite about the world origin: m, m c and I + m (|c|² E − c cᵀ).
struct Share {
    mass: ExprId,
    moment: V3,
    inertia: M3,
}

fn share(a: &mut Arena, m: ExprId, c: &V3, inertia: &M3) -> Share {
    let c2 = dot(a, c, c);
    let mc2 = a.mul2(m, c2);
    let z = a.zero();
    let mut out = [[z; 3]; 3];
    for i in 0..3 {
        for j in i..3 {
            let mcc = a.mul(&[m, c[i], c[j]]);
            let mut terms = vec![inertia[i][j]];
            if i == j {
                terms.push(mc2);
            }
            let neg = a.neg(mcc);
            terms.push(neg);
            out[i][j] = a.add(&terms);
            out[j][i] = out[i][j];
        }
    }
    Share {
        mass: m,
        moment: [a.mul2(m, c[0]), a.mul2(m, c[1]), a.mul2(m, c[2])],
        inertia: out,
    }
}

/// The composite of the bodies `carried`: the sums of their shares.
fn composite(a: &mut Arena, shares: &[Share], carried: &[usize]) -> Share {
    let sum = |a: &mut Arena, f: &dyn Fn(&Share) -> ExprId| {
        let t: Vec<ExprId> = carried.iter().map(|b| f(&shares[*b])).collect();
        a.add(&t)
    };
    // Symmetric: the upper triangle summed, the lower mirrored.
    let z = a.zero();
    let upper: [[ExprId; 3]; 3] = [0, 1, 2].map(|i| {
        [0, 1, 2].map(|j| {
            if j >= i {
                sum(a, &|s| s.inertia[i][j])
            } else {
                z
            }
        })
    });
    let inertia = [0, 1, 2].map(|i| [0, 1, 2].map(|j| upper[i.min(j)][i.max(j)]));
    Share {
        mass: sum(a, &|s| s.mass),
        moment: [
            sum(a, &|s| s.moment[0]),
            sum(a, &|s| s.moment[1]),
            sum(a, &|s| s.moment[2]),
        ],
        inertia,
    }
}

/// The world-frame motion of a joint at unit rate about the world origin: angular velocity
/// and the velocity of the body point at the origin, (a, p × a) for a revolute through p,
/// (0, a) for a prismatic joint.
fn unit_motion(a: &mut Arena, linkage: &Linkage, tree: &TreeKinematics, joint: usize) -> (V3, V3) {
    let axis = tree.joint_axes[joint];
    let z = a.zero();
    match linkage.joints[joint].joint_type {
        JointType::Revolute => {
            let p = tree.joint_frames[joint].position;
            (axis, cross(a, &p, &axis))
        }
        _ => ([z; 3], axis),
    }
}

/// M(q), N×N and symmetric, by the composite-rigid-body pass.
pub fn mass_matrix(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    coms: &[V3],
) -> Vec<Vec<ExprId>> {
    let n = coords.len();
    let zero = arena.zero();
    let bodies = linkage.bodies.len();
    let shares: Vec<Share> = (0..bodies)
        .map(|b| {
            let m = translate(arena, &linkage.bodies[b].mass);
            let inertia = world_inertia(arena, linkage, tree, b);
            share(arena, m, &coms[b], &inertia)
        })
        .collect();
    let paths: Vec<Vec<usize>> = (0..bodies).map(|b| path_to_ground(linkage, b)).collect();
    let motions: Vec<(V3, V3)> = coords
        .iter()
        .map(|c| unit_motion(arena, linkage, tree, c.joint))
        .collect();
    let mut mass = vec![vec![zero; n]; n];
    for (k, ck) in coords.iter().enumerate() {
        let jk = ck.joint;
        let carried: Vec<usize> = (0..bodies).filter(|b| paths[*b].contains(&jk)).collect();
        let Some(&any) = carried.first() else {
            continue;
        };
        let c = composite(arena, &shares, &carried);
        // The composite's momentum about the origin when joint k moves at unit rate:
        // H = I ω + h × v, L = M v + ω × h.
        let (omega, v) = motions[k];
        let iw = rotate(arena, &c.inertia, &omega, false);
        let hv = cross(arena, &c.moment, &v);
        let wh = cross(arena, &omega, &c.moment);
        let h: V3 = [0, 1, 2].map(|d| arena.add2(iw[d], hv[d]));
        let l: V3 = [0, 1, 2].map(|d| {
            let mv = arena.mul2(c.mass, v[d]);
            arena.add2(mv, wh[d])
        });
        // Joint k and every joint between it and the ground see that momentum.
        for (i, ci) in coords.iter().enumerate() {
            if !paths_ordered(&paths[any], ci.joint, jk) {
                continue;
            }
            let (wi, vi) = motions[i];
            let angular = dot(arena, &wi, &h);
            let linear = dot(arena, &vi, &l);
            let entry = arena.add2(angular, linear);
            mass[i][k] = entry;
            mass[k][i] = entry;
        }
    }
    mass
}

/// Whether joint `ancestor` comes at or before joint `joint` on a body's path from the ground.
fn paths_ordered(path: &[usize], ancestor: usize, joint: usize) -> bool {
    match (
        path.iter().position(|j| *j == ancestor),
        path.iter().position(|j| *j == joint),
    ) {
        (Some(a), Some(b)) => a <= b,
        _ => false,
    }
}

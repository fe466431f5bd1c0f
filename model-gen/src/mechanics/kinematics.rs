//! Tree kinematics: the world pose of every body frame and joint frame, as symbolic expressions
//! of the coordinates. Planar specs carry each frame's absolute angle as a sum of joint angles,
//! so rotations are `cos(Q1 + Q3)` directly (the paper's C13) rather than products to be
//! re-collected; spatial specs multiply rotation matrices and expand each entry.

use crate::sym::{Arena, ExprId};
use model_spec::{BodyRef, JointType, Kind, Linkage, Vec3};

use super::symbols::{CoordinateSymbols, translate};

pub type V3 = [ExprId; 3];
pub type M3 = [[ExprId; 3]; 3];

/// A frame's world pose.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    pub rotation: M3,
    pub position: V3,
    /// Planar specs: the absolute angle of the frame about z.
    pub angle: Option<ExprId>,
}

/// World poses of the tree.
#[derive(Debug, Clone)]
pub struct TreeKinematics {
    /// Pose of each body frame (index = body index).
    pub bodies: Vec<Pose>,
    /// Pose of each joint frame before the joint's own motion (index = joint index).
    pub joint_frames: Vec<Pose>,
    /// World axis of each joint (the joint-frame axis rotated into the world).
    pub joint_axes: Vec<V3>,
    /// Coordinate index of each joint.
    pub joint_coordinate: Vec<usize>,
}

pub fn vec3(arena: &mut Arena, v: &Vec3) -> V3 {
    [
        translate(arena, &v[0]),
        translate(arena, &v[1]),
        translate(arena, &v[2]),
    ]
}

pub fn mat_vec(arena: &mut Arena, m: &M3, v: &V3) -> V3 {
    let mut out = [arena.zero(); 3];
    for (i, row) in m.iter().enumerate() {
        let terms: Vec<ExprId> = (0..3).map(|j| arena.mul2(row[j], v[j])).collect();
        let s = arena.add(&terms);
        out[i] = arena.expand(s);
    }
    out
}

pub fn mat_mul(arena: &mut Arena, a: &M3, b: &M3) -> M3 {
    let z = arena.zero();
    let mut out = [[z; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let terms: Vec<ExprId> = (0..3).map(|k| arena.mul2(a[i][k], b[k][j])).collect();
            let s = arena.add(&terms);
            out[i][j] = arena.expand(s);
        }
    }
    out
}

pub fn vec_add(arena: &mut Arena, a: &V3, b: &V3) -> V3 {
    [
        arena.add2(a[0], b[0]),
        arena.add2(a[1], b[1]),
        arena.add2(a[2], b[2]),
    ]
}

pub fn vec_sub(arena: &mut Arena, a: &V3, b: &V3) -> V3 {
    [
        arena.sub(a[0], b[0]),
        arena.sub(a[1], b[1]),
        arena.sub(a[2], b[2]),
    ]
}

pub fn scale(arena: &mut Arena, v: &V3, s: ExprId) -> V3 {
    [
        arena.mul2(v[0], s),
        arena.mul2(v[1], s),
        arena.mul2(v[2], s),
    ]
}

fn identity(arena: &mut Arena) -> M3 {
    let (z, o) = (arena.zero(), arena.one());
    [[o, z, z], [z, o, z], [z, z, o]]
}

pub(crate) fn rot_z(arena: &mut Arena, angle: ExprId) -> M3 {
    let (c, s) = (arena.cos(angle), arena.sin(angle));
    let ns = arena.neg(s);
    let (z, o) = (arena.zero(), arena.one());
    [[c, ns, z], [s, c, z], [z, z, o]]
}

/// Rotation by `angle` about the unit `axis` (Rodrigues: I + sin K + (1 − cos) K²).
pub(crate) fn rot_axis(arena: &mut Arena, axis: [f64; 3], angle: ExprId) -> M3 {
    let k: Vec<ExprId> = axis.iter().map(|a| arena.float(*a)).collect();
    let z = arena.zero();
    let nk: Vec<ExprId> = k.iter().map(|x| arena.neg(*x)).collect();
    let kmat: M3 = [[z, nk[2], k[1]], [k[2], z, nk[0]], [nk[1], k[0], z]];
    let k2 = mat_mul(arena, &kmat, &kmat);
    let (s, c) = (arena.sin(angle), arena.cos(angle));
    let one = arena.one();
    let omc = arena.sub(one, c);
    let mut out = identity(arena);
    for i in 0..3 {
        for j in 0..3 {
            let a = arena.mul2(s, kmat[i][j]);
            let b = arena.mul2(omc, k2[i][j]);
            let sum = arena.add(&[out[i][j], a, b]);
            out[i][j] = arena.expand(sum);
        }
    }
    out
}

pub(crate) fn rpy(arena: &mut Arena, r: &V3) -> M3 {
    // Rz(rz) Ry(ry) Rx(rx).
    let rz = rot_axis(arena, [0.0, 0.0, 1.0], r[2]);
    let ry = rot_axis(arena, [0.0, 1.0, 0.0], r[1]);
    let rx = rot_axis(arena, [1.0, 0.0, 0.0], r[0]);
    let zy = mat_mul(arena, &rz, &ry);
    mat_mul(arena, &zy, &rx)
}

/// World poses of every body and joint frame.
pub fn tree(arena: &mut Arena, linkage: &Linkage, coords: &[CoordinateSymbols]) -> TreeKinematics {
    let zero = arena.zero();
    let ground = Pose {
        rotation: identity(arena),
        position: [zero; 3],
        angle: Some(zero),
    };
    let planar = linkage.kind == Kind::Planar;
    let mut bodies: Vec<Option<Pose>> = vec![None; linkage.bodies.len()];
    let mut joint_frames = Vec::with_capacity(linkage.joints.len());
    let mut joint_axes = Vec::with_capacity(linkage.joints.len());
    let mut joint_coordinate = Vec::with_capacity(linkage.joints.len());
    for (ji, joint) in linkage.joints.iter().enumerate() {
        let parent = match joint.parent {
            BodyRef::Ground => ground,
            // Validation orders joints parent-first, so the parent pose exists.
            BodyRef::Body(b) => bodies[b].unwrap_or(ground),
        };
        let ci = coords.iter().position(|c| c.joint == ji).unwrap_or(0);
        joint_coordinate.push(ci);
        let q = arena.sym(coords[ci].q);
        let origin = vec3(arena, &joint.origin);
        let offset = mat_vec(arena, &parent.rotation, &origin);
        let jpos = vec_add(arena, &parent.position, &offset);
        let axis_local: V3 = [
            arena.float(joint.axis[0]),
            arena.float(joint.axis[1]),
            arena.float(joint.axis[2]),
        ];
        let (jframe, child) = if planar {
            let rz = translate(arena, &joint.rotation[2]);
            let base = parent.angle.unwrap_or(zero);
            let jangle = arena.add2(base, rz);
            let jrot = rot_z(arena, jangle);
            let jframe = Pose {
                rotation: jrot,
                position: jpos,
                angle: Some(jangle),
            };
            let child = match joint.joint_type {
                JointType::Revolute => {
                    let a = arena.add2(jangle, q);
                    Pose {
                        rotation: rot_z(arena, a),
                        position: jpos,
                        angle: Some(a),
                    }
                }
                JointType::Prismatic => {
                    let dir = mat_vec(arena, &jrot, &axis_local);
                    let step = scale(arena, &dir, q);
                    Pose {
                        rotation: jrot,
                        position: vec_add(arena, &jpos, &step),
                        angle: Some(jangle),
                    }
                }
            };
            (jframe, child)
        } else {
            let r = vec3(arena, &joint.rotation);
            let fixed = rpy(arena, &r);
            let jrot = mat_mul(arena, &parent.rotation, &fixed);
            let jframe = Pose {
                rotation: jrot,
                position: jpos,
                angle: None,
            };
            let child = match joint.joint_type {
                JointType::Revolute => {
                    let m = rot_axis(arena, joint.axis, q);
                    Pose {
                        rotation: mat_mul(arena, &jrot, &m),
                        position: jpos,
                        angle: None,
                    }
                }
                JointType::Prismatic => {
                    let dir = mat_vec(arena, &jrot, &axis_local);
                    let step = scale(arena, &dir, q);
                    Pose {
                        rotation: jrot,
                        position: vec_add(arena, &jpos, &step),
                        angle: None,
                    }
                }
            };
            (jframe, child)
        };
        joint_axes.push(mat_vec(arena, &jframe.rotation, &axis_local));
        joint_frames.push(jframe);
        bodies[joint.child] = Some(child);
    }
    TreeKinematics {
        bodies: bodies.into_iter().map(|b| b.unwrap_or(ground)).collect(),
        joint_frames,
        joint_axes,
        joint_coordinate,
    }
}

impl TreeKinematics {
    /// World position of a point given in a body's frame.
    pub fn point(&self, arena: &mut Arena, body: usize, local: &V3) -> V3 {
        let pose = self.bodies[body];
        let r = mat_vec(arena, &pose.rotation, local);
        let p = vec_add(arena, &pose.position, &r);
        [arena.expand(p[0]), arena.expand(p[1]), arena.expand(p[2])]
    }
}

/// Joints on the path from the ground to `body`, root first.
pub fn path_to_ground(linkage: &Linkage, body: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut current = Some(body);
    // A validated tree has no cycles; the bound guards against a malformed one anyway.
    for _ in 0..=linkage.joints.len() {
        let Some(b) = current else { break };
        let Some(j) = linkage.parent_joint(b) else {
            break;
        };
        out.push(j);
        current = match linkage.joints[j].parent {
            BodyRef::Ground => None,
            BodyRef::Body(p) => Some(p),
        };
    }
    out.reverse();
    out
}

//! The generalized forces of a motion, τ = M(q) q̈ + C(q, q̇) q̇ + G(q), by a recursive
//! Newton–Euler pass over the kinematic tree (Luh, Walker and Paul; as RobCoGen and SYMORO
//! emit it), built as an expression DAG: velocities and accelerations outward from the ground
//! (which accelerates at −g, so gravity comes out with the rest), each body's inertial force
//! and moment, then forces inward and their projection on each joint axis. Every body costs a
//! fixed number of operations on top of its pose, so the cost grows about linearly with the
//! number of bodies — unlike C q̇ from the Christoffel symbols, whose C alone grows as n³ terms.
//!
//! Vectors are in the world frame (the poses of [`TreeKinematics`]); a body's moment is formed
//! in its own frame, where its inertia tensor is the spec's constant one. Each body's velocity,
//! acceleration, force and moment is handed to a [`Namer`], which may bind it to a name: a sum
//! that is named stays one value however often later bodies add to it, so the pass is linear
//! in the number of bodies rather than quadratic (the engine's canonical n-ary sums would
//! otherwise flatten ω₁ + q̇₂ + … into every descendant).

use super::dynamics::{body_inertia, planar_izz};

/// Where the pass builds its expressions, and how it names its intermediate vectors.
pub trait Namer {
    fn arena(&mut self) -> &mut Arena;
    /// `e`, or a named value standing for it (`label` says what it is).
    fn name(&mut self, label: &str, e: ExprId) -> ExprId;
}

/// Plain expressions, no names.
impl Namer for Arena {
    fn arena(&mut self) -> &mut Arena {
        self
    }
    fn name(&mut self, _label: &str, e: ExprId) -> ExprId {
        e
    }
}

fn name3(n: &mut dyn Namer, label: &str, v: V3) -> V3 {
    [
        n.name(&format!("{label}_x"), v[0]),
        n.name(&format!("{label}_y"), v[1]),
        n.name(&format!("{label}_z"), v[2]),
    ]
}
use super::kinematics::{TreeKinematics, V3};
use super::symbols::{CoordinateSymbols, translate};
use crate::sym::{Arena, ExprId};
use model_spec::{BodyRef, JointType, Kind, Linkage};

fn add(a: &mut Arena, x: &V3, y: &V3) -> V3 {
    [a.add2(x[0], y[0]), a.add2(x[1], y[1]), a.add2(x[2], y[2])]
}

fn sub(a: &mut Arena, x: &V3, y: &V3) -> V3 {
    [a.sub(x[0], y[0]), a.sub(x[1], y[1]), a.sub(x[2], y[2])]
}

fn scale(a: &mut Arena, x: &V3, s: ExprId) -> V3 {
    [a.mul2(x[0], s), a.mul2(x[1], s), a.mul2(x[2], s)]
}

pub(super) fn cross(a: &mut Arena, x: &V3, y: &V3) -> V3 {
    let c = |a: &mut Arena, i: usize, j: usize| {
        let p = a.mul2(x[i], y[j]);
        let q = a.mul2(x[j], y[i]);
        a.sub(p, q)
    };
    [c(a, 1, 2), c(a, 2, 0), c(a, 0, 1)]
}

pub(super) fn dot(a: &mut Arena, x: &V3, y: &V3) -> ExprId {
    let t: Vec<ExprId> = (0..3).map(|i| a.mul2(x[i], y[i])).collect();
    a.add(&t)
}

/// The ground's acceleration in both passes, −g: the ground accelerates upward at g, so every
/// body carries its weight as inertia.
fn ground_acceleration(a: &mut Arena, linkage: &Linkage) -> V3 {
    let g: V3 = [0, 1, 2].map(|d| translate(a, &linkage.gravity[d]));
    [a.neg(g[0]), a.neg(g[1]), a.neg(g[2])]
}

/// The acceleration of the point at `r` from a frame's origin: a + α × r + ω × (ω × r).
fn point_acceleration(a: &mut Arena, accel: &V3, alpha: &V3, omega: &V3, r: &V3) -> V3 {
    let ar = cross(a, alpha, r);
    let wr = cross(a, omega, r);
    let wwr = cross(a, omega, &wr);
    let sum = add(a, accel, &ar);
    add(a, &sum, &wwr)
}

/// A body's moment about its centre of mass, I α + ω × I ω, with ω, α and the inertia I in
/// the same frame; a planar body turns about z only (I_zz α, no gyroscopic term).
fn inertial_moment(
    a: &mut Arena,
    body: &model_spec::Body,
    planar: bool,
    omega: &V3,
    alpha: &V3,
) -> V3 {
    let z = a.zero();
    if planar {
        let izz = planar_izz(a, &body.inertia);
        return [z, z, a.mul2(izz, alpha[2])];
    }
    let inertia = body_inertia(a, &body.inertia);
    let iw = rotate(a, &inertia, omega, false);
    let ia = rotate(a, &inertia, alpha, false);
    let gyro = cross(a, omega, &iw);
    add(a, &ia, &gyro)
}

/// Rᵀ v (world to body frame) and R v (body to world).
pub(super) fn rotate(a: &mut Arena, r: &[[ExprId; 3]; 3], v: &V3, transpose: bool) -> V3 {
    let mut out = [a.zero(); 3];
    for (i, o) in out.iter_mut().enumerate() {
        let t: Vec<ExprId> = (0..3)
            .map(|k| {
                let m = if transpose { r[k][i] } else { r[i][k] };
                a.mul2(m, v[k])
            })
            .collect();
        *o = a.add(&t);
    }
    out
}

/// One body's motion: angular velocity and acceleration, and the acceleration of its frame's
/// origin, all in the world frame.
#[derive(Clone, Copy)]
struct Motion {
    origin: V3,
    omega: V3,
    alpha: V3,
    accel: V3,
}

/// τ_i for every tree coordinate, in model order, as expressions of q, `qd` and `qdd` (one
/// expression per coordinate each, e.g. the velocity and acceleration symbols, or any other
/// expressions for them).
pub fn generalized_forces(
    namer: &mut dyn Namer,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    com: &[V3],
    qd: &[ExprId],
    qdd: &[ExprId],
) -> Vec<ExprId> {
    let a = namer.arena();
    let z = a.zero();
    let ground = Motion {
        origin: [z; 3],
        omega: [z; 3],
        alpha: [z; 3],
        accel: ground_acceleration(a, linkage),
    };
    let nb = linkage.bodies.len();
    let mut motion: Vec<Option<Motion>> = vec![None; nb];
    // Outward: joints are in tree order (parent first).
    for (ji, joint) in linkage.joints.iter().enumerate() {
        let parent = match joint.parent {
            BodyRef::Ground => ground,
            BodyRef::Body(b) => motion[b].unwrap_or(ground),
        };
        let ci = tree.joint_coordinate[ji];
        let (v, w) = (qd[ci], qdd[ci]);
        let axis = tree.joint_axes[ji];
        let origin = tree.bodies[joint.child].position;
        let a = namer.arena();
        // The child frame's origin as a point moving with the parent (its joint point).
        let r = sub(a, &origin, &parent.origin);
        let mut accel = point_acceleration(a, &parent.accel, &parent.alpha, &parent.omega, &r);
        let (omega, alpha) = match joint.joint_type {
            JointType::Revolute => {
                let zv = scale(a, &axis, v);
                let omega = add(a, &parent.omega, &zv);
                let zw = scale(a, &axis, w);
                let coriolis = cross(a, &parent.omega, &zv);
                let alpha = add(a, &parent.alpha, &zw);
                (omega, add(a, &alpha, &coriolis))
            }
            JointType::Prismatic => {
                // Sliding along the axis: z q̈ + 2 ω × z q̇ on top of the carried acceleration.
                let zv = scale(a, &axis, v);
                let zw = scale(a, &axis, w);
                let c = cross(a, &parent.omega, &zv);
                let two = a.int(2);
                let c2 = scale(a, &c, two);
                accel = add(a, &accel, &zw);
                accel = add(a, &accel, &c2);
                (parent.omega, parent.alpha)
            }
        };
        let body = &linkage.bodies[joint.child].name;
        motion[joint.child] = Some(Motion {
            origin,
            omega: name3(namer, &format!("w_{body}"), omega),
            alpha: name3(namer, &format!("dw_{body}"), alpha),
            accel: name3(namer, &format!("a_{body}"), accel),
        });
    }
    let planar = linkage.kind == Kind::Planar;
    // Each body's inertial force and its moment about the body frame's origin.
    let mut force: Vec<V3> = Vec::with_capacity(nb);
    let mut moment: Vec<V3> = Vec::with_capacity(nb);
    for (bi, body) in linkage.bodies.iter().enumerate() {
        let m = motion[bi].unwrap_or(ground);
        let a = namer.arena();
        let mass = translate(a, &body.mass);
        let r = sub(a, &com[bi], &m.origin);
        let ac = point_acceleration(a, &m.accel, &m.alpha, &m.omega, &r);
        let f = scale(a, &ac, mass);
        let n = if planar {
            inertial_moment(a, body, true, &m.omega, &m.alpha)
        } else {
            // Formed in the body frame, where the inertia is the spec's constant tensor.
            let rot = tree.bodies[bi].rotation;
            let wl = rotate(a, &rot, &m.omega, true);
            let al = rotate(a, &rot, &m.alpha, true);
            let nl = inertial_moment(a, body, false, &wl, &al);
            rotate(a, &rot, &nl, false)
        };
        let rf = cross(a, &r, &f);
        let total = add(a, &n, &rf);
        moment.push(total);
        force.push(f);
    }
    // Inward: children before parents (reverse tree order), each body's totals named once.
    let mut tau = vec![z; coords.len()];
    for (ji, joint) in linkage.joints.iter().enumerate().rev() {
        let child = joint.child;
        let body = &linkage.bodies[child].name;
        let fc = name3(namer, &format!("f_{body}"), force[child]);
        let mc = name3(namer, &format!("n_{body}"), moment[child]);
        let ci = tree.joint_coordinate[ji];
        let axis = tree.joint_axes[ji];
        let a = namer.arena();
        tau[ci] = match joint.joint_type {
            JointType::Revolute => dot(a, &axis, &mc),
            JointType::Prismatic => dot(a, &axis, &fc),
        };
        if let BodyRef::Body(p) = joint.parent {
            let po = motion[p].unwrap_or(ground).origin;
            let co = motion[child].unwrap_or(ground).origin;
            let d = sub(a, &co, &po);
            let lever = cross(a, &d, &fc);
            let carried = add(a, &mc, &lever);
            moment[p] = add(a, &moment[p], &carried);
            force[p] = add(a, &force[p], &fc);
        }
    }
    tau
}

/// Body-frame motion of one body: its angular velocity and acceleration and the acceleration of
/// its frame's origin, in its own frame.
#[derive(Clone, Copy)]
struct LocalMotion {
    omega: V3,
    alpha: V3,
    accel: V3,
}

/// [`generalized_forces`] with every vector in the frame of the body it belongs to (Luh, Walker
/// and Paul's original form): a joint's rotation E (parent to child coordinates) is the
/// transpose of its fixed rotation times the rotation about its axis, so each step involves the
/// trigonometry of one joint angle only, and a body's inertia tensor and centre of mass are the
/// spec's constants. Cheaper than the world frame when rotations compound (spatial arms); the
/// emitter measures both.
pub fn generalized_forces_local(
    namer: &mut dyn Namer,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    qd: &[ExprId],
    qdd: &[ExprId],
) -> Vec<ExprId> {
    use super::kinematics::{rot_axis, rot_z, rpy, vec3};
    let planar = linkage.kind == Kind::Planar;
    let a = namer.arena();
    let z = a.zero();
    let ground = LocalMotion {
        omega: [z; 3],
        alpha: [z; 3],
        accel: ground_acceleration(a, linkage),
    };
    let nb = linkage.bodies.len();
    let mut motion: Vec<Option<LocalMotion>> = vec![None; nb];
    // Per joint: E (parent → child coordinates) and the child's origin in parent coordinates.
    let mut rotation: Vec<[[ExprId; 3]; 3]> = Vec::with_capacity(linkage.joints.len());
    let mut offset: Vec<V3> = Vec::with_capacity(linkage.joints.len());
    for (ji, joint) in linkage.joints.iter().enumerate() {
        let parent = match joint.parent {
            BodyRef::Ground => ground,
            BodyRef::Body(b) => motion[b].unwrap_or(ground),
        };
        let ci = tree.joint_coordinate[ji];
        let (v, w) = (qd[ci], qdd[ci]);
        let a = namer.arena();
        let q = a.sym(coords[ci].q);
        let origin = vec3(a, &joint.origin);
        // R_fix: the joint frame in the parent's; R = R_fix · Rot(axis, q) for a revolute.
        let fixed = if planar {
            let rz = translate(a, &joint.rotation[2]);
            rot_z(a, rz)
        } else {
            let r = vec3(a, &joint.rotation);
            rpy(a, &r)
        };
        let axis: V3 = [
            a.float(joint.axis[0]),
            a.float(joint.axis[1]),
            a.float(joint.axis[2]),
        ];
        let (r_pc, r_off) = match joint.joint_type {
            JointType::Revolute => {
                let m = rot_axis(a, joint.axis, q);
                let mut out = [[z; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        let t: Vec<ExprId> = (0..3).map(|k| a.mul2(fixed[i][k], m[k][j])).collect();
                        let s = a.add(&t);
                        out[i][j] = a.expand(s);
                    }
                }
                (out, origin)
            }
            JointType::Prismatic => {
                // The child frame keeps the joint frame's orientation and slides along the axis.
                let dir = rotate(a, &fixed, &axis, false);
                let step = scale(a, &dir, q);
                let off = add(a, &origin, &step);
                (fixed, off)
            }
        };
        // Parent's motion carried to the child's origin, in parent coordinates, then into the
        // child's: E = Rᵀ.
        let carried = point_acceleration(a, &parent.accel, &parent.alpha, &parent.omega, &r_off);
        let mut accel = rotate(a, &r_pc, &carried, true);
        let omega_p = rotate(a, &r_pc, &parent.omega, true);
        let alpha_p = rotate(a, &r_pc, &parent.alpha, true);
        let (omega, alpha) = match joint.joint_type {
            JointType::Revolute => {
                let zv = scale(a, &axis, v);
                let omega = add(a, &omega_p, &zv);
                let zw = scale(a, &axis, w);
                let coriolis = cross(a, &omega_p, &zv);
                let alpha = add(a, &alpha_p, &zw);
                (omega, add(a, &alpha, &coriolis))
            }
            JointType::Prismatic => {
                // The axis in child coordinates is the joint frame's axis (no rotation by q).
                let zv = scale(a, &axis, v);
                let zw = scale(a, &axis, w);
                let c = cross(a, &omega_p, &zv);
                let two = a.int(2);
                let c2 = scale(a, &c, two);
                accel = add(a, &accel, &zw);
                accel = add(a, &accel, &c2);
                (omega_p, alpha_p)
            }
        };
        let body = &linkage.bodies[joint.child].name;
        motion[joint.child] = Some(LocalMotion {
            omega: name3(namer, &format!("w_{body}"), omega),
            alpha: name3(namer, &format!("dw_{body}"), alpha),
            accel: name3(namer, &format!("a_{body}"), accel),
        });
        rotation.push(r_pc);
        offset.push(r_off);
    }
    // Each body's inertial force and moment about its origin, in its own frame.
    let mut force: Vec<V3> = Vec::with_capacity(nb);
    let mut moment: Vec<V3> = Vec::with_capacity(nb);
    for (bi, body) in linkage.bodies.iter().enumerate() {
        let m = motion[bi].unwrap_or(ground);
        let a = namer.arena();
        let mass = translate(a, &body.mass);
        let c = vec3(a, &body.com);
        let ac = point_acceleration(a, &m.accel, &m.alpha, &m.omega, &c);
        let f = scale(a, &ac, mass);
        let n = inertial_moment(a, body, planar, &m.omega, &m.alpha);
        let cf = cross(a, &c, &f);
        moment.push(add(a, &n, &cf));
        force.push(f);
    }
    // Inward, children before parents: a child's force and moment in its parent's frame.
    let mut tau = vec![z; coords.len()];
    for (ji, joint) in linkage.joints.iter().enumerate().rev() {
        let child = joint.child;
        let body = &linkage.bodies[child].name;
        let fc = name3(namer, &format!("f_{body}"), force[child]);
        let nc = name3(namer, &format!("n_{body}"), moment[child]);
        let ci = tree.joint_coordinate[ji];
        let a = namer.arena();
        let axis: V3 = [
            a.float(joint.axis[0]),
            a.float(joint.axis[1]),
            a.float(joint.axis[2]),
        ];
        tau[ci] = match joint.joint_type {
            JointType::Revolute => dot(a, &axis, &nc),
            JointType::Prismatic => dot(a, &axis, &fc),
        };
        if let BodyRef::Body(p) = joint.parent {
            let fp = rotate(a, &rotation[ji], &fc, false);
            let np = rotate(a, &rotation[ji], &nc, false);
            let lever = cross(a, &offset[ji], &fp);
            let carried = add(a, &np, &lever);
            moment[p] = add(a, &moment[p], &carried);
            force[p] = add(a, &force[p], &fp);
        }
    }
    tau
}

//! Lagrangian dynamics of the kinematic tree: the mass matrix M(q) from the centre-of-mass and
//! angular-velocity Jacobians (chains longer than [`EXPANDED_UP_TO`] take it from the
//! composite-rigid-body pass of [`super::crba`]), the Coriolis matrix C(q, q̇) from Christoffel symbols of M (so that
//! Ṁ − 2C is skew-symmetric by construction), gravity G(q) = ∂V/∂q, and the energies. Every
//! entry is expanded so that it reads in relative angles (cos Q3) like the paper.

use crate::sym::{Arena, ExprId};
use model_spec::{Inertia, JointType, Kind, Linkage};

use super::kinematics::{M3, TreeKinematics, V3, path_to_ground, vec3};
use super::symbols::{CoordinateSymbols, translate};
use super::{EXPANDED_UP_TO, crba, drives};

/// The tree-coordinate dynamics.
#[derive(Debug, Clone)]
pub struct TreeDynamics {
    /// World centre of mass of each body.
    pub com: Vec<V3>,
    /// M(q), N×N, symmetric.
    pub mass_matrix: Vec<Vec<ExprId>>,
    /// C(q, q̇), N×N, from Christoffel symbols.
    pub coriolis: Vec<Vec<ExprId>>,
    /// G(q) = ∂V/∂q.
    pub gravity: Vec<ExprId>,
    /// Each coordinate's drive inertia (already on M's diagonal; zero without a drive).
    pub drive_inertia: Vec<ExprId>,
    /// Joint friction τ_f(q̇), in the velocity symbols (zero without a drive).
    pub friction: Vec<ExprId>,
    pub kinetic_energy: ExprId,
    pub potential_energy: ExprId,
}

/// The inertia tensor about the centre of mass in the body frame.
pub(crate) fn body_inertia(arena: &mut Arena, inertia: &Inertia) -> M3 {
    let z = arena.zero();
    match inertia {
        Inertia::Planar(izz) => {
            let izz = translate(arena, izz);
            [[z, z, z], [z, z, z], [z, z, izz]]
        }
        Inertia::Full(v) => {
            let e: Vec<ExprId> = v.iter().map(|x| translate(arena, x)).collect();
            // [ixx, iyy, izz, ixy, ixz, iyz]
            [[e[0], e[3], e[4]], [e[3], e[1], e[5]], [e[4], e[5], e[2]]]
        }
    }
}

/// A planar body's moment of inertia about z through its centre of mass (a full tensor's
/// I_zz when one is given).
pub(crate) fn planar_izz(arena: &mut Arena, inertia: &Inertia) -> ExprId {
    match inertia {
        Inertia::Planar(e) => translate(arena, e),
        Inertia::Full(v) => translate(arena, &v[2]),
    }
}

pub fn derive(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
) -> TreeDynamics {
    let n = coords.len();
    let zero = arena.zero();
    let planar = linkage.kind == Kind::Planar;
    let gravity_vec = vec3(arena, &linkage.gravity);
    let mut mass = vec![vec![zero; n]; n];
    let mut potential_terms = Vec::new();
    let mut com_world = Vec::with_capacity(linkage.bodies.len());
    for (bi, body) in linkage.bodies.iter().enumerate() {
        let local = vec3(arena, &body.com);
        let p = tree.point(arena, bi, &local);
        com_world.push(p);
        let m = translate(arena, &body.mass);
        // V = −m g·p
        let gp: Vec<ExprId> = (0..3).map(|d| arena.mul2(gravity_vec[d], p[d])).collect();
        let gdotp = arena.add(&gp);
        let mut mg = arena.mul2(m, gdotp);
        mg = arena.neg(mg);
        potential_terms.push(mg);
        // Linear-velocity Jacobian columns.
        let jv: Vec<V3> = coords
            .iter()
            .map(|c| {
                [
                    arena.diff(p[0], c.q),
                    arena.diff(p[1], c.q),
                    arena.diff(p[2], c.q),
                ]
            })
            .collect();
        // Angular-velocity Jacobian columns: the world axis of each revolute ancestor.
        let path = path_to_ground(linkage, bi);
        let jw: Vec<Option<V3>> = (0..n)
            .map(|i| {
                let j = coords[i].joint;
                (path.contains(&j) && linkage.joints[j].joint_type == JointType::Revolute)
                    .then(|| tree.joint_axes[j])
            })
            .collect();
        // Rotational energy ½ ωᵀ R I Rᵀ ω is evaluated in the body frame, (Rᵀω)ᵀ I (Rᵀω), so the
        // inertia stays the spec's constant tensor instead of a rotated symbolic one.
        let z = arena.zero();
        let iw = if planar {
            let izz = planar_izz(arena, &body.inertia);
            [[z, z, z], [z, z, z], [z, z, izz]]
        } else {
            body_inertia(arena, &body.inertia)
        };
        let jw: Vec<Option<V3>> = if planar {
            jw
        } else {
            let r = tree.bodies[bi].rotation;
            jw.into_iter()
                .map(|col| {
                    col.map(|a| {
                        let mut out = [z; 3];
                        for (k, o) in out.iter_mut().enumerate() {
                            let t: Vec<ExprId> =
                                (0..3).map(|d| arena.mul2(r[d][k], a[d])).collect();
                            let sum = arena.add(&t);
                            *o = arena.expand(sum);
                        }
                        out
                    })
                })
                .collect()
        };
        for i in 0..n {
            for j in i..n {
                let dot: Vec<ExprId> = (0..3).map(|d| arena.mul2(jv[i][d], jv[j][d])).collect();
                let dot = arena.add(&dot);
                let mut terms = vec![arena.mul2(m, dot)];
                if let (Some(a), Some(b)) = (jw[i], jw[j]) {
                    for r in 0..3 {
                        for s in 0..3 {
                            terms.push(arena.mul(&[a[r], iw[r][s], b[s]]));
                        }
                    }
                }
                let t = arena.add(&terms);
                let sum = arena.add2(mass[i][j], t);
                mass[i][j] = sum;
            }
        }
    }
    // Both indices are needed: the upper triangle is expanded and mirrored.
    #[allow(clippy::needless_range_loop)]
    for i in 0..n {
        for j in i..n {
            let e = arena.expand(mass[i][j]);
            mass[i][j] = e;
            mass[j][i] = e;
        }
    }
    let v = arena.add(&potential_terms);
    let potential = arena.expand(v);
    let gravity: Vec<ExprId> = coords
        .iter()
        .map(|c| {
            let d = arena.diff(potential, c.q);
            arena.expand(d)
        })
        .collect();
    // ∂M_ij/∂q_k of the Jacobian form, memoised by the arena. A long chain's emitted M comes
    // from the composite-rigid-body pass (about n² operations against n³), but its
    // derivatives are larger than these: C of a 20-link chain costs 37k operations from the
    // Jacobian form and 234k from the composite one.
    let mut dm = vec![vec![vec![zero; n]; n]; n];
    for i in 0..n {
        for j in i..n {
            for (k, c) in coords.iter().enumerate() {
                let d = arena.diff(mass[i][j], c.q);
                let d = arena.expand(d);
                dm[i][j][k] = d;
                dm[j][i][k] = d;
            }
        }
    }
    let half = arena.rational(1, 2);
    let mut coriolis = vec![vec![zero; n]; n];
    for i in 0..n {
        for j in 0..n {
            let mut terms = Vec::new();
            for (k, c) in coords.iter().enumerate() {
                let a = arena.add2(dm[i][j][k], dm[i][k][j]);
                let christoffel = arena.sub(a, dm[j][k][i]);
                if arena.is_zero(christoffel) {
                    continue;
                }
                let qd = arena.sym(c.qd);
                terms.push(arena.mul(&[half, christoffel, qd]));
            }
            let s = arena.add(&terms);
            coriolis[i][j] = arena.expand(s);
        }
    }
    // Long chains take M from the composite-rigid-body pass; up to EXPANDED_UP_TO joints the
    // Jacobian form costs fewer operations after CSE (the UR5's M: 1169 against 1598).
    if n > EXPANDED_UP_TO {
        mass = crba::mass_matrix(arena, linkage, coords, tree, &com_world);
    }
    // Drive inertia on the diagonal (constant: C and G do not change).
    let drive_inertia = drives::inertia(arena, linkage, coords);
    for (i, a) in drive_inertia.iter().enumerate() {
        if !arena.is_zero(*a) {
            let m = arena.add2(mass[i][i], *a);
            mass[i][i] = arena.expand(m);
        }
    }
    let qd_syms: Vec<ExprId> = coords.iter().map(|c| arena.sym(c.qd)).collect();
    let friction = drives::friction(arena, linkage, coords, &qd_syms);
    let mut ke_terms = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (a, b) = (arena.sym(coords[i].qd), arena.sym(coords[j].qd));
            ke_terms.push(arena.mul(&[half, mass[i][j], a, b]));
        }
    }
    let ke = arena.add(&ke_terms);
    let kinetic_energy = arena.expand(ke);
    TreeDynamics {
        com: com_world,
        mass_matrix: mass,
        coriolis,
        gravity,
        drive_inertia,
        friction,
        kinetic_energy,
        potential_energy: potential,
    }
}

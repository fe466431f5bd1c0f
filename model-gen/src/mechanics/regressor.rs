//! The generalized forces written linear in the *standard* parameters: τ_tree = Y(q, q̇, q̈) θ,
//! one column of Y per parameter. Per body, in the body frame: the mass m, the first moment
//! m·c (3) and the inertia about the body-frame origin I_o = I_c + m(|c|² 𝟙 − c cᵀ) (6); a
//! planar body keeps the four that can act in its plane (I_o,zz, m·c_x, m·c_y, m). Per drive:
//! its inertia (armature + G²·J), and, where the drive has friction, the viscous and Coulomb
//! coefficients (Coulomb through the smooth sign σ(v) = v / √(v² + v_s²) of [`super::drives`]).
//!
//! Each column is the Newton–Euler wrench of one unit parameter at the body-frame origin,
//! projected on the joints (τ_i = J_iᵀ f + ω_iᵀ n): with the origin's acceleration a (gravity
//! as the ground's upward acceleration, a − g), ω, α and R the body's world rotation,
//! m → f = a − g; m·c_k → f = α × r_k + ω × (ω × r_k), n = r_k × (a − g), r_k = R e_k;
//! I_o → n = R (E α_b + ω_b × E ω_b) with α_b, ω_b in the body frame. Velocities and
//! accelerations come from the tree's poses by differentiation (so every joint type and the
//! closures' tree is covered by the same few lines); the projection through the closures
//! (Sᵀ Y) and the minimal base set are the emitter's and [`crate::identify`]'s.
//!
//! The order of the parameters is the preference order of the base-parameter step: bodies in
//! spec order (a parent before its children, so a child's dependent parameters are regrouped
//! into its parent's, as Gautier and Khalil's rules do), inertia before first moments before
//! mass, then the drives.

use super::kinematics::{TreeKinematics, V3, path_to_ground, vec3};
use super::rnea::cross;
use super::symbols::{CoordinateSymbols, translate};
use crate::sym::{Arena, ExprId};
use model_spec::{JointType, Kind, Linkage};

/// What a standard parameter is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StandardKind {
    Mass {
        body: usize,
    },
    /// m·c along body axis 0, 1 or 2.
    FirstMoment {
        body: usize,
        axis: usize,
    },
    /// I_o entry (row, column), row ≤ column, about the body-frame origin.
    Inertia {
        body: usize,
        axes: (usize, usize),
    },
    /// A drive's inertia at its joint (armature + G²·J_rotor, or the armature behind a spring).
    DriveInertia {
        coordinate: usize,
    },
    Viscous {
        coordinate: usize,
    },
    Coulomb {
        coordinate: usize,
    },
}

/// One standard parameter: its readable name and its value under the spec's parameters.
#[derive(Debug, Clone)]
pub struct StandardParameter {
    /// `m_link2`, `mx_link2`, `izz_link2`, `ia_Q1`, `fv_Q1`, `fc_Q1`: spec names, used only as
    /// text (never as identifiers).
    pub name: String,
    pub kind: StandardKind,
    /// The value, over the model's parameter symbols.
    pub value: ExprId,
}

/// The tree regressor.
#[derive(Debug, Clone)]
pub struct TreeRegressor {
    pub parameters: Vec<StandardParameter>,
    /// `columns[k][i]`: the generalized force on tree coordinate i per unit of parameter k,
    /// over the coordinate, velocity and acceleration symbols.
    pub columns: Vec<Vec<ExprId>>,
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// d/dt of an expression in q and q̇: Σ_k ∂e/∂q_k q̇_k + ∂e/∂q̇_k q̈_k.
fn time_derivative(a: &mut Arena, e: ExprId, coords: &[CoordinateSymbols]) -> ExprId {
    let mut terms = Vec::new();
    for c in coords {
        let dq = a.diff(e, c.q);
        if !a.is_zero(dq) {
            let v = a.sym(c.qd);
            terms.push(a.mul2(dq, v));
        }
        let dv = a.diff(e, c.qd);
        if !a.is_zero(dv) {
            let acc = a.sym(c.qdd);
            terms.push(a.mul2(dv, acc));
        }
    }
    a.add(&terms)
}

fn dot(a: &mut Arena, x: &V3, y: &V3) -> ExprId {
    let t: Vec<ExprId> = (0..3).map(|i| a.mul2(x[i], y[i])).collect();
    a.add(&t)
}

fn linear_combination(a: &mut Arena, vectors: &[V3], weights: &[ExprId]) -> V3 {
    let mut out = [a.zero(); 3];
    for (d, o) in out.iter_mut().enumerate() {
        let t: Vec<ExprId> = vectors
            .iter()
            .zip(weights)
            .map(|(v, w)| a.mul2(v[d], *w))
            .collect();
        *o = a.add(&t);
    }
    out
}

/// The motion of one body's frame origin, and how a wrench there reaches the coordinates.
struct BodyMotion {
    /// ∂o/∂q_i, and the world axis of each revolute ancestor (zero otherwise).
    jv: Vec<V3>,
    jw: Vec<V3>,
    omega: V3,
    alpha: V3,
    /// a − g.
    accel: V3,
    rotation: [[ExprId; 3]; 3],
}

impl BodyMotion {
    fn new(
        a: &mut Arena,
        linkage: &Linkage,
        coords: &[CoordinateSymbols],
        tree: &TreeKinematics,
        body: usize,
    ) -> BodyMotion {
        let pose = tree.bodies[body];
        let zero = a.zero();
        let path = path_to_ground(linkage, body);
        let jv: Vec<V3> = coords
            .iter()
            .map(|c| [0, 1, 2].map(|d| a.diff(pose.position[d], c.q)))
            .collect();
        let jw: Vec<V3> = coords
            .iter()
            .map(|c| {
                let j = c.joint;
                if path.contains(&j) && linkage.joints[j].joint_type == JointType::Revolute {
                    tree.joint_axes[j]
                } else {
                    [zero; 3]
                }
            })
            .collect();
        let qd: Vec<ExprId> = coords.iter().map(|c| a.sym(c.qd)).collect();
        let v = linear_combination(a, &jv, &qd);
        let omega = linear_combination(a, &jw, &qd);
        let g = vec3(a, &linkage.gravity);
        let accel = [0, 1, 2].map(|d| {
            let dv = time_derivative(a, v[d], coords);
            a.sub(dv, g[d])
        });
        let alpha = [0, 1, 2].map(|d| time_derivative(a, omega[d], coords));
        BodyMotion {
            jv,
            jw,
            omega,
            alpha,
            accel,
            rotation: pose.rotation,
        }
    }

    /// τ_i = J_iᵀ f + ω_iᵀ n over every coordinate.
    fn project(&self, a: &mut Arena, f: &V3, n: &V3) -> Vec<ExprId> {
        self.jv
            .iter()
            .zip(&self.jw)
            .map(|(jv, jw)| {
                let x = dot(a, jv, f);
                let y = dot(a, jw, n);
                a.add2(x, y)
            })
            .collect()
    }

    fn column_of_rotation(&self, k: usize) -> V3 {
        [
            self.rotation[0][k],
            self.rotation[1][k],
            self.rotation[2][k],
        ]
    }

    /// R v (body → world) or Rᵀ v.
    fn rotate(&self, a: &mut Arena, v: &V3, transpose: bool) -> V3 {
        let r = &self.rotation;
        [0, 1, 2].map(|i| {
            let t: Vec<ExprId> = (0..3)
                .map(|k| {
                    let m = if transpose { r[k][i] } else { r[i][k] };
                    a.mul2(m, v[k])
                })
                .collect();
            a.add(&t)
        })
    }
}

/// The tree regressor of `linkage` and the standard parameters' values.
pub fn derive(
    a: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    tree: &TreeKinematics,
    drive_inertia: &[ExprId],
) -> TreeRegressor {
    let planar = linkage.kind == Kind::Planar;
    let n = coords.len();
    let zero = a.zero();
    let mut parameters = Vec::new();
    let mut columns = Vec::new();
    for (bi, body) in linkage.bodies.iter().enumerate() {
        let motion = BodyMotion::new(a, linkage, coords, tree, bi);
        let m = translate(a, &body.mass);
        let c = vec3(a, &body.com);
        let ic = super::dynamics::body_inertia(a, &body.inertia);
        let planar_izz = super::dynamics::planar_izz(a, &body.inertia);
        let c2: Vec<ExprId> = (0..3).map(|d| a.pow(c[d], 2)).collect();
        // Inertia about the origin (parallel axes).
        let inertia_axes: Vec<(usize, usize)> = if planar {
            vec![(2, 2)]
        } else {
            vec![(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
        };
        for (r, s) in inertia_axes {
            let value = if r == s {
                let others: Vec<ExprId> = (0..3).filter(|d| *d != r).map(|d| c2[d]).collect();
                let sum = a.add(&others);
                let shift = a.mul2(m, sum);
                let base = if planar { planar_izz } else { ic[r][r] };
                a.add2(base, shift)
            } else {
                let cc = a.mul(&[m, c[r], c[s]]);
                a.sub(ic[r][s], cc)
            };
            // n = R (E α_b + ω_b × E ω_b), E the symmetric unit at (r, s).
            let n_world = if planar {
                [zero, zero, motion.alpha[2]]
            } else {
                let wb = motion.rotate(a, &motion.omega, true);
                let ab = motion.rotate(a, &motion.alpha, true);
                let unit = |v: &V3, a: &mut Arena| -> V3 {
                    let mut out = [a.zero(); 3];
                    if r == s {
                        out[r] = v[r];
                    } else {
                        out[r] = v[s];
                        out[s] = v[r];
                    }
                    out
                };
                let ea = unit(&ab, a);
                let ew = unit(&wb, a);
                let gyro = cross(a, &wb, &ew);
                let nb = [0, 1, 2].map(|d| a.add2(ea[d], gyro[d]));
                motion.rotate(a, &nb, false)
            };
            let name = format!("i{}{}_{}", AXES[r], AXES[s], body.name);
            columns.push(motion.project(a, &[zero; 3], &n_world));
            parameters.push(StandardParameter {
                name,
                kind: StandardKind::Inertia {
                    body: bi,
                    axes: (r, s),
                },
                value,
            });
        }
        let moment_axes: &[usize] = if planar { &[0, 1] } else { &[0, 1, 2] };
        for &k in moment_axes {
            let rk = motion.column_of_rotation(k);
            let ar = cross(a, &motion.alpha, &rk);
            let wr = cross(a, &motion.omega, &rk);
            let wwr = cross(a, &motion.omega, &wr);
            let f = [0, 1, 2].map(|d| a.add2(ar[d], wwr[d]));
            let nvec = cross(a, &rk, &motion.accel);
            columns.push(motion.project(a, &f, &nvec));
            parameters.push(StandardParameter {
                name: format!("m{}_{}", AXES[k], body.name),
                kind: StandardKind::FirstMoment { body: bi, axis: k },
                value: a.mul2(m, c[k]),
            });
        }
        columns.push(motion.project(a, &motion.accel, &[zero; 3]));
        parameters.push(StandardParameter {
            name: format!("m_{}", body.name),
            kind: StandardKind::Mass { body: bi },
            value: m,
        });
    }
    for (i, c) in coords.iter().enumerate() {
        let Some(d) = &linkage.joints[c.joint].drive else {
            continue;
        };
        let unit_at = |a: &mut Arena, e: ExprId| -> Vec<ExprId> {
            let mut col = vec![a.zero(); n];
            col[i] = e;
            col
        };
        let qdd = a.sym(c.qdd);
        columns.push(unit_at(a, qdd));
        parameters.push(StandardParameter {
            name: format!("ia_{}", c.name),
            kind: StandardKind::DriveInertia { coordinate: i },
            value: drive_inertia[i],
        });
        let viscous = translate(a, &d.viscous);
        let coulomb = translate(a, &d.coulomb);
        if a.is_zero(viscous) && a.is_zero(coulomb) {
            // A drive without friction: its friction columns would only stand for zero.
            continue;
        }
        let v = a.sym(c.qd);
        columns.push(unit_at(a, v));
        parameters.push(StandardParameter {
            name: format!("fv_{}", c.name),
            kind: StandardKind::Viscous { coordinate: i },
            value: viscous,
        });
        let vs = translate(a, &d.coulomb_velocity);
        let v2 = a.pow(v, 2);
        let vs2 = a.pow(vs, 2);
        let r = a.add2(v2, vs2);
        let root = a.sqrt(r);
        let sign = a.div(v, root);
        columns.push(unit_at(a, sign));
        parameters.push(StandardParameter {
            name: format!("fc_{}", c.name),
            kind: StandardKind::Coulomb { coordinate: i },
            value: coulomb,
        });
    }
    TreeRegressor {
        parameters,
        columns,
    }
}

//! Tree dynamics of the cut-open linkage (every coordinate free): the energies
//! K = ½ Σ [m v_c·v_c + ωᵀ (R I Rᵀ) ω] and V = −Σ m g·p_c, the mass matrix
//! M = Σ m J_vᵀ J_v + J_ωᵀ I_w J_ω, the Christoffel Coriolis matrix, and the gravity vector
//! G = −Σ m J_vᵀ g. Body velocities come from differentiating the world poses with dual
//! numbers (v_c = ṗ_c, ω = vee(Ṙ Rᵀ)); derivatives of M from evaluating it on dual numbers.

use crate::error::Error;
use crate::model::NumericModel;
use crate::number::{Real, constant, lift, seed, seed_axis};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// A body's motion along a coordinate velocity: COM velocity, absolute angular velocity and
/// the body's world rotation, all in the world frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BodyMotion<T: Real> {
    pub com_velocity: Vector3<T>,
    pub angular_velocity: Vector3<T>,
    pub rotation: Matrix3<T>,
}

/// The tree dynamics terms at one state, computed together because they share the Jacobians.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeDynamics {
    pub mass: DMatrix<f64>,
    /// C(q, q̇) q̇, from Lagrange's equations: Ṁ q̇ − ∂K/∂q.
    pub coriolis: DVector<f64>,
    pub gravity: DVector<f64>,
    /// Joint friction τ_f(q̇) of the drives (zero without drives).
    pub friction: DVector<f64>,
}

/// Checks that a coordinate vector has the model's length.
pub(crate) fn check_len(what: &'static str, x: &[f64], expected: usize) -> Result<(), Error> {
    if x.len() != expected {
        return Err(Error::Dimension {
            what,
            expected,
            got: x.len(),
        });
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: what.to_string(),
        });
    }
    Ok(())
}

fn unit_t<T: Real>(n: usize, k: usize) -> Vec<T> {
    (0..n)
        .map(|i| if i == k { T::one() } else { T::zero() })
        .collect()
}

impl NumericModel {
    /// Every body's motion at `q` moving with `qd`.
    pub(crate) fn body_motions<T: Real>(&self, q: &[T], qd: &[T]) -> Vec<BodyMotion<T>> {
        let poses = self.body_poses(&seed(q, qd));
        poses
            .iter()
            .zip(&self.bodies)
            .map(|(pose, body)| {
                let com = pose.transform_point(&body.com);
                let rotation = pose.rotation.map(|x| x.re);
                let rate = pose.rotation.map(|x| x.eps);
                // Ṙ Rᵀ is skew-symmetric; average both halves so round-off stays symmetric.
                let w = rate * rotation.transpose();
                let half = constant::<T>(0.5);
                BodyMotion {
                    com_velocity: com.map(|x| x.eps),
                    angular_velocity: Vector3::new(
                        (w[(2, 1)] - w[(1, 2)]) * half,
                        (w[(0, 2)] - w[(2, 0)]) * half,
                        (w[(1, 0)] - w[(0, 1)]) * half,
                    ),
                    rotation,
                }
            })
            .collect()
    }

    /// The inertia tensor of `body` about its COM in world axes: R I Rᵀ.
    fn world_inertia<T: Real>(&self, body: usize, rotation: &Matrix3<T>) -> Matrix3<T> {
        rotation * self.bodies[body].inertia.map(constant::<T>) * rotation.transpose()
    }

    pub(crate) fn kinetic_energy_of<T: Real>(&self, q: &[T], qd: &[T]) -> T {
        let mut k = T::zero();
        for (b, m) in self.body_motions(q, qd).iter().enumerate() {
            let mass = constant::<T>(self.bodies[b].mass);
            let w = m.angular_velocity;
            k += (m.com_velocity.dot(&m.com_velocity) * mass
                + w.dot(&(self.world_inertia(b, &m.rotation) * w)))
                * constant::<T>(0.5);
        }
        // Each drive's inertia turns with its own coordinate: ½ a q̇².
        for (d, v) in self.drives.iter().zip(qd) {
            k += *v * *v * constant::<T>(0.5 * d.inertia);
        }
        k
    }

    pub(crate) fn potential_energy_of<T: Real>(&self, q: &[T]) -> T {
        let g = self.gravity.map(constant::<T>);
        let mut v = T::zero();
        for (b, p) in self.com_positions(q).iter().enumerate() {
            v -= g.dot(p) * self.bodies[b].mass;
        }
        v
    }

    /// Per coordinate k, every body's motion along e_k: the columns of the body Jacobians.
    fn jacobian_columns<T: Real>(&self, q: &[T]) -> Vec<Vec<BodyMotion<T>>> {
        let n = self.n();
        (0..n)
            .map(|k| self.body_motions(q, &unit_t(n, k)))
            .collect()
    }

    fn mass_from_columns<T: Real>(&self, columns: &[Vec<BodyMotion<T>>]) -> DMatrix<T> {
        let n = columns.len();
        let mut m = DMatrix::from_element(n, n, T::zero());
        if n == 0 {
            return m;
        }
        for (b, body) in self.bodies.iter().enumerate() {
            let mass = constant::<T>(body.mass);
            let iw = self.world_inertia(b, &columns[0][b].rotation);
            for i in 0..n {
                for j in i..n {
                    let (ci, cj) = (&columns[i][b], &columns[j][b]);
                    let value = ci.com_velocity.dot(&cj.com_velocity) * mass
                        + ci.angular_velocity.dot(&(iw * cj.angular_velocity));
                    m[(i, j)] += value;
                    if i != j {
                        m[(j, i)] += value;
                    }
                }
            }
        }
        for (k, d) in self.drives.iter().enumerate() {
            m[(k, k)] += constant::<T>(d.inertia);
        }
        m
    }

    pub(crate) fn mass_matrix_of<T: Real>(&self, q: &[T]) -> DMatrix<T> {
        self.mass_from_columns(&self.jacobian_columns(q))
    }

    /// The mass matrix M(q).
    pub fn mass_matrix(&self, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("q", q, self.n())?;
        Ok(self.mass_matrix_of(q))
    }

    /// The directional derivative Σ_k ∂M/∂q_k · dir_k; with `dir = q̇` this is Ṁ.
    pub fn mass_matrix_rate(&self, q: &[f64], dir: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("q", q, self.n())?;
        check_len("dir", dir, self.n())?;
        Ok(self.mass_matrix_of(&seed(q, dir)).map(|x| x.eps))
    }

    /// ∂M/∂q_k for every k.
    pub fn mass_matrix_partials(&self, q: &[f64]) -> Result<Vec<DMatrix<f64>>, Error> {
        check_len("q", q, self.n())?;
        Ok((0..self.n())
            .map(|k| self.mass_matrix_of(&seed_axis(q, k)).map(|x| x.eps))
            .collect())
    }

    /// The Christoffel Coriolis matrix
    /// C_ij = Σ_k ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k, for which Ṁ − 2C is skew.
    pub fn coriolis_matrix(&self, q: &[f64], qd: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("qd", qd, self.n())?;
        let dm = self.mass_matrix_partials(q)?;
        let n = self.n();
        Ok(DMatrix::from_fn(n, n, |i, j| {
            (0..n)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
                .sum()
        }))
    }

    /// ∂K/∂q at (q, q̇), differentiating the kinetic energy itself (not M).
    pub fn kinetic_energy_gradient(&self, q: &[f64], qd: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        let qd = lift(qd);
        Ok(DVector::from_fn(self.n(), |i, _| {
            self.kinetic_energy_of(&seed_axis(q, i), &qd).eps
        }))
    }

    /// C q̇ by Lagrange's equations, independently of the Christoffel construction:
    /// d/dt(∂K/∂q̇) − ∂K/∂q = M q̈ + Ṁ q̇ − ∂K/∂q.
    pub fn coriolis_vector(&self, q: &[f64], qd: &[f64]) -> Result<DVector<f64>, Error> {
        let mdot = self.mass_matrix_rate(q, qd)?;
        Ok(mdot * DVector::from_column_slice(qd) - self.kinetic_energy_gradient(q, qd)?)
    }

    /// G(q) = −Σ m J_vᵀ g, from the COM Jacobians.
    pub fn gravity_vector(&self, q: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("q", q, self.n())?;
        Ok(self.gravity_from_columns(&self.jacobian_columns(q)))
    }

    fn gravity_from_columns(&self, columns: &[Vec<BodyMotion<f64>>]) -> DVector<f64> {
        DVector::from_fn(columns.len(), |k, _| {
            -columns[k]
                .iter()
                .zip(&self.bodies)
                .map(|(c, b)| b.mass * self.gravity.dot(&c.com_velocity))
                .sum::<f64>()
        })
    }

    /// ∂V/∂q, differentiating the potential energy itself.
    pub fn potential_gradient(&self, q: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("q", q, self.n())?;
        Ok(DVector::from_fn(self.n(), |i, _| {
            self.potential_energy_of(&seed_axis(q, i)).eps
        }))
    }

    /// K(q, q̇).
    pub fn kinetic_energy(&self, q: &[f64], qd: &[f64]) -> Result<f64, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        Ok(self.kinetic_energy_of(q, qd))
    }

    /// V(q).
    pub fn potential_energy(&self, q: &[f64]) -> Result<f64, Error> {
        check_len("q", q, self.n())?;
        Ok(self.potential_energy_of(q))
    }

    /// dE/dt along the motion (q, q̇, q̈), differentiating K and V in time with dual numbers.
    pub fn energy_rate(&self, q: &[f64], qd: &[f64], qdd: &[f64]) -> Result<f64, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        check_len("qdd", qdd, self.n())?;
        let qt = seed(q, qd);
        Ok(self.kinetic_energy_of(&qt, &seed(qd, qdd)).eps + self.potential_energy_of(&qt).eps)
    }

    /// M, C q̇ and G at one state, sharing the Jacobian evaluation.
    pub fn tree_dynamics(&self, q: &[f64], qd: &[f64]) -> Result<TreeDynamics, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        let columns = self.jacobian_columns(q);
        Ok(TreeDynamics {
            mass: self.mass_from_columns(&columns),
            coriolis: self.coriolis_vector(q, qd)?,
            gravity: self.gravity_from_columns(&columns),
            friction: self.friction(qd),
        })
    }

    /// τ_f(q̇), per coordinate.
    pub fn friction(&self, qd: &[f64]) -> DVector<f64> {
        DVector::from_fn(self.n(), |k, _| {
            self.drives.get(k).map_or(0.0, |d| d.friction(qd[k]))
        })
    }
}

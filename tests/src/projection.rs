//! The closed-chain dynamics in the actuated coordinates. With q̇ = S q̇_a,
//! S = [I; −Φ_p⁻¹ Φ_a] and q̈ = S q̈_a + Ṡ q̇_a, the tree dynamics M q̈ + C q̇ + G = τ + Φ_qᵀ λ
//! projected by Sᵀ (Φ_q S = 0 removes λ) give M_r q̈_a + h_r = τ_a with M_r = SᵀMS,
//! h_r = Sᵀ(M Ṡq̇_a + C q̇ + G). The multipliers come from the KKT system
//! [M Φ_qᵀ; Φ_q 0][q̈; −λ] = [τ_full − C q̇ − G; −Φ̇_q q̇].

use crate::assembly::normalised_determinant;
use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::NumericModel;
use crate::number::{lift, seed, seed_axis};
use nalgebra::{DMatrix, DVector};

/// Below this normalised determinant Φ_p (or the KKT matrix) counts as singular.
const SINGULAR: f64 = 1e-12;

/// M_r q̈_a + h_r = τ_a, and the gravity part G_r of h_r.
#[derive(Debug, Clone, PartialEq)]
pub struct ReducedDynamics {
    pub mass: DMatrix<f64>,
    pub bias: DVector<f64>,
    pub gravity: DVector<f64>,
}

/// The KKT solution: full accelerations and the closure multipliers. As Φ = p_a − p_b,
/// Φ_qᵀ λ = J_aᵀ λ − J_bᵀ λ: λ is the force (world axes; x, y in the plane) that each cut joint
/// applies to its point `a`, and −λ to point `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintSolution {
    pub qdd: DVector<f64>,
    pub lambda: DVector<f64>,
}

impl NumericModel {
    /// Φ_p⁻¹ as an LU factorisation, refusing a (near) singular Φ_p.
    fn passive_factor(
        &self,
        q: &[f64],
    ) -> Result<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>, Error> {
        let jp = self.passive_jacobian(q)?;
        let measure = normalised_determinant(&jp);
        if !measure.is_finite() || measure.abs() < SINGULAR {
            return Err(Error::Singular { measure });
        }
        Ok(jp.lu())
    }

    /// Φ_p x = rhs: by LU, or in the least-squares sense over redundant rows (exact for the
    /// consistent right-hand sides S, Ṡ q̇_a need).
    fn solve_passive(&self, q: &[f64], rhs: &DMatrix<f64>) -> Result<DMatrix<f64>, Error> {
        if self.redundant() {
            return crate::assembly::least_squares(&self.passive_jacobian(q)?, rhs);
        }
        let lu = self.passive_factor(q)?;
        lu.solve(rhs).ok_or(Error::Singular { measure: 0.0 })
    }

    /// S = [I; −Φ_p⁻¹ Φ_a] (N × NA), mapping q̇_a to q̇.
    pub fn projection(&self, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("q", q, self.n())?;
        let (n, na) = (self.n(), self.na());
        let mut s = DMatrix::zeros(n, na);
        s.view_mut((0, 0), (na, na)).fill_with_identity();
        if self.nc() > 0 {
            let phi_a = self
                .closure_jacobian_unchecked(q)
                .columns(0, na)
                .into_owned();
            let x = self.solve_passive(q, &(-phi_a))?;
            s.view_mut((na, 0), (n - na, na)).copy_from(&x);
        }
        Ok(s)
    }

    /// q̇ = S q̇_a.
    pub fn velocities(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("qd_a", qd_a, self.na())?;
        Ok(self.projection(q)? * DVector::from_column_slice(qd_a))
    }

    /// Ṡ q̇_a = [0; −Φ_p⁻¹ Φ̇_q q̇]: the acceleration with q̈_a = 0.
    pub fn projection_bias(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, Error> {
        let qd = self.velocities(q, qd_a)?;
        let mut out = DVector::zeros(self.n());
        if self.nc() > 0 {
            let bias = self.closure_bias(q, qd.as_slice())?;
            let x = self.solve_passive(
                q,
                &DMatrix::from_column_slice(self.nc(), 1, (-bias).as_slice()),
            )?;
            out.rows_mut(self.na(), self.np()).copy_from(&x.column(0));
        }
        Ok(out)
    }

    /// Φ̇_q = d/dt Φ_q along q̇ (NC × N), by mixed second derivatives on nested duals.
    pub fn closure_jacobian_rate(&self, q: &[f64], qd: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        let mut out = DMatrix::zeros(self.nc(), self.n());
        let velocity = lift(qd);
        for k in 0..self.n() {
            let x = seed(&seed_axis(q, k), &velocity);
            for (i, v) in self.closure_residual_of(&x).iter().enumerate() {
                out[(i, k)] = v.eps.eps;
            }
        }
        Ok(out)
    }

    /// Ṡ (N × NA) along q̇ = S q̇_a: [0; −Φ_p⁻¹ Φ̇_q S] (from d/dt (Φ_q S) = 0).
    pub fn projection_rate(&self, q: &[f64], qd_a: &[f64]) -> Result<DMatrix<f64>, Error> {
        let s = self.projection(q)?;
        check_len("qd_a", qd_a, self.na())?;
        let qd = &s * DVector::from_column_slice(qd_a);
        let mut out = DMatrix::zeros(self.n(), self.na());
        if self.nc() > 0 {
            let rate = self.closure_jacobian_rate(q, qd.as_slice())? * &s;
            let x = self.solve_passive(q, &(-rate))?;
            out.view_mut((self.na(), 0), (self.np(), self.na()))
                .copy_from(&x);
        }
        Ok(out)
    }

    /// M_r, h_r and G_r at (q, q̇_a).
    pub fn reduced_dynamics(&self, q: &[f64], qd_a: &[f64]) -> Result<ReducedDynamics, Error> {
        let s = self.projection(q)?;
        check_len("qd_a", qd_a, self.na())?;
        let qd = &s * DVector::from_column_slice(qd_a);
        let tree = self.tree_dynamics(q, qd.as_slice())?;
        let sdot_qd = self.projection_bias(q, qd_a)?;
        let st = s.transpose();
        Ok(ReducedDynamics {
            mass: &st * &tree.mass * &s,
            bias: &st * (&tree.mass * sdot_qd + &tree.coriolis + &tree.gravity + &tree.friction),
            gravity: &st * &tree.gravity,
        })
    }

    /// τ_a = M_r q̈_a + h_r.
    pub fn inverse_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, Error> {
        check_len("qdd_a", qdd_a, self.na())?;
        let r = self.reduced_dynamics(q, qd_a)?;
        Ok(r.mass * DVector::from_column_slice(qdd_a) + r.bias)
    }

    /// q̈_a = M_r⁻¹ (τ_a − h_r), by Cholesky (M_r must be positive definite).
    pub fn forward_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<DVector<f64>, Error> {
        check_len("tau", tau, self.na())?;
        let r = self.reduced_dynamics(q, qd_a)?;
        let chol = r
            .mass
            .cholesky()
            .ok_or(Error::NotPositiveDefinite("reduced mass matrix"))?;
        Ok(chol.solve(&(DVector::from_column_slice(tau) - r.bias)))
    }

    /// q̈ = S q̈_a + Ṡ q̇_a.
    pub fn full_acceleration(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, Error> {
        check_len("qdd_a", qdd_a, self.na())?;
        Ok(self.projection(q)? * DVector::from_column_slice(qdd_a)
            + self.projection_bias(q, qd_a)?)
    }

    /// Solves the KKT system for q̈ and λ, with the convention M q̈ + C q̇ + G = τ + Φ_qᵀ λ and
    /// τ_full = the actuated torques padded with zeros for the passive coordinates.
    pub fn constraint_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<ConstraintSolution, Error> {
        check_len("tau", tau, self.na())?;
        if self.redundant() {
            return self.minimum_norm_forces(q, qd_a, tau);
        }
        let qd = self.velocities(q, qd_a)?;
        let tree = self.tree_dynamics(q, qd.as_slice())?;
        let (n, nc) = (self.n(), self.nc());
        let phi_q = self.closure_jacobian_unchecked(q);
        let mut kkt = DMatrix::zeros(n + nc, n + nc);
        kkt.view_mut((0, 0), (n, n)).copy_from(&tree.mass);
        kkt.view_mut((0, n), (n, nc)).copy_from(&phi_q.transpose());
        kkt.view_mut((n, 0), (nc, n)).copy_from(&phi_q);
        let mut rhs = DVector::zeros(n + nc);
        let mut tau_full = DVector::zeros(n);
        tau_full.rows_mut(0, self.na()).copy_from_slice(tau);
        rhs.rows_mut(0, n)
            .copy_from(&(tau_full - &tree.coriolis - &tree.gravity - &tree.friction));
        if nc > 0 {
            rhs.rows_mut(n, nc)
                .copy_from(&(-self.closure_bias(q, qd.as_slice())?));
        }
        let x = kkt
            .lu()
            .solve(&rhs)
            .ok_or(Error::Singular { measure: 0.0 })?;
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Singular { measure: 0.0 });
        }
        Ok(ConstraintSolution {
            qdd: x.rows(0, n).into_owned(),
            lambda: -x.rows(n, nc).into_owned(),
        })
    }

    /// With redundant closure rows the KKT matrix is singular and λ is not unique (rigid links
    /// split a load between dependent rows in no one way): q̈ from the reduced dynamics, then
    /// the minimum-norm λ of Φ_qᵀ λ = M q̈ + C q̇ + G + τ_f − τ_full over all the rows, by the
    /// SVD with singular values below 10⁻⁹ of the largest taken as zero. Φ_qᵀ λ, the
    /// generalized constraint force, is what any choice of rows agrees on.
    fn minimum_norm_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<ConstraintSolution, Error> {
        let qdd_a = self.forward_dynamics(q, qd_a, tau)?;
        let qdd = self.full_acceleration(q, qd_a, qdd_a.as_slice())?;
        let qd = self.velocities(q, qd_a)?;
        let tree = self.tree_dynamics(q, qd.as_slice())?;
        let mut tau_full = DVector::zeros(self.n());
        tau_full.rows_mut(0, self.na()).copy_from_slice(tau);
        let generalized =
            &tree.mass * &qdd + &tree.coriolis + &tree.gravity + &tree.friction - tau_full;
        let phi_t = self.closure_jacobian_unchecked(q).transpose();
        let svd = phi_t.svd(true, true);
        let cutoff = 1e-9 * svd.singular_values.max();
        let lambda = svd
            .solve(&generalized, cutoff)
            .map_err(|_| Error::Singular { measure: 0.0 })?;
        Ok(ConstraintSolution { qdd, lambda })
    }
}

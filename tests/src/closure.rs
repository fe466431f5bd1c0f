//! Loop closures: Φ(q) per closure in spec order, in world axes: a pin or ball world(a) −
//! world(b) (x, y in the plane; x, y, z in space), a slot the normal's component of that gap,
//! a revolute the gap then a's axis against b's two normals; its Jacobian Φ_q by dual numbers,
//! and the bias Φ̇_q q̇ as the second time derivative of Φ along q(t) = q + t q̇ (a second-order
//! dual number).

use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::{Cut, NumericModel};
use crate::number::{Real, seed_axis};
use nalgebra::{DMatrix, DVector};
use num_dual::Dual2;

impl NumericModel {
    pub(crate) fn closure_residual_of<T: Real>(&self, q: &[T]) -> Vec<T> {
        let poses = self.body_poses(q);
        let dim = self.dim();
        let mut out = Vec::with_capacity(self.nc());
        for c in &self.closures {
            let d = self.point_in_world(&poses, &c.a) - self.point_in_world(&poses, &c.b);
            let in_world = |body: usize, v: &nalgebra::Vector3<f64>| {
                poses[body].rotation * v.map(crate::number::constant::<T>)
            };
            match &c.cut {
                Cut::Pin => out.extend(d.iter().take(dim).copied()),
                Cut::Slot { normal_b } => out.push(in_world(c.b.body, normal_b).dot(&d)),
                Cut::Revolute { axis_a, normals_b } => {
                    out.extend(d.iter().copied());
                    let ua = in_world(c.a.body, axis_a);
                    for e in normals_b {
                        out.push(ua.dot(&in_world(c.b.body, e)));
                    }
                }
            }
        }
        out
    }

    /// Φ(q).
    pub fn closure_residual(&self, q: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("q", q, self.n())?;
        Ok(DVector::from_vec(self.closure_residual_of(q)))
    }

    pub(crate) fn closure_jacobian_unchecked(&self, q: &[f64]) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(self.nc(), self.n());
        for k in 0..self.n() {
            for (i, v) in self
                .closure_residual_of(&seed_axis(q, k))
                .iter()
                .enumerate()
            {
                j[(i, k)] = v.eps;
            }
        }
        j
    }

    /// Φ_q(q), NC × N.
    pub fn closure_jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        check_len("q", q, self.n())?;
        Ok(self.closure_jacobian_unchecked(q))
    }

    /// Φ̇_q q̇ = Σ_jk ∂²Φ/∂q_j∂q_k q̇_j q̇_k, the part of Φ̈ not proportional to q̈.
    pub fn closure_bias(&self, q: &[f64], qd: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("q", q, self.n())?;
        check_len("qd", qd, self.n())?;
        Ok(DVector::from_vec(
            self.second_rate(q, qd, |m, x| m.closure_residual_of(x)),
        ))
    }

    /// The second time derivative of a vector function of q along q(t) = q + t q̇.
    pub(crate) fn second_rate(
        &self,
        q: &[f64],
        qd: &[f64],
        f: impl Fn(&NumericModel, &[Dual2<f64>]) -> Vec<Dual2<f64>>,
    ) -> Vec<f64> {
        let x: Vec<Dual2<f64>> = q
            .iter()
            .zip(qd)
            .map(|(&q, &v)| Dual2::new(q, v, 0.0))
            .collect();
        f(self, &x).iter().map(|v| v.v2).collect()
    }
}

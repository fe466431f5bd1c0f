//! The rest configuration: where the mechanism hangs still on its default assembly branch (a
//! local minimum of the potential energy over the actuated coordinates, G_r = 0), found by
//! Newton's method on G_r with a descent safeguard, continuing the passive coordinates along
//! the way. Free motion started near it stays near it, which keeps energy checks away from the
//! singularities a mechanism released anywhere could fall into.

use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::NumericModel;
use nalgebra::{DMatrix, DVector};

/// Newton iterations before settling for the best configuration found.
const MAX_ITERATIONS: usize = 200;
/// Largest change of an actuated coordinate per iteration (rad; length scale for prismatic).
const MAX_STEP: f64 = 0.3;

impl NumericModel {
    /// G_r = Sᵀ G at a closed configuration.
    pub fn reduced_gravity(&self, q: &[f64]) -> Result<DVector<f64>, Error> {
        Ok(self.projection(q)?.transpose() * self.gravity_vector(q)?)
    }

    /// A local minimum of V over the actuated coordinates, reached from the closed
    /// configuration `from` without passing closer than `min_transmission` to a singularity.
    /// Joint limits are not enforced (the minimum may lie beyond them).
    pub fn rest_configuration(
        &self,
        from: &[f64],
        min_transmission: f64,
    ) -> Result<DVector<f64>, Error> {
        check_len("from", from, self.n())?;
        let na = self.na();
        let mut q = self.passive_coordinates(&from[..na], from)?;
        let mut v = self.potential_energy(q.as_slice())?;
        let scale = DVector::from_fn(na, |k, _| {
            if self.prismatic[k] {
                self.length_scale
            } else {
                1.0
            }
        });
        for _ in 0..MAX_ITERATIONS {
            let g = self.reduced_gravity(q.as_slice())?;
            let direction = self.descent_direction(&q, &g, min_transmission)?;
            let largest = direction.component_div(&scale).amax();
            if largest < 1e-10 {
                break;
            }
            let mut alpha = (MAX_STEP / largest).min(1.0);
            let qa = q.rows(0, na).into_owned();
            let mut moved = false;
            while alpha * largest > 1e-12 {
                let target = &qa + &direction * alpha;
                if let Ok(trial) =
                    self.continue_to(q.as_slice(), target.as_slice(), min_transmission)
                {
                    let vt = self.potential_energy(trial.as_slice())?;
                    if vt < v {
                        (q, v, moved) = (trial, vt, true);
                        break;
                    }
                }
                alpha *= 0.5;
            }
            if !moved {
                break;
            }
        }
        self.wrap_passive_angles(&mut q);
        Ok(q)
    }

    /// The Newton direction −H⁻¹ G_r when the reduced Hessian H is positive definite, else the
    /// descent direction −M_r⁻¹ G_r. H comes from central differences of the exact G_r along
    /// the manifold (an optimiser's step, not a checked quantity).
    fn descent_direction(
        &self,
        q: &DVector<f64>,
        g: &DVector<f64>,
        min_transmission: f64,
    ) -> Result<DVector<f64>, Error> {
        let na = self.na();
        let qa = q.rows(0, na).into_owned();
        let h = 1e-6;
        let mut hessian = DMatrix::zeros(na, na);
        for k in 0..na {
            let mut plus = qa.clone();
            let mut minus = qa.clone();
            plus[k] += h;
            minus[k] -= h;
            let qp = self.continue_to(q.as_slice(), plus.as_slice(), 0.5 * min_transmission)?;
            let qm = self.continue_to(q.as_slice(), minus.as_slice(), 0.5 * min_transmission)?;
            let column = (self.reduced_gravity(qp.as_slice())?
                - self.reduced_gravity(qm.as_slice())?)
                / (2.0 * h);
            hessian.set_column(k, &column);
        }
        let hessian = (&hessian + hessian.transpose()) * 0.5;
        if let Some(chol) = hessian.cholesky() {
            return Ok(-chol.solve(g));
        }
        let mass = self.reduced_dynamics(q.as_slice(), &vec![0.0; na])?.mass;
        let chol = mass
            .cholesky()
            .ok_or(Error::NotPositiveDefinite("reduced mass matrix"))?;
        Ok(-chol.solve(g))
    }
}

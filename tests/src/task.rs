//! Task points (e.g. the foot): world position, Jacobian with respect to the actuated
//! coordinates J = J_full S, and the acceleration bias J̇ q̇_a (ẍ = J q̈_a + J̇ q̇_a), with
//! J_full and the second derivatives from dual numbers.

use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::NumericModel;
use crate::number::{Real, seed_axis};
use nalgebra::{DMatrix, DVector};

impl NumericModel {
    fn task_position_of<T: Real>(&self, task: usize, q: &[T]) -> Vec<T> {
        let poses = self.body_poses(q);
        let p = self.point_in_world(&poses, &self.tasks[task].1);
        p.iter().take(self.dim()).copied().collect()
    }

    fn check_task(&self, task: usize) -> Result<(), Error> {
        if task < self.tasks.len() {
            Ok(())
        } else {
            Err(Error::UnknownTask(format!("#{task}")))
        }
    }

    /// World position of task point `task` (x, y in the plane; x, y, z in space).
    pub fn task_position(&self, task: usize, q: &[f64]) -> Result<DVector<f64>, Error> {
        self.check_task(task)?;
        check_len("q", q, self.n())?;
        Ok(DVector::from_vec(self.task_position_of(task, q)))
    }

    /// ∂x/∂q over all coordinates (dim × N).
    pub fn task_jacobian_full(&self, task: usize, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        self.check_task(task)?;
        check_len("q", q, self.n())?;
        let mut j = DMatrix::zeros(self.dim(), self.n());
        for k in 0..self.n() {
            for (i, v) in self
                .task_position_of(task, &seed_axis(q, k))
                .iter()
                .enumerate()
            {
                j[(i, k)] = v.eps;
            }
        }
        Ok(j)
    }

    /// J = J_full S (dim × NA): ẋ = J q̇_a on the closed chain.
    pub fn task_jacobian(&self, task: usize, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        Ok(self.task_jacobian_full(task, q)? * self.projection(q)?)
    }

    /// J̇ q̇_a = J_full Ṡ q̇_a + Σ ∂²x/∂q_j∂q_k q̇_j q̇_k, with q̇ = S q̇_a.
    pub fn task_jdot_qd(
        &self,
        task: usize,
        q: &[f64],
        qd_a: &[f64],
    ) -> Result<DVector<f64>, Error> {
        self.check_task(task)?;
        let qd = self.velocities(q, qd_a)?;
        let curvature = self.second_rate(q, qd.as_slice(), |m, x| m.task_position_of(task, x));
        Ok(
            self.task_jacobian_full(task, q)? * self.projection_bias(q, qd_a)?
                + DVector::from_vec(curvature),
        )
    }
}

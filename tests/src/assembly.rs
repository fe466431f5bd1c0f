//! Assembly: the passive coordinates that close every loop for given actuated ones (damped
//! Newton on Φ = 0 with a residual check), the passive constraint Jacobian Φ_p, its
//! per-loop determinants (whose signs are the assembly modes) and a normalised measure of how
//! far the passive Jacobian is from singular (the transmission index).

use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::NumericModel;
use nalgebra::{DMatrix, DVector};

/// Newton iterations before giving up.
const MAX_ITERATIONS: usize = 60;
/// Halvings of the Newton step before accepting a step that does not reduce the residual.
const MAX_HALVINGS: usize = 30;
/// Below this normalised determinant the passive Jacobian is treated as singular.
const SINGULAR: f64 = 1e-12;

/// det(A) / Π ‖column‖: in [−1, 1], ±1 for orthogonal columns, 0 when singular. Scale-free, so
/// it compares across mechanisms and units (for a 2R dyad it is the sine of the transmission
/// angle). A tall A (redundant closure rows) has no determinant: then √det(AᵀA) / Π ‖column‖,
/// the volume its columns span, unsigned.
pub fn normalised_determinant(a: &DMatrix<f64>) -> f64 {
    if a.ncols() == 0 {
        return 1.0;
    }
    let scale: f64 = a.column_iter().map(|c| c.norm()).product();
    if scale == 0.0 {
        return 0.0;
    }
    if a.nrows() != a.ncols() {
        return (a.transpose() * a).lu().determinant().max(0.0).sqrt() / scale;
    }
    a.clone().lu().determinant() / scale
}

/// The least-squares solution of A x = b (each column of `b`) by the SVD, refusing a rank
/// below A's column count: with consistent rows (redundant closure equations at an assembled
/// state) it is the exact solution.
pub(crate) fn least_squares(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<DMatrix<f64>, Error> {
    let svd = a.clone().svd(true, true);
    let largest = svd.singular_values.max();
    let smallest = svd.singular_values.min();
    let measure = if largest > 0.0 {
        smallest / largest
    } else {
        0.0
    };
    if !measure.is_finite() || measure < SINGULAR || svd.singular_values.len() < a.ncols() {
        return Err(Error::Singular { measure });
    }
    svd.solve(b, 0.0).map_err(|_| Error::Singular { measure })
}

impl NumericModel {
    /// Φ_p: the closure Jacobian's passive columns (NC × NP; square unless redundant).
    pub fn passive_jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, Error> {
        let j = self.closure_jacobian(q)?;
        Ok(j.columns(self.na(), self.n() - self.na()).into_owned())
    }

    /// Each loop's passive block: its rows of Φ_q, the columns of the passive coordinates it
    /// determines (model order). Empty when the loops' coordinates could not be assigned.
    fn loop_blocks(&self, q: &[f64]) -> Result<Vec<DMatrix<f64>>, Error> {
        let j = self.closure_jacobian(q)?;
        let dim = self.dim();
        if self
            .closures
            .iter()
            .any(|c| c.passive.len() != c.cut.equations(dim))
        {
            return Ok(Vec::new());
        }
        let mut start = 0;
        Ok(self
            .closures
            .iter()
            .map(|c| {
                let k = c.cut.equations(dim);
                let block = DMatrix::from_fn(k, k, |r, col| j[(start + r, c.passive[col])]);
                start += k;
                block
            })
            .collect())
    }

    /// The determinant of each loop's passive block, in closure order (its sign is the loop's
    /// assembly mode). Empty when the loops' passive coordinates could not be assigned.
    pub fn loop_determinants(&self, q: &[f64]) -> Result<Vec<f64>, Error> {
        Ok(self
            .loop_blocks(q)?
            .into_iter()
            .map(|b| b.lu().determinant())
            .collect())
    }

    /// Whether every loop is in its spec's default assembly mode at `q` (true when the loops'
    /// passive coordinates could not be assigned, as there is nothing to compare).
    pub fn in_default_assembly(&self, q: &[f64]) -> Result<bool, Error> {
        Ok(self
            .loop_determinants(q)?
            .iter()
            .zip(&self.closures)
            .all(|(d, c)| d * c.assembly_sign > 0.0))
    }

    /// Distance from a parallel singularity: the smallest |normalised determinant| over the
    /// loops' passive blocks, and of the whole Φ_p. 1 without closures.
    pub fn transmission(&self, q: &[f64]) -> Result<f64, Error> {
        let whole = normalised_determinant(&self.passive_jacobian(q)?).abs();
        Ok(self
            .loop_blocks(q)?
            .iter()
            .map(|b| normalised_determinant(b).abs())
            .fold(whole, f64::min))
    }

    /// Residual below which Φ = 0 counts as met.
    pub fn closure_tolerance(&self) -> f64 {
        1e-12 * self.length_scale.max(1.0)
    }

    /// The full coordinates (model order) closing every loop, with the actuated part `qa`,
    /// found by damped Newton from the passive part of `guess` (a full coordinate vector).
    pub fn passive_coordinates(&self, qa: &[f64], guess: &[f64]) -> Result<DVector<f64>, Error> {
        check_len("qa", qa, self.na())?;
        check_len("guess", guess, self.n())?;
        let na = self.na();
        let mut q = DVector::from_column_slice(guess);
        q.rows_mut(0, na).copy_from_slice(qa);
        if self.nc() == 0 {
            return Ok(q);
        }
        let tolerance = self.closure_tolerance();
        let mut residual = self.closure_residual(q.as_slice())?.amax();
        for _ in 0..MAX_ITERATIONS {
            if residual <= tolerance {
                // One more full step where it helps: callers difference these solutions, so
                // they should be converged to round-off, not merely to the tolerance.
                let (polished, r) = self.newton_step(&q, residual, false)?;
                return Ok(if r < residual { polished } else { q });
            }
            (q, residual) = self.newton_step(&q, residual, true)?;
        }
        Err(Error::NoConvergence {
            residual,
            iterations: MAX_ITERATIONS,
        })
    }

    /// One Newton step on the passive coordinates from `q` (closure residual `size`), halving
    /// the step until the residual decreases when `damped`. Returns the new q and residual.
    fn newton_step(
        &self,
        q: &DVector<f64>,
        size: f64,
        damped: bool,
    ) -> Result<(DVector<f64>, f64), Error> {
        let na = self.na();
        let residual = self.closure_residual(q.as_slice())?;
        let jp = self.passive_jacobian(q.as_slice())?;
        let measure = normalised_determinant(&jp);
        if !measure.is_finite() || measure.abs() < SINGULAR {
            return Err(Error::Singular { measure });
        }
        // Redundant rows: the Gauss–Newton step over all of them, whose only zero-residual
        // fixed points are the mechanism's configurations.
        let step = if self.redundant() {
            let rhs = DMatrix::from_column_slice(residual.len(), 1, (-&residual).as_slice());
            least_squares(&jp, &rhs)?.column(0).into_owned()
        } else {
            jp.lu()
                .solve(&(-&residual))
                .ok_or(Error::Singular { measure })?
        };
        let mut alpha = 1.0;
        let halvings = if damped { MAX_HALVINGS } else { 1 };
        let mut best = (q.clone(), f64::INFINITY);
        for _ in 0..halvings {
            let mut trial = q.clone();
            let mut passive = trial.rows_mut(na, self.n() - na);
            passive += &step * alpha;
            // A step into non-finite territory just counts as not decreasing the residual.
            let r = match self.closure_residual(trial.as_slice()) {
                Ok(r) => r.amax(),
                Err(_) => f64::INFINITY,
            };
            best = (trial, r);
            if r < size {
                break;
            }
            alpha *= 0.5;
        }
        if !best.1.is_finite() {
            return Err(Error::NoConvergence {
                residual: size,
                iterations: 0,
            });
        }
        Ok(best)
    }
}

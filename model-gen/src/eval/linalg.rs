//! The small dense linear algebra the numeric evaluators (`eval` and the report's recipes) need,
//! sized at run time: row-major matrices and their products, and the factorisations — LU with
//! partial pivoting for the closure Jacobian's passive block and the Newton steps over k
//! unknowns, Cholesky for definiteness — which are nalgebra's.
//!
//! The generated modules do the same with `model_kernel`'s fixed-size `solve` and
//! `normalized_determinant`; the sizes here come from the spec at run time, so this is their
//! dynamically sized counterpart, held to the kernel's rules where they decide an outcome: the
//! same pivot choice (nalgebra's, like the kernel's, takes the first of equally large
//! candidates), the same refusals (a non-finite entry; a pivot not above `SINGULAR_PIVOT`
//! relative to the largest entry) and the same Hadamard ratio. The rounding is nalgebra's, so
//! an evaluator and the generated code agree to round-off, not to the bit. The products stay
//! plain loops: nalgebra's dynamically sized products may hand over to `matrixmultiply`, whose
//! kernels are chosen by the CPU's features, and an evaluator's output should not depend on
//! the machine.

use model_kernel::{ModelError, SINGULAR_PIVOT};
use nalgebra::{DMatrix, DVector, Dyn};

/// A dense row-major matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    pub fn zeros(rows: usize, cols: usize) -> Matrix {
        Matrix {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    pub fn identity(n: usize) -> Matrix {
        let mut m = Matrix::zeros(n, n);
        for i in 0..n {
            m[(i, i)] = 1.0;
        }
        m
    }

    /// A matrix from row-major values (`data.len()` must be `rows * cols`).
    pub fn from_rows(rows: usize, cols: usize, data: Vec<f64>) -> Matrix {
        debug_assert_eq!(data.len(), rows * cols);
        Matrix { rows, cols, data }
    }

    /// A matrix from nested rows of `cols` values each.
    pub fn from_nested(cols: usize, rows: &[Vec<f64>]) -> Matrix {
        debug_assert!(rows.iter().all(|r| r.len() == cols));
        Matrix::from_rows(rows.len(), cols, rows.concat())
    }

    /// The columns `from..to`, all rows.
    pub fn columns(&self, from: usize, to: usize) -> Matrix {
        let mut out = Matrix::zeros(self.rows, to - from);
        for r in 0..self.rows {
            for c in from..to {
                out[(r, c - from)] = self[(r, c)];
            }
        }
        out
    }

    pub fn transpose(&self) -> Matrix {
        let mut out = Matrix::zeros(self.cols, self.rows);
        for r in 0..self.rows {
            for c in 0..self.cols {
                out[(c, r)] = self[(r, c)];
            }
        }
        out
    }

    pub fn mul(&self, other: &Matrix) -> Matrix {
        debug_assert_eq!(self.cols, other.rows);
        let mut out = Matrix::zeros(self.rows, other.cols);
        for i in 0..self.rows {
            for k in 0..self.cols {
                let a = self[(i, k)];
                if a == 0.0 {
                    continue;
                }
                for j in 0..other.cols {
                    out[(i, j)] += a * other[(k, j)];
                }
            }
        }
        out
    }

    pub fn mul_vec(&self, v: &[f64]) -> Vec<f64> {
        debug_assert_eq!(self.cols, v.len());
        (0..self.rows)
            .map(|r| (0..self.cols).map(|c| self[(r, c)] * v[c]).sum())
            .collect()
    }

    /// The rows as nested vectors (for output).
    pub fn to_nested(&self) -> Vec<Vec<f64>> {
        (0..self.rows)
            .map(|r| self.data[r * self.cols..(r + 1) * self.cols].to_vec())
            .collect()
    }

    /// The same matrix in nalgebra's (column-major) storage.
    fn to_dmatrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.rows, self.cols, &self.data)
    }

    fn from_dmatrix(m: &DMatrix<f64>) -> Matrix {
        Matrix::from_rows(m.nrows(), m.ncols(), m.transpose().as_slice().to_vec())
    }

    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }

    /// The largest magnitude of an entry (0 for an empty matrix).
    fn largest_magnitude(&self) -> f64 {
        self.data.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// det(A) / Π ‖column‖ of a square matrix (the Hadamard ratio, `model_kernel`'s
    /// `normalized_determinant` at a size known only at run time): in [−1, 1], 0 when singular,
    /// for a zero column or a non-finite entry, ±1 for orthogonal columns (1 for 0 × 0).
    /// Scale-free, so one threshold serves every mechanism and unit.
    pub fn normalized_determinant(&self) -> f64 {
        debug_assert_eq!(self.rows, self.cols);
        let scale: f64 = (0..self.cols)
            .map(|c| {
                (0..self.rows)
                    .map(|r| self[(r, c)] * self[(r, c)])
                    .sum::<f64>()
                    .sqrt()
            })
            .product();
        // A product of norms: 0, positive, or not finite (NaN included).
        if scale == 0.0 || !scale.is_finite() {
            return 0.0;
        }
        Lu::factor(self).map_or(0.0, |lu| lu.determinant() / scale)
    }
}

impl std::ops::Index<(usize, usize)> for Matrix {
    type Output = f64;
    fn index(&self, (r, c): (usize, usize)) -> &f64 {
        &self.data[r * self.cols + c]
    }
}

impl std::ops::IndexMut<(usize, usize)> for Matrix {
    fn index_mut(&mut self, (r, c): (usize, usize)) -> &mut f64 {
        &mut self.data[r * self.cols + c]
    }
}

/// PA = LU with partial pivoting of a square matrix (nalgebra's), checked by the kernel's rules.
#[derive(Debug, Clone)]
pub struct Lu {
    lu: nalgebra::LU<f64, Dyn, Dyn>,
    /// The size of A.
    n: usize,
}

impl Lu {
    /// Factors a square matrix; `None` when an entry is not finite or a pivot is exactly zero.
    pub fn factor(a: &Matrix) -> Option<Lu> {
        Lu::factor_refusing(a, 0.0).ok()
    }

    /// Factors `a` and refuses it as `model_kernel::solve` does: a non-finite entry is
    /// [`ModelError::NonFinite`], and a pivot whose magnitude relative to the largest entry of
    /// `a` is not above `min_pivot` is [`ModelError::Singular`] with that relative pivot (the
    /// first such, in elimination order, as the kernel stops at it).
    fn factor_refusing(a: &Matrix, min_pivot: f64) -> Result<Lu, ModelError> {
        debug_assert_eq!(a.rows, a.cols);
        if !a.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let scale = match a.largest_magnitude() {
            0.0 => 1.0,
            s => s,
        };
        let lu = a.to_dmatrix().lu();
        // nalgebra passes over a zero pivot instead of stopping, so the pivots are checked
        // afterwards, in order. Finite input can still overflow during elimination.
        for pivot in lu.u().diagonal().iter() {
            let measure = pivot / scale;
            if !measure.is_finite() {
                return Err(ModelError::NonFinite);
            }
            if measure.abs() <= min_pivot {
                return Err(ModelError::Singular { measure });
            }
        }
        Ok(Lu { lu, n: a.rows })
    }

    pub fn determinant(&self) -> f64 {
        self.lu.determinant()
    }

    /// Whether A is 0 × 0 (a tree without loops): nalgebra's triangular solves count down
    /// from `n − 1`, so the empty system is answered here.
    fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Solves A x = b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        if self.is_empty() {
            return b.to_vec();
        }
        let mut x = DVector::from_column_slice(b);
        // No pivot is zero (`factor` refused those), so the solve cannot fail: were it to, the
        // NaNs it leaves are refused by every caller's finiteness check.
        if !self.lu.solve_mut(&mut x) {
            x.fill(f64::NAN);
        }
        x.as_slice().to_vec()
    }

    /// Solves Aᵀ x = b with the same factors: PA = LU, so Aᵀ = Uᵀ Lᵀ P and Uᵀ y = b,
    /// Lᵀ z = y, x = P⁻¹ z.
    pub fn solve_transposed(&self, b: &[f64]) -> Vec<f64> {
        if self.is_empty() {
            return b.to_vec();
        }
        let mut x = DVector::from_column_slice(b);
        let solved = self.lu.u().tr_solve_upper_triangular_mut(&mut x)
            && self.lu.l().tr_solve_lower_triangular_mut(&mut x);
        if !solved {
            x.fill(f64::NAN);
        }
        self.lu.p().inv_permute_rows(&mut x);
        x.as_slice().to_vec()
    }

    /// Solves A X = B.
    pub fn solve_matrix(&self, b: &Matrix) -> Matrix {
        if self.is_empty() {
            return b.clone();
        }
        let mut x = b.to_dmatrix();
        if !self.lu.solve_mut(&mut x) {
            x.fill(f64::NAN);
        }
        Matrix::from_dmatrix(&x)
    }
}

/// Solves A X = B by the rules of `model_kernel::solve`, at sizes known only at run time: a
/// non-finite entry is [`ModelError::NonFinite`], a pivot below
/// [`SINGULAR_PIVOT`] relative to the largest entry of A is [`ModelError::Singular`].
pub fn solve(a: &Matrix, b: &Matrix) -> Result<Matrix, ModelError> {
    if !b.is_finite() {
        return Err(ModelError::NonFinite);
    }
    Ok(Lu::factor_refusing(a, SINGULAR_PIVOT)?.solve_matrix(b))
}

/// Whether a symmetric matrix is positive definite (Cholesky succeeds; NaN fails).
pub fn is_positive_definite(a: &Matrix) -> bool {
    a.to_dmatrix().cholesky().is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solves_and_gives_the_determinant() {
        // A pivot of zero in the first column forces a row swap.
        let a = Matrix::from_rows(3, 3, vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 4.0]);
        let lu = Lu::factor(&a).unwrap();
        // det = 0·(4) − 2·(4 − 0) + 1·(0 − 3) = −11
        assert!((lu.determinant() + 11.0).abs() < 1e-12);
        let x = [1.0, -2.0, 0.5];
        let b = a.mul_vec(&x);
        for (got, want) in lu.solve(&b).iter().zip(x) {
            assert!((got - want).abs() < 1e-12);
        }
        // Aᵀ x = c with the same factors (the swap makes P ≠ I).
        let c = a.transpose().mul_vec(&x);
        for (got, want) in lu.solve_transposed(&c).iter().zip(x) {
            assert!((got - want).abs() < 1e-12);
        }
        let inv = lu.solve_matrix(&Matrix::identity(3));
        let id = a.mul(&inv);
        for r in 0..3 {
            for c in 0..3 {
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((id[(r, c)] - want).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn the_empty_system_solves_to_nothing() {
        let lu = Lu::factor(&Matrix::zeros(0, 0)).unwrap();
        assert_eq!(lu.determinant(), 1.0);
        assert!(lu.solve(&[]).is_empty() && lu.solve_transposed(&[]).is_empty());
        let x = solve(&Matrix::zeros(0, 0), &Matrix::zeros(0, 3)).unwrap();
        assert_eq!((x.rows, x.cols), (0, 3));
    }

    #[test]
    fn singular_matrices_are_refused_or_measured_zero() {
        let a = Matrix::from_rows(2, 2, vec![1.0, 2.0, 2.0, 4.0]);
        assert!(a.normalized_determinant().abs() < 1e-15);
        let rot = Matrix::from_rows(2, 2, vec![0.0, -3.0, 3.0, 0.0]);
        assert!((rot.normalized_determinant() - 1.0).abs() < 1e-15);
        assert!(Lu::factor(&Matrix::zeros(2, 2)).is_none());
    }

    /// 3 × 3 matrices with ties, a zero column, a singular one, a tiny pivot and a NaN: the
    /// cases where a pivot rule or a refusal could differ from the kernel's.
    fn awkward_matrices() -> Vec<[[f64; 3]; 3]> {
        let mut out = vec![
            [[1.0, 2.0, 3.0], [-1.0, 0.5, 2.0], [1.0, -2.0, 0.25]],
            [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 4.0]],
            [[1.0, 0.0, 2.0], [2.0, 0.0, 1.0], [0.5, 0.0, 3.0]],
            [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]],
            [[1.0, 0.0, 0.0], [0.0, 1e-14, 0.0], [0.0, 0.0, 1.0]],
            [[1.0, f64::NAN, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        ];
        // Deterministic xorshift values, rounded to quarters so that ties are common.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200 {
            let mut m = [[0.0; 3]; 3];
            for v in m.iter_mut().flatten() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *v = ((state >> 11) % 9) as f64 * 0.25 - 1.0;
            }
            out.push(m);
        }
        out
    }

    /// The same outcome as the kernel on every awkward matrix (refused alike, for the same
    /// reason), and the same values to round-off: nalgebra multiplies by the pivot's reciprocal
    /// where the kernel divides, so the last bits may differ.
    #[test]
    fn agrees_with_the_kernel() {
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-13 * (1.0 + x.abs().max(y.abs()));
        for a in awkward_matrices() {
            let m = Matrix::from_rows(3, 3, a.concat());
            let (ours, kernel) = (
                m.normalized_determinant(),
                model_kernel::normalized_determinant(a),
            );
            assert!(close(ours, kernel), "{a:?}: {ours} vs {kernel}");
            let b = [[1.0, -0.5], [0.25, 2.0], [-1.5, 0.75]];
            let ours = solve(&m, &Matrix::from_rows(3, 2, b.concat()));
            match (ours, model_kernel::solve(a, b)) {
                (Ok(x), Ok(y)) => {
                    for (x, y) in x.data.iter().zip(y.concat()) {
                        assert!(close(*x, y), "{a:?}: {x} vs {y}");
                    }
                }
                (
                    Err(ModelError::Singular { measure: e }),
                    Err(ModelError::Singular { measure: f }),
                ) => assert!(close(e, f), "{a:?}: measure {e} vs {f}"),
                (Err(e), Err(f)) => assert_eq!(e, f, "{a:?}"),
                (x, y) => panic!("{a:?}: {x:?} vs {y:?}"),
            }
        }
    }

    #[test]
    fn cholesky_tells_definite_from_indefinite() {
        assert!(is_positive_definite(&Matrix::from_rows(
            2,
            2,
            vec![2.0, 1.0, 1.0, 2.0]
        )));
        assert!(!is_positive_definite(&Matrix::from_rows(
            2,
            2,
            vec![1.0, 2.0, 2.0, 1.0]
        )));
    }
}

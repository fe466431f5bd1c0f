//! The small dense linear algebra the numeric evaluation needs: row-major matrices, products,
//! and an LU factorisation with partial pivoting for the closure Jacobian's passive block and
//! the Newton steps. The matrices are at most a few dozen rows, so clarity beats blocking; the
//! crate keeps no linear-algebra dependency (the generated code has its own fixed-size solves).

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
        self.data
            .chunks(self.cols.max(1))
            .map(<[f64]>::to_vec)
            .collect()
    }

    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }

    /// det(A) / Π ‖column‖ of a square matrix: in [−1, 1], 0 when singular, ±1 for orthogonal
    /// columns. Scale-free, so one threshold serves every mechanism and unit.
    pub fn normalised_determinant(&self) -> f64 {
        if self.rows == 0 {
            return 1.0;
        }
        let scale: f64 = (0..self.cols)
            .map(|c| {
                (0..self.rows)
                    .map(|r| self[(r, c)].powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .product();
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

/// PA = LU with partial pivoting of a square matrix.
#[derive(Debug, Clone)]
pub struct Lu {
    /// L (unit diagonal, below) and U (on and above the diagonal) in one matrix.
    lu: Matrix,
    /// Row `i` of PA is row `perm[i]` of A.
    perm: Vec<usize>,
    /// +1 or −1: the permutation's sign.
    sign: f64,
}

impl Lu {
    /// Factors a square matrix; `None` when a pivot is exactly zero (or not finite).
    pub fn factor(a: &Matrix) -> Option<Lu> {
        debug_assert_eq!(a.rows, a.cols);
        let n = a.rows;
        let mut lu = a.clone();
        let mut perm: Vec<usize> = (0..n).collect();
        let mut sign = 1.0;
        for k in 0..n {
            let pivot = (k..n).max_by(|i, j| lu[(*i, k)].abs().total_cmp(&lu[(*j, k)].abs()))?;
            let p = lu[(pivot, k)];
            if p == 0.0 || !p.is_finite() {
                return None;
            }
            if pivot != k {
                for c in 0..n {
                    lu.data.swap(k * n + c, pivot * n + c);
                }
                perm.swap(k, pivot);
                sign = -sign;
            }
            for r in k + 1..n {
                let f = lu[(r, k)] / p;
                lu[(r, k)] = f;
                for c in k + 1..n {
                    let u = lu[(k, c)];
                    lu[(r, c)] -= f * u;
                }
            }
        }
        Some(Lu { lu, perm, sign })
    }

    pub fn determinant(&self) -> f64 {
        (0..self.lu.rows).map(|i| self.lu[(i, i)]).product::<f64>() * self.sign
    }

    /// Solves A x = b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = self.lu.rows;
        let mut x: Vec<f64> = self.perm.iter().map(|p| b[*p]).collect();
        for r in 0..n {
            for c in 0..r {
                x[r] -= self.lu[(r, c)] * x[c];
            }
        }
        for r in (0..n).rev() {
            for c in r + 1..n {
                x[r] -= self.lu[(r, c)] * x[c];
            }
            x[r] /= self.lu[(r, r)];
        }
        x
    }

    /// Solves A X = B column by column.
    pub fn solve_matrix(&self, b: &Matrix) -> Matrix {
        let mut out = Matrix::zeros(b.rows, b.cols);
        for c in 0..b.cols {
            let col: Vec<f64> = (0..b.rows).map(|r| b[(r, c)]).collect();
            for (r, v) in self.solve(&col).into_iter().enumerate() {
                out[(r, c)] = v;
            }
        }
        out
    }
}

/// Whether a symmetric matrix is positive definite (Cholesky succeeds).
pub fn is_positive_definite(a: &Matrix) -> bool {
    let n = a.rows;
    let mut l = Matrix::zeros(n, n);
    for j in 0..n {
        let d = a[(j, j)] - (0..j).map(|k| l[(j, k)].powi(2)).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        l[(j, j)] = d.sqrt();
        for i in j + 1..n {
            let s = a[(i, j)] - (0..j).map(|k| l[(i, k)] * l[(j, k)]).sum::<f64>();
            l[(i, j)] = s / l[(j, j)];
        }
    }
    true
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
    fn singular_matrices_are_refused_or_measured_zero() {
        let a = Matrix::from_rows(2, 2, vec![1.0, 2.0, 2.0, 4.0]);
        assert!(a.normalised_determinant().abs() < 1e-15);
        let rot = Matrix::from_rows(2, 2, vec![0.0, -3.0, 3.0, 0.0]);
        assert!((rot.normalised_determinant() - 1.0).abs() < 1e-15);
        assert!(Lu::factor(&Matrix::zeros(2, 2)).is_none());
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

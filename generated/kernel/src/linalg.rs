//! Fixed-size linear algebra: Gaussian elimination with partial pivoting, which refuses a
//! singular matrix with its relative pivot rather than dividing by it, and the determinant
//! normalised by the column norms (the Hadamard ratio), the singularity measure of a loop.

use crate::{ModelError, Real};

/// Relative pivot below which an `f64` matrix is treated as singular (`Real::SINGULAR_PIVOT`
/// for each type).
pub const SINGULAR_PIVOT: f64 = <f64 as Real>::SINGULAR_PIVOT;

/// Whether every value is finite.
///
/// Every value is tested and the results are and-ed, without stopping at the first failure:
/// the inputs of a generated function are nearly always finite, and a branch per entry would
/// move the values through integer registers and back (a function's whole arithmetic then
/// waits on the reload).
#[inline]
pub fn all_finite<T: Real>(values: &[T]) -> bool {
    values.iter().fold(true, |all, v| all & v.is_finite())
}

/// Whether every entry of a matrix is finite.
#[inline]
pub fn all_finite_rows<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R]) -> bool {
    m.iter().fold(true, |all, row| all & all_finite(row))
}

/// The Euclidean norm of `v`.
pub fn norm<T: Real>(v: &[T]) -> T {
    let mut s = T::ZERO;
    for x in v {
        s += *x * *x;
    }
    s.sqrt()
}

/// One Newton step on `unknowns`: solves `jacobian · δ = residual` and subtracts δ.
pub fn newton_step<T: Real, const K: usize>(
    unknowns: &mut [T; K],
    residual: [T; K],
    jacobian: [[T; K]; K],
) -> Result<(), ModelError> {
    let rhs: [[T; 1]; K] = core::array::from_fn(|i| [residual[i]]);
    let step = solve::<T, K, 1>(jacobian, rhs)?;
    for (u, d) in unknowns.iter_mut().zip(step.iter()) {
        *u -= d[0];
    }
    Ok(())
}

fn largest_magnitude<T: Real, const K: usize, const C: usize>(a: &[[T; C]; K]) -> T {
    let mut scale = T::ZERO;
    for row in a.iter() {
        for v in row.iter() {
            let m = v.abs();
            if m > scale {
                scale = m;
            }
        }
    }
    scale
}

/// Solves `a x = b` (each column of `b`) by Gaussian elimination with partial pivoting.
/// A non-finite entry is [`ModelError::NonFinite`]; a pivot below [`SINGULAR_PIVOT`] relative to
/// the largest entry of `a` is [`ModelError::Singular`] with that relative pivot.
pub fn solve<T: Real, const K: usize, const R: usize>(
    mut a: [[T; K]; K],
    mut b: [[T; R]; K],
) -> Result<[[T; R]; K], ModelError> {
    if !a.iter().all(|row| all_finite(row)) || !b.iter().all(|row| all_finite(row)) {
        return Err(ModelError::NonFinite);
    }
    let mut scale = largest_magnitude(&a);
    if scale == T::ZERO {
        scale = T::ONE;
    }
    for col in 0..K {
        let mut pivot = col;
        for r in col + 1..K {
            if a[r][col].abs() > a[pivot][col].abs() {
                pivot = r;
            }
        }
        let measure = a[pivot][col] / scale;
        // `!(x > y)` rather than `x <= y`: true for NaN too.
        if !(measure.abs() > T::SINGULAR_PIVOT) {
            return Err(ModelError::Singular {
                measure: measure.to_f64(),
            });
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for r in col + 1..K {
            let f = a[r][col] / a[col][col];
            for c in col..K {
                a[r][c] -= f * a[col][c];
            }
            for c in 0..R {
                b[r][c] -= f * b[col][c];
            }
        }
    }
    let mut x = [[T::ZERO; R]; K];
    for col in (0..K).rev() {
        for c in 0..R {
            let mut s = b[col][c];
            for k in col + 1..K {
                s -= a[col][k] * x[k][c];
            }
            x[col][c] = s / a[col][col];
        }
    }
    Ok(x)
}

/// Determinant divided by the product of the column norms (Hadamard ratio, in [−1, 1]): 0 at a
/// singularity (and for a zero column or a non-finite entry), ±1 when the columns are
/// orthogonal. Its sign is the assembly mode of the block.
pub fn normalized_determinant<T: Real, const K: usize>(mut a: [[T; K]; K]) -> T {
    let mut norms = T::ONE;
    for c in 0..K {
        let mut s = T::ZERO;
        for row in a.iter() {
            s += row[c] * row[c];
        }
        norms *= s.sqrt();
    }
    if !(norms > T::ZERO) || !norms.is_finite() {
        return T::ZERO;
    }
    let mut det = T::ONE;
    for col in 0..K {
        let mut pivot = col;
        for r in col + 1..K {
            if a[r][col].abs() > a[pivot][col].abs() {
                pivot = r;
            }
        }
        if a[pivot][col] == T::ZERO {
            return T::ZERO;
        }
        if pivot != col {
            a.swap(col, pivot);
            det = -det;
        }
        det *= a[col][col];
        for r in col + 1..K {
            let f = a[r][col] / a[col][col];
            for c in col..K {
                a[r][c] -= f * a[col][c];
            }
        }
    }
    det / norms
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_with_pivoting() {
        // The first pivot is zero: only row exchange makes this solvable.
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        let x_true = [1.0, -2.0, 0.5];
        let mut b = [[0.0; 1]; 3];
        for r in 0..3 {
            for c in 0..3 {
                b[r][0] += a[r][c] * x_true[c];
            }
        }
        let x = solve(a, b).unwrap();
        for i in 0..3 {
            assert!((x[i][0] - x_true[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn newton_step_solves_a_linear_system_in_one_step() {
        let mut u = [1.0f64, 1.0];
        // r(u) = A u − b with A = [[2, 1], [1, 3]], b = [3, 5]: one step lands on the root.
        let a = [[2.0, 1.0], [1.0, 3.0]];
        let r = [2.0 + 1.0 - 3.0, 1.0 + 3.0 - 5.0];
        newton_step(&mut u, r, a).unwrap();
        assert!((2.0 * u[0] + u[1] - 3.0).abs() < 1e-14 && (u[0] + 3.0 * u[1] - 5.0).abs() < 1e-14);
        assert_eq!(norm(&[3.0, 4.0]), 5.0);
    }

    #[test]
    fn single_precision_judges_pivots_at_its_own_epsilon() {
        let x = solve([[2.0f32, 1.0], [1.0, 3.0]], [[3.0], [5.0]]).unwrap();
        assert!((2.0 * x[0][0] + x[1][0] - 3.0).abs() < 1e-6);
        // A pivot of 1e-7 relative is singular in f32 (ε ≈ 1.2e-7) but not in f64.
        assert!(matches!(
            solve([[1.0f32, 1.0], [1.0, 1.0 + 1e-7]], [[1.0], [1.0]]),
            Err(ModelError::Singular { .. })
        ));
        assert!(solve([[1.0f64, 1.0], [1.0, 1.0 + 1e-7]], [[1.0], [1.0]]).is_ok());
    }

    #[test]
    fn refuses_singular_and_non_finite() {
        let a = [[1.0, 2.0], [2.0, 4.0]];
        match solve(a, [[1.0], [2.0]]) {
            Err(ModelError::Singular { measure }) => assert!(measure.abs() <= SINGULAR_PIVOT),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            solve([[f64::NAN, 0.0], [0.0, 1.0]], [[1.0], [1.0]]),
            Err(ModelError::NonFinite)
        );
        assert_eq!(
            solve([[1.0, 0.0], [0.0, 1.0]], [[f64::INFINITY], [1.0]]),
            Err(ModelError::NonFinite)
        );
        // A zero matrix: the scale falls back to 1 and the pivot 0 is singular.
        assert!(matches!(
            solve([[0.0; 2]; 2], [[1.0], [1.0]]),
            Err(ModelError::Singular { .. })
        ));
    }

    #[test]
    fn normalised_determinant_is_a_signed_ratio() {
        assert!((normalized_determinant([[2.0, 0.0], [0.0, 3.0]]) - 1.0).abs() < 1e-15);
        assert!((normalized_determinant([[0.0, 3.0], [2.0, 0.0]]) + 1.0).abs() < 1e-15);
        let d = normalized_determinant([[1.0, 1.0], [0.0, 1e-9]]);
        assert!(d > 0.0 && d < 1e-8);
        assert_eq!(normalized_determinant([[1.0, 0.0], [0.0, 0.0]]), 0.0);
        assert_eq!(normalized_determinant([[f64::NAN, 0.0], [0.0, 1.0]]), 0.0);
        // Scale-free: the same columns scaled give the same measure.
        let a = [[0.3, -1.2, 0.4], [0.9, 0.1, -0.7], [0.2, 0.5, 0.8]];
        let mut b = a;
        for row in b.iter_mut() {
            row[1] *= 1e3;
        }
        assert!((normalized_determinant(a) - normalized_determinant(b)).abs() < 1e-12);
    }
}

//! The small fixed-size linear algebra the controller needs (2 × 2 solves, products), without a
//! matrix library: every solve checks its determinant against the matrix scale, so a singular
//! system is an error, never a division by zero.

use model_kernel::ModelError as KernelError;

use super::ModelError;

/// Relative determinant below which a 2 × 2 matrix counts as singular.
const SINGULAR_2X2: f64 = 1e-12;

/// det(a) / (|col 0| |col 1|): in [−1, 1], 0 when singular.
pub fn normalised_det2(a: &[[f64; 2]; 2]) -> f64 {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let scale = a[0][0].hypot(a[1][0]) * a[0][1].hypot(a[1][1]);
    if scale > 0.0 && scale.is_finite() {
        det / scale
    } else {
        0.0
    }
}

/// x with a x = b.
#[inline]
pub fn solve2(a: &[[f64; 2]; 2], b: &[f64; 2]) -> Result<[f64; 2], ModelError> {
    Factored2::new(a)?.solve(b)
}

/// A 2 × 2 matrix checked once for singularity, to solve with several right-hand sides: each
/// [`Factored2::solve`] gives exactly what [`solve2`] gives.
#[derive(Debug, Clone, Copy)]
pub struct Factored2 {
    a: [[f64; 2]; 2],
    det: f64,
}

impl Factored2 {
    /// `a`, or the kernel's `Singular` error (measure [`normalised_det2`]) when singular.
    #[inline]
    pub fn new(a: &[[f64; 2]; 2]) -> Result<Self, ModelError> {
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        if !(det.is_finite() && nonsingular(a, det)) {
            let measure = normalised_det2(a);
            return Err(KernelError::Singular { measure }.into());
        }
        Ok(Self { a: *a, det })
    }

    /// x with a x = b.
    #[inline]
    pub fn solve(&self, b: &[f64; 2]) -> Result<[f64; 2], ModelError> {
        let (a, det) = (&self.a, self.det);
        let x = [
            (b[0] * a[1][1] - a[0][1] * b[1]) / det,
            (a[0][0] * b[1] - a[1][0] * b[0]) / det,
        ];
        if x.iter().all(|v| v.is_finite()) {
            Ok(x)
        } else {
            Err(KernelError::NonFinite.into())
        }
    }
}

/// |[`normalised_det2`]| ≥ [`SINGULAR_2X2`] for a finite `det` of `a`, without the two `hypot`
/// where the answer is clear by a wide margin from the squares (a factor 2 on det², far beyond
/// their rounding), the exact test otherwise.
#[inline]
fn nonsingular(a: &[[f64; 2]; 2], det: f64) -> bool {
    let columns = (a[0][0] * a[0][0] + a[1][0] * a[1][0]) * (a[0][1] * a[0][1] + a[1][1] * a[1][1]);
    if columns.is_finite()
        && columns > 0.0
        && det * det > 2.0 * SINGULAR_2X2 * SINGULAR_2X2 * columns
    {
        return true;
    }
    // Never NaN here: 0 where the column scale is not positive and finite.
    normalised_det2(a).abs() >= SINGULAR_2X2
}

/// x with aᵀ x = b.
#[inline]
pub fn solve2_transposed(a: &[[f64; 2]; 2], b: &[f64; 2]) -> Result<[f64; 2], ModelError> {
    solve2(&transpose2(a), b)
}

#[inline]
pub fn transpose2(a: &[[f64; 2]; 2]) -> [[f64; 2]; 2] {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}

/// a b.
pub fn mul2(a: &[[f64; 2]; 2], b: &[f64; 2]) -> [f64; 2] {
    [
        a[0][0] * b[0] + a[0][1] * b[1],
        a[1][0] * b[0] + a[1][1] * b[1],
    ]
}

/// aᵀ b.
pub fn mul2_transposed(a: &[[f64; 2]; 2], b: &[f64; 2]) -> [f64; 2] {
    [
        a[0][0] * b[0] + a[1][0] * b[1],
        a[0][1] * b[0] + a[1][1] * b[1],
    ]
}

pub fn dot2(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

pub fn add2(a: &[f64; 2], b: &[f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

pub fn sub2(a: &[f64; 2], b: &[f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

pub fn norm2(a: &[f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_and_refuses_singular() {
        let a = [[2.0, 1.0], [1.0, 3.0]];
        let x = solve2(&a, &[3.0, 5.0]).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-15 && (x[1] - 1.4).abs() < 1e-15);
        let y = solve2_transposed(&[[2.0, 0.0], [1.0, 1.0]], &[3.0, 1.0]).unwrap();
        assert!((2.0 * y[0] + y[1] - 3.0).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
        assert!(solve2(&[[1.0, 2.0], [2.0, 4.0]], &[1.0, 1.0]).is_err());
        assert!(solve2(&[[f64::NAN, 0.0], [0.0, 1.0]], &[1.0, 1.0]).is_err());
    }

    /// The squared pre-test decides as the normalised determinant does, also at the threshold.
    #[test]
    fn singularity_test_matches_the_normalised_determinant() {
        for &(scale, tilt) in &[
            (1.0, 0.0),
            (1.0, 1e-12),
            (1.0, 0.999e-12),
            (1.0, 1.001e-12),
            (1e-120, 0.5),
            (1e-170, 0.5),
            (1e150, 0.5),
            (3.0, 0.3),
        ] {
            let a: [[f64; 2]; 2] = [[scale, scale * (1.0 - tilt)], [0.5 * scale, 0.5 * scale]];
            let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            let expected = det.is_finite() && normalised_det2(&a).abs() >= SINGULAR_2X2;
            assert_eq!(Factored2::new(&a).is_ok(), expected, "{a:?}");
        }
    }
}

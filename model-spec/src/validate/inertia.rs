//! Physical admissibility of an inertia tensor about the centre of mass: symmetric positive
//! semidefinite, with principal moments that satisfy the triangle inequality (no principal
//! moment exceeds the sum of the other two, as for any real distribution of mass).

/// Eigenvalues of a symmetric 3×3 matrix, ascending, by cyclic Jacobi rotations. Jacobi is
/// slower than the closed-form trigonometric method but stays accurate for the nearly
/// degenerate tensors of slender links (two equal moments), where the closed form loses digits.
pub(crate) fn symmetric_eigenvalues(m: [[f64; 3]; 3]) -> [f64; 3] {
    // Scale to unit size so that squares neither overflow nor underflow.
    let scale = m.iter().flatten().fold(0.0_f64, |acc, v| acc.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return [m[0][0], m[1][1], m[2][2]];
    }
    let mut a = m.map(|row| row.map(|v| v / scale));
    for _sweep in 0..64 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        if off < 1e-36 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // The rotation angle that zeroes a[p][q] (Golub & Van Loan, Alg. 8.4.1).
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
        }
    }
    let mut ev = [a[0][0] * scale, a[1][1] * scale, a[2][2] * scale];
    ev.sort_by(f64::total_cmp);
    ev
}

/// What is wrong with an inertia tensor `[ixx, iyy, izz, ixy, ixz, iyz]`, if anything.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum InertiaFault {
    /// A negative principal moment.
    NotPositiveSemidefinite { principal: [f64; 3] },
    /// The largest principal moment exceeds the sum of the other two.
    Triangle { principal: [f64; 3] },
}

pub(crate) fn check_tensor(c: [f64; 6]) -> Option<InertiaFault> {
    let [ixx, iyy, izz, ixy, ixz, iyz] = c;
    let principal = symmetric_eigenvalues([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]);
    // Tolerance relative to the tensor's size: rounding in the spec's decimals or in the
    // rotation must not make a valid slender-rod tensor (I1 ≈ 0, I2 = I3) fail.
    let size = principal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let tol = 1e-9 * size;
    if principal[0] < -tol {
        return Some(InertiaFault::NotPositiveSemidefinite { principal });
    }
    if principal[0] + principal[1] < principal[2] - tol {
        return Some(InertiaFault::Triangle { principal });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_a_diagonal_matrix_are_its_diagonal() {
        let ev = symmetric_eigenvalues([[3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]);
        assert_eq!(ev, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn eigenvalues_of_a_rotated_tensor_are_recovered() {
        // R diag(1, 2, 4) Rᵀ with R a rotation by 0.3 rad about z then 0.5 about x.
        let d = [1.0, 2.0, 4.0];
        let (cz, sz) = (0.3_f64.cos(), 0.3_f64.sin());
        let (cx, sx) = (0.5_f64.cos(), 0.5_f64.sin());
        let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
        let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = (0..3).map(|k| rx[i][k] * rz[k][j]).sum();
            }
        }
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| r[i][k] * d[k] * r[j][k]).sum();
            }
        }
        let ev = symmetric_eigenvalues(m);
        for (e, want) in ev.iter().zip(d) {
            assert!((e - want).abs() < 1e-12, "{ev:?}");
        }
    }

    #[test]
    fn tensor_checks() {
        assert_eq!(check_tensor([0.1, 0.2, 0.25, 0.01, 0.0, 0.0]), None);
        // A slender rod: one zero moment, two equal.
        assert_eq!(check_tensor([0.0, 0.5, 0.5, 0.0, 0.0, 0.0]), None);
        assert!(matches!(
            check_tensor([-0.1, 0.2, 0.2, 0.0, 0.0, 0.0]),
            Some(InertiaFault::NotPositiveSemidefinite { .. })
        ));
        // Off-diagonal too large: indefinite.
        assert!(matches!(
            check_tensor([0.1, 0.1, 0.1, 0.5, 0.0, 0.0]),
            Some(InertiaFault::NotPositiveSemidefinite { .. })
        ));
        assert!(matches!(
            check_tensor([0.1, 0.1, 0.5, 0.0, 0.0, 0.0]),
            Some(InertiaFault::Triangle { .. })
        ));
    }
}

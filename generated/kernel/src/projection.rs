//! The reduction of tree dynamics onto the actuated coordinates through the loop closures,
//! numerically: S = [I; −Φ_p⁻¹ Φ_a] (q̇ = S q̇_a), Ṡq̇_a from the closure bias, M_r = SᵀMS,
//! h_r = Sᵀ(M Ṡq̇_a + C q̇ + G) and the closure multipliers λ from the passive rows. Coordinates
//! are in model order (the NA actuated first, then the NP passive), with NC = NP closure
//! equations; a spec without closures has NP = NC = 0 and S = I.
//!
//! These functions take what the generated symbolic functions computed (Φ_q, Φ̇_q q̇, M, C q̇, G)
//! so that they are written and tested once, for every spec. The sizes are checked when a
//! generated module instantiates them (`const` assertions), never at run time.

use crate::{ModelError, Real, all_finite, solve};

/// The dynamics reduced to the actuated coordinates: M_r q̈_a + h_r = τ, with
/// M_r = SᵀMS, h_r = Sᵀ(M Ṡq̇_a + C q̇ + G), G_r = SᵀG.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedDynamics<const NA: usize, T = f64> {
    pub mass: [[T; NA]; NA],
    pub bias: [T; NA],
    pub gravity: [T; NA],
}

/// `m v`.
pub fn apply<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R], v: &[T; C]) -> [T; R] {
    let mut out = [T::ZERO; R];
    for r in 0..R {
        for c in 0..C {
            out[r] += m[r][c] * v[c];
        }
    }
    out
}

/// M q̈ + C q̇ + G: the generalized forces of a motion (with q̈ = Ṡq̇_a, the tree bias of the
/// reduced dynamics).
pub fn generalized_forces<T: Real, const N: usize>(
    mass: &[[T; N]; N],
    qdd: &[T; N],
    coriolis: &[[T; N]; N],
    qd: &[T; N],
    gravity: &[T; N],
) -> [T; N] {
    let mq = apply(mass, qdd);
    let cq = apply(coriolis, qd);
    core::array::from_fn(|i| mq[i] + cq[i] + gravity[i])
}

/// q̈ = S q̈_a + Ṡ q̇_a.
pub fn full_acceleration<T: Real, const N: usize, const NA: usize>(
    s: &[[T; NA]; N],
    qdd_a: &[T; NA],
    sqd: &[T; N],
) -> [T; N] {
    let sq = apply(s, qdd_a);
    core::array::from_fn(|i| sq[i] + sqd[i])
}

/// Refuses a non-finite entry of a matrix.
fn finite_rows<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R]) -> bool {
    m.iter().all(|row| all_finite(row))
}

/// Splits Φ_q into its passive block Φ_p (square: NC = NP, checked when instantiated).
fn passive_block<T: Real, const N: usize, const NA: usize, const NP: usize, const NC: usize>(
    jac: &[[T; N]; NC],
) -> [[T; NP]; NP] {
    const { assert!(N == NA + NP && NC == NP, "mobility: NC = NP = N − NA") };
    let mut out = [[T::ZERO; NP]; NP];
    for r in 0..NC.min(NP) {
        for c in 0..NP {
            out[r][c] = jac[r][NA + c];
        }
    }
    out
}

/// S = [I; −Φ_p⁻¹ Φ_a] from the constraint Jacobian Φ_q: q̇ = S q̇_a on the manifold.
pub fn velocity_map<T: Real, const N: usize, const NA: usize, const NP: usize, const NC: usize>(
    jac: &[[T; N]; NC],
) -> Result<[[T; NA]; N], ModelError> {
    if !finite_rows(jac) {
        return Err(ModelError::NonFinite);
    }
    let mut rhs = [[T::ZERO; NA]; NP];
    for r in 0..NC.min(NP) {
        for c in 0..NA {
            rhs[r][c] = -jac[r][c];
        }
    }
    let passive = solve::<T, NP, NA>(passive_block::<T, N, NA, NP, NC>(jac), rhs)?;
    let mut s = [[T::ZERO; NA]; N];
    for (i, row) in s.iter_mut().enumerate().take(NA) {
        row[i] = T::ONE;
    }
    s[NA..].copy_from_slice(&passive);
    Ok(s)
}

/// Ṡ q̇_a, the coordinate accelerations when q̈_a = 0, from Φ_q and the closure bias Φ̇_q q̇
/// (evaluated at q̇ = S q̇_a): Φ_p q̈_p = −Φ̇_q q̇, q̈_a = 0.
pub fn acceleration_bias<
    T: Real,
    const N: usize,
    const NA: usize,
    const NP: usize,
    const NC: usize,
>(
    jac: &[[T; N]; NC],
    closure_bias: &[T; NC],
) -> Result<[T; N], ModelError> {
    if !finite_rows(jac) || !all_finite(closure_bias) {
        return Err(ModelError::NonFinite);
    }
    let mut rhs = [[T::ZERO; 1]; NP];
    for r in 0..NC.min(NP) {
        rhs[r][0] = -closure_bias[r];
    }
    let passive = solve::<T, NP, 1>(passive_block::<T, N, NA, NP, NC>(jac), rhs)?;
    let mut out = [T::ZERO; N];
    for i in 0..NP {
        out[NA + i] = passive[i][0];
    }
    Ok(out)
}

/// M_r = SᵀMS, h_r = Sᵀ tree_bias and G_r = SᵀG, where tree_bias = M Ṡq̇_a + C q̇ + G.
pub fn reduce<T: Real, const N: usize, const NA: usize>(
    mass: &[[T; N]; N],
    s: &[[T; NA]; N],
    tree_bias: &[T; N],
    gravity: &[T; N],
) -> Result<ReducedDynamics<NA, T>, ModelError> {
    let mut ms = [[T::ZERO; NA]; N];
    for i in 0..N {
        for j in 0..NA {
            for k in 0..N {
                ms[i][j] += mass[i][k] * s[k][j];
            }
        }
    }
    let mut out = ReducedDynamics {
        mass: [[T::ZERO; NA]; NA],
        bias: [T::ZERO; NA],
        gravity: [T::ZERO; NA],
    };
    for a in 0..NA {
        for b in 0..NA {
            for k in 0..N {
                out.mass[a][b] += s[k][a] * ms[k][b];
            }
        }
        for k in 0..N {
            out.bias[a] += s[k][a] * tree_bias[k];
            out.gravity[a] += s[k][a] * gravity[k];
        }
    }
    if !finite_rows(&out.mass) || !all_finite(&out.bias) || !all_finite(&out.gravity) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// τ = M_r q̈_a + h_r.
pub fn actuator_forces<T: Real, const NA: usize>(
    r: &ReducedDynamics<NA, T>,
    qdd_a: &[T; NA],
) -> Result<[T; NA], ModelError> {
    if !all_finite(qdd_a) {
        return Err(ModelError::NonFinite);
    }
    let mut tau = apply(&r.mass, qdd_a);
    for (t, b) in tau.iter_mut().zip(r.bias.iter()) {
        *t += *b;
    }
    if !all_finite(&tau) {
        return Err(ModelError::NonFinite);
    }
    Ok(tau)
}

/// q̈_a = M_r⁻¹ (τ − h_r), by a fixed-size factorisation.
pub fn actuated_accelerations<T: Real, const NA: usize>(
    r: &ReducedDynamics<NA, T>,
    tau: &[T; NA],
) -> Result<[T; NA], ModelError> {
    if !all_finite(tau) {
        return Err(ModelError::NonFinite);
    }
    let mut rhs = [[T::ZERO; 1]; NA];
    for i in 0..NA {
        rhs[i][0] = tau[i] - r.bias[i];
    }
    let x = solve::<T, NA, 1>(r.mass, rhs)?;
    let out: [T; NA] = core::array::from_fn(|i| x[i][0]);
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// The closure multipliers λ with the convention M q̈ + C q̇ + G = τ + Φ_qᵀ λ, from the passive
/// rows (τ_p = 0): Φ_pᵀ λ = (M q̈ + C q̇ + G)_p. `tree_forces` is M q̈ + C q̇ + G.
pub fn closure_multipliers<
    T: Real,
    const N: usize,
    const NA: usize,
    const NP: usize,
    const NC: usize,
>(
    jac: &[[T; N]; NC],
    tree_forces: &[T; N],
) -> Result<[T; NC], ModelError> {
    if !finite_rows(jac) || !all_finite(tree_forces) {
        return Err(ModelError::NonFinite);
    }
    let block = passive_block::<T, N, NA, NP, NC>(jac);
    let mut transposed = [[T::ZERO; NP]; NP];
    let mut rhs = [[T::ZERO; 1]; NP];
    for i in 0..NP {
        for r in 0..NP {
            transposed[i][r] = block[r][i];
        }
        rhs[i][0] = tree_forces[NA + i];
    }
    let x = solve::<T, NP, 1>(transposed, rhs)?;
    // NC = NP: λ has one entry per passive row.
    let out: [T; NC] = core::array::from_fn(|i| if i < NP { x[i][0] } else { T::ZERO });
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// J S: a task Jacobian over the tree coordinates mapped to the actuated ones.
pub fn task_jacobian<T: Real, const D: usize, const N: usize, const NA: usize>(
    j_tree: &[[T; N]; D],
    s: &[[T; NA]; N],
) -> Result<[[T; NA]; D], ModelError> {
    let mut out = [[T::ZERO; NA]; D];
    for r in 0..D {
        for c in 0..NA {
            for k in 0..N {
                out[r][c] += j_tree[r][k] * s[k][c];
            }
        }
    }
    if !finite_rows(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// J̇q̇_a = J Ṡq̇_a + J̇ q̇ of a task point, from its tree Jacobian, Ṡq̇_a and its tree bias J̇ q̇.
pub fn task_bias<T: Real, const D: usize, const N: usize>(
    j_tree: &[[T; N]; D],
    sqd: &[T; N],
    tree_bias: &[T; D],
) -> Result<[T; D], ModelError> {
    let mut out = *tree_bias;
    for r in 0..D {
        for k in 0..N {
            out[r] += j_tree[r][k] * sqd[k];
        }
    }
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    // A planar five-bar-like closure: N = 4 (q1, q2 actuated; q3, q4 passive), NC = 2, with an
    // arbitrary full-rank Jacobian; the checks are algebraic identities that hold for any Φ_q.
    const JAC: [[f64; 4]; 2] = [[0.3, -0.7, 0.9, 0.2], [1.1, 0.4, -0.5, 0.8]];

    #[test]
    fn velocity_map_lies_in_the_null_space_of_the_constraints() {
        let s = velocity_map::<f64, 4, 2, 2, 2>(&JAC).unwrap();
        assert_eq!((s[0], s[1]), ([1.0, 0.0], [0.0, 1.0]));
        for r in 0..2 {
            for c in 0..2 {
                let v: f64 = (0..4).map(|k| JAC[r][k] * s[k][c]).sum();
                assert!(v.abs() < 1e-14, "Φ_q S ≠ 0: {v}");
            }
        }
        // A tree without closures: S = I.
        let s = velocity_map::<f64, 2, 2, 0, 0>(&[]).unwrap();
        assert_eq!(s, [[1.0, 0.0], [0.0, 1.0]]);
    }

    #[test]
    fn acceleration_bias_cancels_the_closure_bias() {
        let bias = [0.25, -1.5];
        let sqd = acceleration_bias::<f64, 4, 2, 2, 2>(&JAC, &bias).unwrap();
        assert_eq!((sqd[0], sqd[1]), (0.0, 0.0));
        for r in 0..2 {
            let v: f64 = (0..4).map(|k| JAC[r][k] * sqd[k]).sum::<f64>() + bias[r];
            assert!(v.abs() < 1e-14);
        }
    }

    #[test]
    fn reduction_inverse_and_forward_agree_and_multipliers_balance_the_passive_rows() {
        let m = [
            [2.0, 0.1, 0.3, 0.0],
            [0.1, 1.5, 0.0, 0.2],
            [0.3, 0.0, 1.0, 0.1],
            [0.0, 0.2, 0.1, 0.8],
        ];
        let s = velocity_map::<f64, 4, 2, 2, 2>(&JAC).unwrap();
        let tree_bias = [0.5, -0.2, 0.1, 0.3];
        let g = [0.4, 0.0, -0.1, 0.2];
        let r = reduce(&m, &s, &tree_bias, &g).unwrap();
        assert!((r.mass[0][1] - r.mass[1][0]).abs() < 1e-14, "M_r symmetric");
        let qdd_a = [0.7, -1.3];
        let tau = actuator_forces(&r, &qdd_a).unwrap();
        let back = actuated_accelerations(&r, &tau).unwrap();
        assert!((back[0] - qdd_a[0]).abs() < 1e-12 && (back[1] - qdd_a[1]).abs() < 1e-12);
        // λ from the passive rows of M q̈ + b = τ + Φ_qᵀ λ with τ_p = 0.
        let qdd = apply(&s, &qdd_a);
        let mut forces = apply(&m, &qdd);
        for i in 0..4 {
            forces[i] += tree_bias[i];
        }
        let lambda = closure_multipliers::<f64, 4, 2, 2, 2>(&JAC, &forces).unwrap();
        for i in 2..4 {
            let jt: f64 = (0..2).map(|r| JAC[r][i] * lambda[r]).sum();
            assert!((jt - forces[i]).abs() < 1e-12);
        }
        assert_eq!(
            actuator_forces(&r, &[f64::NAN, 0.0]),
            Err(ModelError::NonFinite)
        );
    }

    #[test]
    fn singular_passive_block_is_an_error() {
        let jac = [[0.3, -0.7, 1.0, 2.0], [1.1, 0.4, 0.5, 1.0]];
        assert!(matches!(
            velocity_map::<f64, 4, 2, 2, 2>(&jac),
            Err(ModelError::Singular { .. })
        ));
    }

    #[test]
    fn task_maps() {
        let s = velocity_map::<f64, 4, 2, 2, 2>(&JAC).unwrap();
        let j_tree = [[1.0, 0.0, 0.5, 0.0], [0.0, 1.0, 0.0, -0.5]];
        let j = task_jacobian(&j_tree, &s).unwrap();
        for r in 0..2 {
            for c in 0..2 {
                let v: f64 = (0..4).map(|k| j_tree[r][k] * s[k][c]).sum();
                assert_eq!(j[r][c], v);
            }
        }
        let b = task_bias(&j_tree, &[0.0, 0.0, 1.0, 2.0], &[0.1, 0.2]).unwrap();
        assert!((b[0] - 0.6).abs() < 1e-15 && (b[1] + 0.8).abs() < 1e-15);
    }
}

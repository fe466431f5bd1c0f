//! The fixed part of every generated module: the error and branch types, the fixed-size linear
//! solve, angle wrapping and circle intersection, and the numeric projection onto the actuated
//! coordinates (S = [I; −Φ_p⁻¹ Φ_a]), which is deliberately not symbolic: a fixed-size
//! factorisation is cheaper, better conditioned and far smaller than a symbolic inverse.
//!
//! The text refers only to the module's constants (`N`, `NA`, `NP`, `NC`) and to the symbolic
//! functions emitted next to it (`mass_matrix`, `closure_jacobian`, …). Loops run over
//! `0..K` on `[_; K]` arrays, so no index can be out of bounds.

/// Types, constants and helpers.
pub const TYPES: &str = r#"
/// Why a model function could not produce a result. Generated code never panics: every
/// failure is one of these.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelError {
    /// A loop or a target cannot be assembled; `measure` is r1² − a² of the circle
    /// intersection (negative: how far the chains fall short, in m²).
    Unreachable { measure: f64 },
    /// A matrix that must be factorised is singular; `measure` is its relative pivot.
    Singular { measure: f64 },
    /// A Newton loop solve did not converge; `residual` is the final residual norm (m).
    NotConverged { residual: f64 },
    /// An input or a result is NaN or infinite.
    NonFinite,
    /// A runtime parameter is non-finite or outside its range (`index` into `PARAMETERS`).
    ParameterOutOfRange { index: usize, value: f64 },
    /// A Newton loop solve converged, but to the other assembly mode than the one asked for
    /// (`measure`: the loop's parallel measure there); start it from a guess in that mode.
    WrongAssembly { measure: f64 },
}

/// An assembly or working mode: the sign of the determinant of a loop's (or chain's) 2×2
/// Jacobian with respect to its two unknown joint angles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    Positive,
    Negative,
}

/// Relative pivot below which a matrix is treated as singular.
const SINGULAR_PIVOT: f64 = 1e-12;

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// Solves `a x = b` by Gaussian elimination with partial pivoting.
fn solve<const K: usize, const R: usize>(
    mut a: [[f64; K]; K],
    mut b: [[f64; R]; K],
) -> Result<[[f64; R]; K], ModelError> {
    // `f64::max` skips NaN, so finiteness is checked entry by entry first.
    if !a.iter().all(|row| all_finite(row)) || !b.iter().all(|row| all_finite(row)) {
        return Err(ModelError::NonFinite);
    }
    let mut scale = 0.0f64;
    for row in a.iter() {
        for v in row.iter() {
            scale = scale.max(libm::fabs(*v));
        }
    }
    if scale == 0.0 {
        scale = 1.0;
    }
    for col in 0..K {
        let mut pivot = col;
        for r in col + 1..K {
            if libm::fabs(a[r][col]) > libm::fabs(a[pivot][col]) {
                pivot = r;
            }
        }
        let measure = a[pivot][col] / scale;
        if !(libm::fabs(measure) > SINGULAR_PIVOT) {
            return Err(ModelError::Singular { measure });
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
    let mut x = [[0.0; R]; K];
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

/// Determinant divided by the product of the column norms (Hadamard ratio, in [−1, 1]):
/// 0 at a singularity, ±1 when the columns are orthogonal.
#[allow(dead_code)] // Only specs with loops or inverse kinematics use it.
fn normalized_determinant<const K: usize>(mut a: [[f64; K]; K]) -> f64 {
    let mut norms = 1.0;
    for c in 0..K {
        let mut s = 0.0;
        for r in 0..K {
            s += a[r][c] * a[r][c];
        }
        norms *= libm::sqrt(s);
    }
    if !(norms > 0.0) || !norms.is_finite() {
        return 0.0;
    }
    let mut det = 1.0;
    for col in 0..K {
        let mut pivot = col;
        for r in col + 1..K {
            if libm::fabs(a[r][col]) > libm::fabs(a[pivot][col]) {
                pivot = r;
            }
        }
        if a[pivot][col] == 0.0 {
            return 0.0;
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

/// `angle` shifted by whole turns into (centre − π, centre + π].
#[allow(dead_code)] // Only specs with loops or inverse kinematics use it.
fn wrap_angle(angle: f64, centre: f64) -> f64 {
    let turn = 2.0 * core::f64::consts::PI;
    let k = libm::floor((centre + core::f64::consts::PI - angle) / turn);
    angle + k * turn
}

/// The third vertex X of a triangle with vertices C1, C2 and sides |X − C1| = r1,
/// |X − C2| = r2, on the side `sign` (+1: X = C1 + (a D + h R90 D)/d with h > 0).
#[allow(dead_code)] // Only specs with loops or inverse kinematics use it.
fn circle_intersection(
    c1: [f64; 2],
    c2: [f64; 2],
    r1_sq: f64,
    r2_sq: f64,
    sign: f64,
) -> Result<[f64; 2], ModelError> {
    let dx = c2[0] - c1[0];
    let dy = c2[1] - c1[1];
    let d_sq = dx * dx + dy * dy;
    if !all_finite(&[dx, dy, r1_sq, r2_sq]) {
        return Err(ModelError::NonFinite);
    }
    if !(d_sq > 1e-24) {
        return Err(ModelError::Singular { measure: d_sq });
    }
    let d = libm::sqrt(d_sq);
    let a = (r1_sq - r2_sq + d_sq) / (2.0 * d);
    let h_sq = r1_sq - a * a;
    if !(h_sq >= 0.0) {
        return Err(ModelError::Unreachable { measure: h_sq });
    }
    let h = sign * libm::sqrt(h_sq);
    Ok([c1[0] + (a * dx - h * dy) / d, c1[1] + (a * dy + h * dx) / d])
}
"#;

/// The numeric projection onto the actuated coordinates and what is built on it.
pub const PROJECTION: &str = r#"
const _: () = assert!(NC == NP, "mobility: closure equations must equal passive coordinates");

/// Splits Φ_q into its passive block Φ_p (NC × NP).
fn passive_block(jac: &[[f64; N]; NC]) -> [[f64; NP]; NC] {
    let mut out = [[0.0; NP]; NC];
    for r in 0..NC {
        for c in 0..NP {
            out[r][c] = jac[r][NA + c];
        }
    }
    out
}

/// S = [I; −Φ_p⁻¹ Φ_a]: q̇ = S q̇_a on the constraint manifold.
pub fn velocity_map(p: &Params, q: &[f64; N]) -> Result<[[f64; NA]; N], ModelError> {
    if !all_finite(q) {
        return Err(ModelError::NonFinite);
    }
    let jac = closure_jacobian(p, q);
    let mut rhs = [[0.0; NA]; NC];
    for r in 0..NC {
        for c in 0..NA {
            rhs[r][c] = -jac[r][c];
        }
    }
    let passive = solve::<NP, NA>(passive_block(&jac), rhs)?;
    let mut s = [[0.0; NA]; N];
    for i in 0..NA {
        s[i][i] = 1.0;
    }
    for i in 0..NP {
        s[NA + i] = passive[i];
    }
    Ok(s)
}

fn apply<const R: usize, const C: usize>(m: &[[f64; C]; R], v: &[f64; C]) -> [f64; R] {
    let mut out = [0.0; R];
    for r in 0..R {
        for c in 0..C {
            out[r] += m[r][c] * v[c];
        }
    }
    out
}

/// All coordinate velocities q̇ = S q̇_a.
pub fn full_velocity(p: &Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; N], ModelError> {
    if !all_finite(qd_a) {
        return Err(ModelError::NonFinite);
    }
    let s = velocity_map(p, q)?;
    let qd = apply(&s, qd_a);
    if !all_finite(&qd) {
        return Err(ModelError::NonFinite);
    }
    Ok(qd)
}

/// Ṡ q̇_a: the coordinate accelerations when q̈_a = 0 (Φ_q q̈ + Φ̇_q q̇ = 0).
pub fn acceleration_bias(p: &Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; N], ModelError> {
    let qd = full_velocity(p, q, qd_a)?;
    let bias = closure_bias(p, q, &qd);
    let jac = closure_jacobian(p, q);
    let mut rhs = [[0.0; 1]; NC];
    for r in 0..NC {
        rhs[r][0] = -bias[r];
    }
    let passive = solve::<NP, 1>(passive_block(&jac), rhs)?;
    let mut out = [0.0; N];
    for i in 0..NP {
        out[NA + i] = passive[i][0];
    }
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// The dynamics reduced to the actuated coordinates: M_r q̈_a + h_r = τ, with
/// M_r = SᵀMS, h_r = Sᵀ(M Ṡq̇_a + C q̇ + G), G_r = SᵀG.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedDynamics {
    pub mass: [[f64; NA]; NA],
    pub bias: [f64; NA],
    pub gravity: [f64; NA],
}

struct Projected {
    s: [[f64; NA]; N],
    qd: [f64; N],
    sqd: [f64; N],
    m: [[f64; N]; N],
    tree_bias: [f64; N],
    g: [f64; N],
}

fn project(p: &Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<Projected, ModelError> {
    if !all_finite(q) || !all_finite(qd_a) {
        return Err(ModelError::NonFinite);
    }
    let s = velocity_map(p, q)?;
    let qd = apply(&s, qd_a);
    let bias = closure_bias(p, q, &qd);
    let jac = closure_jacobian(p, q);
    let mut rhs = [[0.0; 1]; NC];
    for r in 0..NC {
        rhs[r][0] = -bias[r];
    }
    let passive = solve::<NP, 1>(passive_block(&jac), rhs)?;
    let mut sqd = [0.0; N];
    for i in 0..NP {
        sqd[NA + i] = passive[i][0];
    }
    let m = mass_matrix(p, q);
    let c = coriolis_matrix(p, q, &qd);
    let g = gravity_vector(p, q);
    let msqd = apply(&m, &sqd);
    let cqd = apply(&c, &qd);
    let mut tree_bias = [0.0; N];
    for i in 0..N {
        tree_bias[i] = msqd[i] + cqd[i] + g[i];
    }
    Ok(Projected { s, qd, sqd, m, tree_bias, g })
}

fn reduce(pr: &Projected) -> ReducedDynamics {
    let mut ms = [[0.0; NA]; N];
    for i in 0..N {
        for j in 0..NA {
            for k in 0..N {
                ms[i][j] += pr.m[i][k] * pr.s[k][j];
            }
        }
    }
    let mut mass = [[0.0; NA]; NA];
    let mut bias = [0.0; NA];
    let mut gravity = [0.0; NA];
    for a in 0..NA {
        for b in 0..NA {
            for k in 0..N {
                mass[a][b] += pr.s[k][a] * ms[k][b];
            }
        }
        for k in 0..N {
            bias[a] += pr.s[k][a] * pr.tree_bias[k];
            gravity[a] += pr.s[k][a] * pr.g[k];
        }
    }
    ReducedDynamics { mass, bias, gravity }
}

/// M_r, h_r and G_r at a state on the constraint manifold.
pub fn reduced_dynamics(p: &Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<ReducedDynamics, ModelError> {
    let r = reduce(&project(p, q, qd_a)?);
    if !all_finite(&r.bias) || !r.mass.iter().all(|row| all_finite(row)) {
        return Err(ModelError::NonFinite);
    }
    Ok(r)
}

/// Inverse dynamics τ = M_r q̈_a + h_r (actuator torques or forces).
pub fn inverse_dynamics(p: &Params, q: &[f64; N], qd_a: &[f64; NA], qdd_a: &[f64; NA]) -> Result<[f64; NA], ModelError> {
    if !all_finite(qdd_a) {
        return Err(ModelError::NonFinite);
    }
    let r = reduced_dynamics(p, q, qd_a)?;
    let mut tau = apply(&r.mass, qdd_a);
    for i in 0..NA {
        tau[i] += r.bias[i];
    }
    if !all_finite(&tau) {
        return Err(ModelError::NonFinite);
    }
    Ok(tau)
}

/// Forward dynamics q̈_a = M_r⁻¹ (τ − h_r), by a fixed-size factorisation.
pub fn forward_dynamics(p: &Params, q: &[f64; N], qd_a: &[f64; NA], tau: &[f64; NA]) -> Result<[f64; NA], ModelError> {
    if !all_finite(tau) {
        return Err(ModelError::NonFinite);
    }
    let r = reduced_dynamics(p, q, qd_a)?;
    let mut rhs = [[0.0; 1]; NA];
    for i in 0..NA {
        rhs[i][0] = tau[i] - r.bias[i];
    }
    let x = solve::<NA, 1>(r.mass, rhs)?;
    let mut out = [0.0; NA];
    for i in 0..NA {
        out[i] = x[i][0];
    }
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}

/// The closure multipliers λ (forces in the cut joints, world frame) with the convention
/// M q̈ + C q̇ + G = τ + Φ_qᵀ λ, from the passive rows: Φ_pᵀ λ = (M q̈ + C q̇ + G)_p.
pub fn constraint_forces(p: &Params, q: &[f64; N], qd_a: &[f64; NA], qdd_a: &[f64; NA]) -> Result<[f64; NC], ModelError> {
    if !all_finite(qdd_a) {
        return Err(ModelError::NonFinite);
    }
    let pr = project(p, q, qd_a)?;
    let sqdd = apply(&pr.s, qdd_a);
    let mut qdd = [0.0; N];
    for i in 0..N {
        qdd[i] = sqdd[i] + pr.sqd[i];
    }
    let mqdd = apply(&pr.m, &qdd);
    let c = coriolis_matrix(p, q, &pr.qd);
    let cqd = apply(&c, &pr.qd);
    let jac = closure_jacobian(p, q);
    let block = passive_block(&jac);
    let mut transposed = [[0.0; NC]; NP];
    let mut rhs = [[0.0; 1]; NP];
    for i in 0..NP {
        for r in 0..NC {
            transposed[i][r] = block[r][i];
        }
        rhs[i][0] = mqdd[NA + i] + cqd[NA + i] + pr.g[NA + i];
    }
    let x = solve::<NP, 1>(transposed, rhs)?;
    let mut out = [0.0; NC];
    for i in 0..NC {
        out[i] = x[i][0];
    }
    if !all_finite(&out) {
        return Err(ModelError::NonFinite);
    }
    Ok(out)
}
"#;

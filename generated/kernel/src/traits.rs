//! The contract every generated module fulfils, on top of its free functions (which stay the
//! module's public API: `mass_matrix`, `inverse_dynamics`, `<task>_jacobian`, …). A module
//! implements [`Linkage`] on its unit struct `Model`, and [`TaskPoint`] (and, where the spec
//! gives the chains, [`InverseKinematics`]) on one unit struct per task point, so that a
//! controller, a simulator or a test can be written once, generic over specs.
//!
//! Sizes are const parameters: `N` tree coordinates in model order (the `NA` actuated first),
//! `NC` closure equations, `NL` loop solve steps, `D` task-space dimensions, `K` IK chains.

use crate::{Branch, ModelError, ReducedDynamics};

/// One generated model: names, limits and modes from the spec, and its functions.
pub trait Linkage<const N: usize, const NA: usize, const NC: usize, const NL: usize> {
    /// The runtime parameters (`Params` of the module).
    type Params: Copy + Default + PartialEq + core::fmt::Debug;

    /// The spec's model name.
    const NAME: &'static str;
    /// Coordinate names, in model order.
    const COORDINATES: [&'static str; N];
    /// Joint limits `(min, max)` per coordinate (rad or m); `(-∞, +∞)` where the spec gives none.
    const JOINT_LIMITS: [(f64, f64); N];
    /// Default assembly mode of each loop solve step.
    const DEFAULT_ASSEMBLY: [Branch; NL];
    /// Every numeric parameter's name (fixed, runtime, derived), in spec order.
    const PARAMETERS: &'static [&'static str];
    /// Task point names, in spec order.
    const TASK_POINTS: &'static [&'static str];

    /// Every runtime parameter finite and within its spec range.
    fn check(p: &Self::Params) -> Result<(), ModelError>;
    /// The value of parameter `index` of [`Linkage::PARAMETERS`] under `p`.
    fn parameter_value(p: &Self::Params, index: usize) -> Option<f64>;

    /// Mass matrix M(q) in tree coordinates.
    fn mass_matrix(p: &Self::Params, q: &[f64; N]) -> [[f64; N]; N];
    /// Coriolis matrix C(q, q̇) (Christoffel symbols).
    fn coriolis_matrix(p: &Self::Params, q: &[f64; N], qd: &[f64; N]) -> [[f64; N]; N];
    /// Gravity vector G(q).
    fn gravity_vector(p: &Self::Params, q: &[f64; N]) -> [f64; N];
    /// Kinetic energy (J).
    fn kinetic_energy(p: &Self::Params, q: &[f64; N], qd: &[f64; N]) -> f64;
    /// Potential energy (J).
    fn potential_energy(p: &Self::Params, q: &[f64; N]) -> f64;
    /// Loop-closure residual Φ(q).
    fn closure_residual(p: &Self::Params, q: &[f64; N]) -> [f64; NC];
    /// Constraint Jacobian Φ_q.
    fn closure_jacobian(p: &Self::Params, q: &[f64; N]) -> [[f64; N]; NC];
    /// Constraint bias Φ̇_q q̇.
    fn closure_bias(p: &Self::Params, q: &[f64; N], qd: &[f64; N]) -> [f64; NC];
    /// All coordinates from the actuated ones in the given assembly modes.
    fn passive_coordinates_in(
        p: &Self::Params,
        qa: &[f64; NA],
        guess: &[f64; N],
        modes: &[Branch; NL],
    ) -> Result<[f64; N], ModelError>;
    /// All coordinates from the actuated ones in the default assembly modes.
    fn passive_coordinates(
        p: &Self::Params,
        qa: &[f64; NA],
        guess: &[f64; N],
    ) -> Result<[f64; N], ModelError> {
        Self::passive_coordinates_in(p, qa, guess, &Self::DEFAULT_ASSEMBLY)
    }
    /// Parallel singularity measure of each loop solve step (sign: assembly mode).
    fn parallel_measures(p: &Self::Params, q: &[f64; N]) -> [f64; NL];
    /// S: q̇ = S q̇_a.
    fn velocity_map(p: &Self::Params, q: &[f64; N]) -> Result<[[f64; NA]; N], ModelError>;
    /// q̇ = S q̇_a.
    fn full_velocity(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<[f64; N], ModelError>;
    /// Ṡ q̇_a.
    fn acceleration_bias(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<[f64; N], ModelError>;
    /// M_r, h_r, G_r.
    fn reduced_dynamics(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics<NA>, ModelError>;
    /// τ = M_r q̈_a + h_r.
    fn inverse_dynamics(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError>;
    /// q̈_a = M_r⁻¹ (τ − h_r).
    fn forward_dynamics(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError>;
    /// The closure multipliers λ (M q̈ + C q̇ + G = τ + Φ_qᵀ λ).
    fn constraint_forces(
        p: &Self::Params,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError>;
}

/// A task point of a generated model (`D` = 2 in planar specs, 3 in spatial ones).
pub trait TaskPoint<const N: usize, const NA: usize, const D: usize> {
    /// The runtime parameters of the model the point belongs to.
    type Params;
    /// The spec's name of the point.
    const NAME: &'static str;
    /// World position (m).
    fn position(p: &Self::Params, q: &[f64; N]) -> [f64; D];
    /// Jacobian over all tree coordinates.
    fn jacobian_tree(p: &Self::Params, q: &[f64; N]) -> [[f64; N]; D];
    /// J̇ q̇ over the tree coordinates.
    fn bias_tree(p: &Self::Params, q: &[f64; N], qd: &[f64; N]) -> [f64; D];
    /// Jacobian over the actuated coordinates, J S.
    fn jacobian(p: &Self::Params, q: &[f64; N]) -> Result<[[f64; NA]; D], ModelError>;
    /// J̇ q̇_a: the point's acceleration when q̈_a = 0.
    fn jdot_qd(p: &Self::Params, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; D], ModelError>;
}

/// Closed-form inverse kinematics of a planar task point reached by `K` chains.
pub trait InverseKinematics<const N: usize, const NA: usize, const K: usize>:
    TaskPoint<N, NA, 2>
{
    /// The spec's working mode of each chain.
    const DEFAULT_WORKING_MODES: [Branch; K];
    /// Every coordinate placing the point at `target`, each chain in its mode.
    fn inverse_kinematics(
        p: &Self::Params,
        target: &[f64; 2],
        modes: &[Branch; K],
    ) -> Result<[f64; N], ModelError>;
    /// Serial singularity measure of each chain (sign: working mode).
    fn serial_measures(p: &Self::Params, q: &[f64; N]) -> [f64; K];
}

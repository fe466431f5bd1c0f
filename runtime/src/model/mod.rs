//! The mechanism model as the controller, the simulator, the set-up search and the safety
//! supervisor use it: exactly the calls they need, behind one trait, so that the same code runs
//! on the generated modules (`generated::knee_5bar_leg`, `generated::knee_5bar`) and, for tests
//! and the benchmark baseline, on the independent numeric Lagrangian (`crosscheck`).
//!
//! [`Mechanism`] is generic over the sizes of one closed-chain model with two actuated
//! coordinates: `N` tree coordinates in model order (actuated first), `NC` closure equations,
//! `K` chains reaching the foot, `NL` loops. The two models of this device are
//! [`LegModel`] (device + leg: Q1 Q2 Q3 Q4 ρ1 ρ2; loops `foot`, `heel`; chains L1–L3, L2–L4 and
//! the leg) and [`DeviceModel`] (device only: Q1 Q2 Q3 Q4; loop `foot`; chains L1–L3, L2–L4).
//!
//! Sign conventions are the generated API's (docs/generated-api.md): M q̈ + C q̇ + G = τ + Φ_qᵀ λ
//! with Φ = p_a − p_b per closure; for the `heel` closure (p_heel − p_foot) its λ is the force
//! the device's foot exerts on the patient's heel.
//!
//! Names, sizes, joint limits and modes are the generated modules' (from the spec): the working
//! modes ([`Mechanism::working_modes`], the `foot` task point's `DEFAULT_WORKING_MODES`: the sign
//! of each chain's elbow sine) and assembly modes (each module's `DEFAULT_ASSEMBLY`: the sign of
//! each loop's passive determinant) were chosen by the geometry analysis
//! (tests/tests/device_geometry.rs): chain L1–L3 with sin Q3 < 0, chain L2–L4 with sin Q4 > 0,
//! the leg with sin ρ2 > 0 (knee above the table); device loop det ∂Φ/∂(Q3, Q4) < 0, leg loop
//! det ∂Φ/∂(ρ1, ρ2) = T S sin ρ2 > 0. The joint limits are `knee_5bar_leg::JOINT_LIMITS`.
//!
//! Where several calls read the same configuration (a control cycle's reference, the plant's
//! stages), [`Mechanism::kinematics`] computes its state once (the generated modules'
//! `Kinematics`: every sine and cosine) and the `*_at` twins read it, with the same values as the
//! calls at q; the numeric baseline has no such state and keeps the trait's defaults.

pub mod device_params;
pub mod generated;
pub mod linalg;
pub mod no_patient;
mod placement;

#[cfg(feature = "baseline")]
pub mod numeric;

pub use model_kernel::Branch;
pub use placement::{HIP_Y_M, LegPlacement};

use ::generated::{knee_5bar as dev, knee_5bar_leg as leg};
use thiserror::Error;

/// Actuated coordinates (Q1, Q2) of both models.
pub const NA: usize = 2;
/// Coordinates of the device + leg model: Q1 Q2 Q3 Q4 ρ1 ρ2.
pub const LEG_N: usize = leg::N;
/// Coordinates of the device model: Q1 Q2 Q3 Q4.
pub const DEVICE_N: usize = dev::N;

/// Index of ρ1 (thigh angle) and ρ2 (knee angle) in the leg model's coordinates.
pub const RHO1: usize = 4;
pub const RHO2: usize = 5;

/// Why a model evaluation failed: what the model functions report (the kernel's error, shared
/// by the generated modules and, mapped, the numeric baseline), or what only the runtime finds.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error(transparent)]
    Model(#[from] model_kernel::ModelError),
    /// A runtime parameter outside the spec's range, by its spec name (the kernel's error gives
    /// its index into the module's `PARAMETERS`).
    #[error("parameter {name} = {value} is outside the spec's range")]
    ParameterOutOfRange { name: &'static str, value: f64 },
    /// The numeric baseline's loop solve landed in the other assembly mode of loop `loop_index`.
    #[error("loop {loop_index} left its assembly mode (determinant {determinant:e})")]
    AssemblyFlipped { loop_index: usize, determinant: f64 },
    /// Anything else: the numeric backend's own failures, and the runtime's consistency checks.
    #[error("{0}")]
    Backend(String),
}

/// M_r q̈_a + h_r = τ_a in the actuated coordinates, and the gravity part G_r of h_r.
pub type ReducedDynamics = model_kernel::ReducedDynamics<NA>;

/// One configuration as a model's `*_at` methods read it: q with whatever the model computes once
/// per configuration (for the generated modules their `Kinematics`, every coordinate's sine and
/// cosine; for a model without such state, q itself). Made by [`Mechanism::kinematics`].
pub trait Configuration<const N: usize>: Copy + core::fmt::Debug {
    /// The configuration, in model order.
    fn q(&self) -> &[f64; N];
    /// sin q and cos q, where the state holds them (so that another model's state at some of
    /// the same coordinates can be made from them: [`Mechanism::kinematics_from`]).
    fn sin_cos(&self) -> Option<(&[f64; N], &[f64; N])> {
        None
    }
}

impl<const N: usize> Configuration<N> for [f64; N] {
    fn q(&self) -> &[f64; N] {
        self
    }
}

/// One closed-chain model with two actuated coordinates (see the module notes for the sizes).
/// Every method refuses non-finite input with the kernel's `ModelError::NonFinite` rather than
/// returning NaN.
pub trait Mechanism<const N: usize, const NC: usize, const K: usize, const NL: usize> {
    /// The spec's name (`knee_5bar_leg`, `knee_5bar`).
    fn name(&self) -> &'static str;
    /// Coordinate names in model order.
    fn coordinates(&self) -> [&'static str; N];
    /// Every numeric parameter with the spec's names (fixed, runtime and derived), spec order.
    fn parameters(&self) -> Vec<(String, f64)>;

    /// The full coordinates closing every loop for the actuated `qa`, in the model's assembly
    /// modes; `guess` (full coordinates) seeds iterative solvers.
    fn passive_coordinates(&self, qa: &[f64; NA], guess: &[f64; N])
    -> Result<[f64; N], ModelError>;
    /// S (N × NA): q̇ = S q̇_a.
    fn velocity_map(&self, q: &[f64; N]) -> Result<[[f64; NA]; N], ModelError>;
    /// M_r, h_r, G_r at (q, q̇_a).
    fn reduced_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError>;
    /// τ_a = M_r q̈_a + h_r.
    fn inverse_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError>;
    /// q̈_a = M_r⁻¹ (τ_a − h_r).
    fn forward_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError>;
    /// λ (closures in spec order, x and y each) for the motion (q, q̇_a, q̈_a) under the
    /// actuated torques that produce it.
    fn constraint_forces(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError>;
    /// Φ(q).
    fn closure_residual(&self, q: &[f64; N]) -> [f64; NC];
    /// Φ_q(q).
    fn closure_jacobian(&self, q: &[f64; N]) -> [[f64; N]; NC];

    /// The foot (L3's tip) in the device frame.
    fn foot_position(&self, q: &[f64; N]) -> [f64; 2];
    /// ∂foot/∂q_a on the closed chain.
    fn foot_jacobian(&self, q: &[f64; N]) -> Result<[[f64; NA]; 2], ModelError>;
    /// J̇ q̇_a (foot acceleration = J q̈_a + J̇ q̇_a).
    fn foot_jdot_qd(&self, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; 2], ModelError>;
    /// The spec's working mode of each chain to the foot (what [`Self::foot_inverse_kinematics`]
    /// is given everywhere in the runtime).
    fn working_modes(&self) -> [Branch; K];
    /// All coordinates placing the foot at `target`, each chain in its working mode.
    fn foot_inverse_kinematics(
        &self,
        target: &[f64; 2],
        modes: &[Branch; K],
    ) -> Result<[f64; N], ModelError>;
    /// Serial singularity measure of each chain to the foot: sin of its elbow, signed.
    fn serial_measures(&self, q: &[f64; N]) -> [f64; K];
    /// Parallel singularity measure of each loop: det/Π|col| of its passive block, signed.
    fn parallel_measures(&self, q: &[f64; N]) -> [f64; NL];

    /// T(q, q̇).
    fn kinetic_energy(&self, q: &[f64; N], qd: &[f64; N]) -> f64;
    /// V(q).
    fn potential_energy(&self, q: &[f64; N]) -> f64;

    /// q̇ = S q̇_a.
    fn full_velocity(&self, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; N], ModelError> {
        let s = self.velocity_map(q)?;
        Ok(std::array::from_fn(|i| {
            s[i][0] * qd_a[0] + s[i][1] * qd_a[1]
        }))
    }

    // One configuration, several calls: the state of q computed once ([`Self::kinematics`]) and
    // read by the `*_at` twins of the calls above, which give the same values (a model without
    // per-configuration state keeps the defaults: the calls at q).

    /// What the `*_at` methods read at one configuration.
    type Kinematics: Configuration<N>;
    /// The state of `q` (non-finite q: the kernel's `ModelError::NonFinite`).
    fn kinematics(&self, q: &[f64; N]) -> Result<Self::Kinematics, ModelError>;
    /// The state of `q` given `sin` and `cos`, the sines and cosines of q's entries (taken from
    /// another model's state at the same coordinates); the default ignores them.
    fn kinematics_from(
        &self,
        q: &[f64; N],
        sin: &[f64; N],
        cos: &[f64; N],
    ) -> Result<Self::Kinematics, ModelError> {
        let _ = (sin, cos);
        self.kinematics(q)
    }
    /// [`Self::velocity_map`] at `kin`.
    fn velocity_map_at(&self, kin: &Self::Kinematics) -> Result<[[f64; NA]; N], ModelError> {
        self.velocity_map(kin.q())
    }
    /// [`Self::full_velocity`] at `kin`.
    fn full_velocity_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<[f64; N], ModelError> {
        self.full_velocity(kin.q(), qd_a)
    }
    /// [`Self::reduced_dynamics`] at `kin`.
    fn reduced_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError> {
        self.reduced_dynamics(kin.q(), qd_a)
    }
    /// [`Self::inverse_dynamics`] at `kin`.
    fn inverse_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        self.inverse_dynamics(kin.q(), qd_a, qdd_a)
    }
    /// [`Self::forward_dynamics`] at `kin`.
    fn forward_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        self.forward_dynamics(kin.q(), qd_a, tau)
    }
    /// [`Self::constraint_forces`] at `kin`.
    fn constraint_forces_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError> {
        self.constraint_forces(kin.q(), qd_a, qdd_a)
    }
    /// [`Self::inverse_dynamics_at`] and [`Self::constraint_forces_at`] of one motion, (τ, λ):
    /// the same values, the work they share done once where the model can.
    fn inverse_dynamics_with_constraint_forces_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<([f64; NA], [f64; NC]), ModelError> {
        Ok((
            self.inverse_dynamics_at(kin, qd_a, qdd_a)?,
            self.constraint_forces_at(kin, qd_a, qdd_a)?,
        ))
    }
    /// The reduced mass matrix M_r at `kin` (the `mass` of [`Self::reduced_dynamics_at`], which
    /// it equals; the default computes all of it).
    fn reduced_mass_matrix_at(
        &self,
        kin: &Self::Kinematics,
    ) -> Result<[[f64; NA]; NA], ModelError> {
        Ok(self.reduced_dynamics_at(kin, &[0.0; NA])?.mass)
    }
    /// [`Self::serial_measures`] at `kin`.
    fn serial_measures_at(&self, kin: &Self::Kinematics) -> [f64; K] {
        self.serial_measures(kin.q())
    }
    /// [`Self::parallel_measures`] at `kin`.
    fn parallel_measures_at(&self, kin: &Self::Kinematics) -> [f64; NL] {
        self.parallel_measures(kin.q())
    }
    /// [`Self::foot_jacobian`] at `kin`.
    fn foot_jacobian_at(&self, kin: &Self::Kinematics) -> Result<[[f64; NA]; 2], ModelError> {
        self.foot_jacobian(kin.q())
    }
    /// [`Self::foot_jdot_qd`] at `kin`.
    fn foot_jdot_qd_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<[f64; 2], ModelError> {
        self.foot_jdot_qd(kin.q(), qd_a)
    }
}

/// The device + leg model (Q1 Q2 Q3 Q4 ρ1 ρ2; loops foot, heel; chains L1–L3, L2–L4, leg).
pub trait LegModel: Mechanism<LEG_N, { leg::NC }, { leg::FOOT_CHAINS }, { leg::NL }> {
    /// The hip joint in the device frame.
    fn hip(&self) -> [f64; 2];
    /// The runtime parameters the model was built with.
    fn leg_parameters(&self) -> &leg::Params;
}

/// The device model alone (Q1 Q2 Q3 Q4; loop foot; chains L1–L3, L2–L4).
pub trait DeviceModel: Mechanism<DEVICE_N, { dev::NC }, { dev::FOOT_CHAINS }, { dev::NL }> {}

impl<T: Mechanism<DEVICE_N, { dev::NC }, { dev::FOOT_CHAINS }, { dev::NL }>> DeviceModel for T {}

/// Refuses a non-finite entry.
#[cfg_attr(not(feature = "baseline"), allow(dead_code))]
pub(crate) fn check_finite(values: &[f64]) -> Result<(), ModelError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(model_kernel::ModelError::NonFinite.into())
    }
}

/// The device's singularity margin at a configuration: the smallest of |sin Q3|, |sin Q4| and
/// the device loop's parallel measure taken with the sign of its assembly mode
/// (`knee_5bar::DEFAULT_ASSEMBLY`; a flipped assembly counts as negative).
pub fn device_margin(serial: &[f64], device_parallel: f64) -> f64 {
    let serial_min = serial
        .iter()
        .take(2)
        .map(|s| s.abs())
        .fold(f64::INFINITY, f64::min);
    serial_min.min(device_parallel * dev::DEFAULT_ASSEMBLY[0].sign())
}

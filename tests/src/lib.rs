//! An independent numeric Lagrangian, built only from the parsed spec (never from the symbolic
//! engine), against which the generated code is checked.
//!
//! [`NumericModel`] evaluates a `model_spec::Linkage` numerically: forward kinematics generic
//! over the number type, so that every derivative (Jacobians, ∂M/∂q, Φ̇_q q̇, J̇ q̇) comes from
//! dual numbers; the tree dynamics (M, Christoffel C, G, energies); the loop closures; the
//! projection onto the actuated coordinates with inverse and forward dynamics and the KKT
//! multipliers; task points; reproducible random consistent states and rest configurations;
//! and an RK4 integrator.
//! The public API takes coordinate slices in model order (actuated first) and returns
//! nalgebra `DMatrix` / `DVector`, so a comparison with generated code is one line.

pub mod assembly;
pub mod closure;
pub mod dynamics;
pub mod error;
pub mod kinematics;
pub mod model;
pub mod number;
pub mod projection;
pub mod rest;
pub mod sampling;
pub mod simulate;
pub mod task;

pub use assembly::normalised_determinant;
pub use dynamics::TreeDynamics;
pub use error::Error;
pub use kinematics::Pose;
pub use model::{Cut, DriveValues, NumericModel};
pub use projection::{ConstraintSolution, ReducedDynamics};
pub use sampling::{Acceptance, SplitMix64, State, StateSampler};
pub use simulate::{Free, Sample, Torque};

//! `model-kernel`: what every generated module shares, written once and tested here rather than
//! pasted into each module. `no_std`, no allocation, no panicking path: fixed-size arrays, loops
//! over `0..K` of `[_; K]` arrays, and every failure a [`ModelError`] value.
//!
//! - [`error`]: [`ModelError`], why a model function could not produce a result.
//! - [`mode`]: [`Branch`], an assembly or working mode, and its sign in a dyad solve.
//! - [`linalg`]: the fixed-size solve and the normalised determinant (the singularity measure).
//! - [`geometry`]: circle intersection (the closed-form dyad) and angle wrapping.
//! - [`projection`]: the numeric reduction onto the actuated coordinates through the closures.
//! - [`trig`]: [`sincos`], the sines and cosines of a function's angles in one vectorisable pass.
//! - [`traits`]: [`Linkage`], [`TaskPoint`] and [`InverseKinematics`], implemented by every
//!   generated module on top of its free functions, so that callers can be generic over specs.
#![no_std]
// `!(x > y)` is deliberate throughout: unlike `x <= y` it is true for NaN, so a NaN measure is
// refused. Index loops over fixed-size arrays read as the formulas they implement.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

#[cfg(test)]
extern crate std;

pub mod error;
pub mod geometry;
pub mod linalg;
pub mod mode;
pub mod projection;
pub mod real;
pub mod traits;
pub mod trig;

pub use error::ModelError;
pub use geometry::{circle_intersection, wrap_angle};
pub use linalg::{
    SINGULAR_PIVOT, all_finite, all_finite_rows, newton_step, norm, normalized_determinant, solve,
};
pub use mode::Branch;
pub use projection::ReducedDynamics;
pub use real::Real;
pub use traits::{InverseKinematics, Linkage, TaskPoint};
pub use trig::sincos;

/// Newton iterations of a loop solve that has no closed form.
pub const NEWTON_ITERATIONS: usize = 30;
/// A Newton loop solve stops once the residual norm is below this (m), in `f64`.
pub const NEWTON_TOLERANCE: f64 = <f64 as Real>::NEWTON_TOLERANCE;
/// A Newton loop solve is accepted when its final residual norm is below this (m), in `f64`.
pub const NEWTON_ACCEPT: f64 = <f64 as Real>::NEWTON_ACCEPT;

//! The number types the numeric reference computes with: plain `f64` and (nested) dual numbers
//! over it, so that one generic implementation of the kinematics yields exact derivatives of any
//! order by seeding the inputs, never by finite differences.

use nalgebra::DVector;
use num_dual::{Dual, DualNum};

/// A scalar the kinematics can be evaluated with: `f64`, `Dual<f64>`, `Dual2<f64>`,
/// `Dual<Dual<f64>>`, ...
pub trait Real: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Real for T {}

/// `x + ε·dir`: the inputs seeded for a first derivative in the direction `dir`.
pub fn seed<T: Real>(x: &[T], dir: &[T]) -> Vec<Dual<T>> {
    x.iter().zip(dir).map(|(&x, &d)| Dual::new(x, d)).collect()
}

/// `x + ε·e_k`: the inputs seeded for the partial derivative with respect to `x[k]`.
pub fn seed_axis<T: Real>(x: &[T], k: usize) -> Vec<Dual<T>> {
    x.iter()
        .enumerate()
        .map(|(i, &x)| Dual::new(x, if i == k { T::one() } else { T::zero() }))
        .collect()
}

/// `x` as dual numbers with a zero derivative part (a constant for the outer derivative).
pub fn lift<T: Real>(x: &[T]) -> Vec<Dual<T>> {
    x.iter().map(|&x| Dual::from_re(x)).collect()
}

/// Converts a spec constant into the number type.
pub fn constant<T: Real>(v: f64) -> T {
    T::from(v)
}

/// The `k`-th unit vector of length `n`.
pub fn unit(n: usize, k: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[k] = 1.0;
    e
}

/// A slice as an nalgebra vector (for the `DVector` results of the public API).
pub fn to_vector(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

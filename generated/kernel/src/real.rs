//! The floating-point types generated code may compute in: `f64`, and `f32` for controllers on
//! microcontrollers with a single-precision FPU. The kernel's solves and geometry are written
//! once over [`Real`]; each type brings its `libm` functions and the tolerances that suit its
//! precision.

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point type of generated code.
pub trait Real:
    Copy
    + Debug
    + Default
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    const TWO: Self;
    const PI: Self;
    /// Relative pivot below which a matrix is treated as singular.
    const SINGULAR_PIVOT: Self;
    /// Squared distance below which two circle centres coincide.
    const COINCIDENT_SQ: Self;
    /// A Newton loop solve stops once the residual norm is below this (m).
    const NEWTON_TOLERANCE: Self;
    /// A Newton loop solve is accepted when its final residual norm is below this (m).
    const NEWTON_ACCEPT: Self;

    fn abs(self) -> Self;
    fn sqrt(self) -> Self;
    fn floor(self) -> Self;
    fn is_finite(self) -> bool;
    /// For error values, which are always `f64`.
    fn to_f64(self) -> f64;
    /// sin and cos of every angle (see [`crate::trig`]).
    fn sincos_all<const K: usize>(x: [Self; K]) -> ([Self; K], [Self; K]);
}

impl Real for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    const TWO: f64 = 2.0;
    const PI: f64 = core::f64::consts::PI;
    const SINGULAR_PIVOT: f64 = 1e-12;
    const COINCIDENT_SQ: f64 = 1e-24;
    const NEWTON_TOLERANCE: f64 = 1e-13;
    const NEWTON_ACCEPT: f64 = 1e-9;

    fn abs(self) -> f64 {
        libm::fabs(self)
    }
    fn sqrt(self) -> f64 {
        libm::sqrt(self)
    }
    fn floor(self) -> f64 {
        libm::floor(self)
    }
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sincos_all<const K: usize>(x: [f64; K]) -> ([f64; K], [f64; K]) {
        crate::trig::sincos_f64(x)
    }
}

/// Single precision: ε ≈ 1.2e-7, so pivots and residuals are judged at about a hundred times
/// that (a Newton residual of 1e-5 m is a hundredth of a millimetre).
impl Real for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    const TWO: f32 = 2.0;
    const PI: f32 = core::f32::consts::PI;
    const SINGULAR_PIVOT: f32 = 1e-5;
    const COINCIDENT_SQ: f32 = 1e-12;
    const NEWTON_TOLERANCE: f32 = 1e-6;
    const NEWTON_ACCEPT: f32 = 1e-4;

    fn abs(self) -> f32 {
        libm::fabsf(self)
    }
    fn sqrt(self) -> f32 {
        libm::sqrtf(self)
    }
    fn floor(self) -> f32 {
        libm::floorf(self)
    }
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline(always)]
    fn sincos_all<const K: usize>(x: [f32; K]) -> ([f32; K], [f32; K]) {
        crate::trig::sincos_f32(x)
    }
}

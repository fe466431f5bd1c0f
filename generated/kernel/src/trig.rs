//! The sines and cosines of a function's angles, all at once.
//!
//! Every generated function starts from the sine and cosine of each coordinate. `libm`'s
//! `sincos` reduces and evaluates one angle at a time behind branches, and four of them cost as
//! much as the rest of the knee's inverse dynamics. [`sincos`] takes the angles as one array and
//! runs the same algorithm on every lane without a branch — Cody–Waite reduction by π/2 and the
//! fdlibm kernel polynomials of FreeBSD's `k_sin.c` / `k_cos.c` (the ones `libm` uses) — so the
//! compiler turns the loop into vector code. The result agrees with `libm::sincos` within
//! 2 ulp (see the tests). Arrays holding an angle beyond ±2¹⁹·π/2 (≈ 8.2e5 rad), a NaN or an
//! infinity take `libm`'s scalar path instead, where the long reduction lives.
//!
//! Single precision keeps `libm::sincosf` per angle: an MCU's FPU has no vector lanes to fill.

// The constants are written with fdlibm's published digits, so that they can be checked
// against its sources; they round to the same doubles.
#![allow(clippy::excessive_precision)]

use crate::Real;
use core::f64::consts::FRAC_2_PI;

/// sin xᵢ and cos xᵢ of every angle, in order.
///
/// Always inlined, down to the lanes: the angles arrive in registers and the results leave in
/// them. Behind a call, the array goes through memory as scalars and comes back as one vector
/// load, which the CPU cannot forward from the scalar stores (a stall of about the length of
/// the whole evaluation).
#[inline(always)]
pub fn sincos<T: Real, const K: usize>(x: [T; K]) -> ([T; K], [T; K]) {
    T::sincos_all(x)
}

/// Angles this far from zero keep the Cody–Waite reduction exact: k = round(x·2/π) has at most
/// 20 bits, so k·P1 and k·P2 (33-bit constants) are exact products.
const REDUCTION_LIMIT: f64 = 8.23549e5;

/// π/2 in three parts: the first 33 bits, the next 33 bits, and the rest (fdlibm's `pio2_1`,
/// `pio2_2`, `pio2_2t`).
const P1: f64 = 1.57079632673412561417e+00;
const P2: f64 = 6.07710050630396597660e-11;
const P3: f64 = 2.02226624879595063154e-21;
/// 1.5·2⁵²: adding it rounds a value below 2⁵¹ in magnitude to the nearest integer (ties to
/// even), which then sits in the low bits of the sum's mantissa.
const ROUNDER: f64 = 6.755399441055744e15;

/// fdlibm `__kernel_sin` coefficients (|r| ≤ π/4, error < 2⁻⁵⁸).
const S1: f64 = -1.66666666666666324348e-01;
const S2: f64 = 8.33333333332248946124e-03;
const S3: f64 = -1.98412698298579493134e-04;
const S4: f64 = 2.75573137070700676789e-06;
const S5: f64 = -2.50507602534068634195e-08;
const S6: f64 = 1.58969099521155010221e-10;
/// fdlibm `__kernel_cos` coefficients (|r| ≤ π/4, error < 2⁻⁵⁸).
const C1: f64 = 4.16666666666666019037e-02;
const C2: f64 = -1.38888888888741095749e-03;
const C3: f64 = 2.48015872894767294178e-05;
const C4: f64 = -2.75573143513906633035e-07;
const C5: f64 = 2.08757232129817482790e-09;
const C6: f64 = -1.13596475577881948265e-11;

/// `sincos` of every lane; the caller has checked that every |xᵢ| < [`REDUCTION_LIMIT`].
#[inline(always)]
fn sincos_reduced<const K: usize>(x: [f64; K]) -> ([f64; K], [f64; K]) {
    let mut sin = [0.0; K];
    let mut cos = [0.0; K];
    for i in 0..K {
        let t = x[i] * FRAC_2_PI + ROUNDER;
        let k = t - ROUNDER;
        // The quadrant is k mod 4, read from the low mantissa bits of t (two's complement
        // arithmetic on the bits gives the right residue for negative k as well).
        let quadrant = t.to_bits();
        let r = (x[i] - k * P1) - k * P2 - k * P3;
        // The fdlibm polynomials in Estrin's form: the same coefficients, the powers of z
        // formed side by side, so the chain is about half as long as Horner's.
        let z = r * r;
        let z2 = z * z;
        let z4 = z2 * z2;
        let sp = (S1 + z * S2) + z2 * (S3 + z * S4) + z4 * (S5 + z * S6);
        let s = r + (r * z) * sp;
        let cp = (C1 + z * C2) + z2 * (C3 + z * C4) + z4 * (C5 + z * C6);
        let hz = 0.5 * z;
        let one_minus_hz = 1.0 - hz;
        let c = one_minus_hz + (((1.0 - one_minus_hz) - hz) + z2 * cp);
        // Quadrant q: sin x = (s, c, -s, -c)[q], cos x = (c, -s, -c, s)[q]: a select on the
        // low bit (a blend in vector code) and the sign flips as xor on the sign bit.
        let odd = quadrant & 1 != 0;
        let (sv, cv) = if odd { (c, s) } else { (s, c) };
        sin[i] = f64::from_bits(sv.to_bits() ^ ((quadrant & 2) << 62));
        cos[i] = f64::from_bits(cv.to_bits() ^ ((quadrant.wrapping_add(1) & 2) << 62));
    }
    (sin, cos)
}

#[inline(always)]
pub(crate) fn sincos_f64<const K: usize>(x: [f64; K]) -> ([f64; K], [f64; K]) {
    // `v < limit` is false for NaN: such an array takes the scalar path, which returns NaN.
    if x.iter().all(|v| libm::fabs(*v) < REDUCTION_LIMIT) {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        if K >= 2 {
            return avx2::sincos_reduced(x);
        }
        sincos_reduced(x)
    } else {
        sincos_scalar(x)
    }
}

/// [`sincos_reduced`] four lanes at a time in 256-bit registers, where the target has AVX2:
/// the same operations in the same order (no fused multiply-add), so the same bits. Left to
/// itself the compiler splits the lanes into 128-bit pairs that follow how the results are
/// used, which costs about twice the instructions.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::*;
    use core::arch::x86_64::*;

    #[inline(always)]
    pub(super) fn sincos_reduced<const K: usize>(x: [f64; K]) -> ([f64; K], [f64; K]) {
        let mut sin = [0.0; K];
        let mut cos = [0.0; K];
        let mut i = 0;
        while i < K {
            let n = (K - i).min(4);
            let lane = |j: usize| if j < n { x[i + j] } else { 0.0 };
            let (s, c) = four(lane(0), lane(1), lane(2), lane(3));
            sin[i..i + n].copy_from_slice(&s[..n]);
            cos[i..i + n].copy_from_slice(&c[..n]);
            i += 4;
        }
        (sin, cos)
    }

    /// Four lanes of [`super::sincos_reduced`]'s loop body. The lanes come in as scalars and
    /// the vector is built from them: the angles usually sit in registers, and a vector load
    /// of scalars just stored would wait for the stores.
    #[inline(always)]
    fn four(x0: f64, x1: f64, x2: f64, x3: f64) -> ([f64; 4], [f64; 4]) {
        // SAFETY: this module is compiled only for targets with AVX2 (the cfg above), which is
        // all these intrinsics need; the two stores write 4-lane arrays.
        unsafe {
            let x = _mm256_set_pd(x3, x2, x1, x0);
            let t = _mm256_add_pd(
                _mm256_mul_pd(x, _mm256_set1_pd(FRAC_2_PI)),
                _mm256_set1_pd(ROUNDER),
            );
            let k = _mm256_sub_pd(t, _mm256_set1_pd(ROUNDER));
            let r = _mm256_sub_pd(
                _mm256_sub_pd(
                    _mm256_sub_pd(x, _mm256_mul_pd(k, _mm256_set1_pd(P1))),
                    _mm256_mul_pd(k, _mm256_set1_pd(P2)),
                ),
                _mm256_mul_pd(k, _mm256_set1_pd(P3)),
            );
            let z = _mm256_mul_pd(r, r);
            let z2 = _mm256_mul_pd(z, z);
            let z4 = _mm256_mul_pd(z2, z2);
            // (a + z b) for the polynomials' pairs of coefficients.
            let pair = |a: f64, b: f64| {
                _mm256_add_pd(_mm256_set1_pd(a), _mm256_mul_pd(z, _mm256_set1_pd(b)))
            };
            let sp = _mm256_add_pd(
                _mm256_add_pd(pair(S1, S2), _mm256_mul_pd(z2, pair(S3, S4))),
                _mm256_mul_pd(z4, pair(S5, S6)),
            );
            let s = _mm256_add_pd(r, _mm256_mul_pd(_mm256_mul_pd(r, z), sp));
            let cp = _mm256_add_pd(
                _mm256_add_pd(pair(C1, C2), _mm256_mul_pd(z2, pair(C3, C4))),
                _mm256_mul_pd(z4, pair(C5, C6)),
            );
            let one = _mm256_set1_pd(1.0);
            let hz = _mm256_mul_pd(_mm256_set1_pd(0.5), z);
            let one_minus_hz = _mm256_sub_pd(one, hz);
            let c = _mm256_add_pd(
                one_minus_hz,
                _mm256_add_pd(
                    _mm256_sub_pd(_mm256_sub_pd(one, one_minus_hz), hz),
                    _mm256_mul_pd(z2, cp),
                ),
            );
            let quadrant = _mm256_castpd_si256(t);
            let bit0 = _mm256_set1_epi64x(1);
            let bit1 = _mm256_set1_epi64x(2);
            let odd =
                _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(quadrant, bit0), bit0));
            let sin_sign = _mm256_slli_epi64(_mm256_and_si256(quadrant, bit1), 62);
            let cos_sign =
                _mm256_slli_epi64(_mm256_and_si256(_mm256_add_epi64(quadrant, bit0), bit1), 62);
            let sin = _mm256_xor_pd(_mm256_blendv_pd(s, c, odd), _mm256_castsi256_pd(sin_sign));
            let cos = _mm256_xor_pd(_mm256_blendv_pd(c, s, odd), _mm256_castsi256_pd(cos_sign));
            let (mut sv, mut cv) = ([0.0; 4], [0.0; 4]);
            _mm256_storeu_pd(sv.as_mut_ptr(), sin);
            _mm256_storeu_pd(cv.as_mut_ptr(), cos);
            (sv, cv)
        }
    }
}

/// Far or non-finite angles: `libm`'s full reduction, one angle at a time.
#[cold]
#[inline(never)]
fn sincos_scalar<const K: usize>(x: [f64; K]) -> ([f64; K], [f64; K]) {
    let mut sin = [0.0; K];
    let mut cos = [0.0; K];
    for i in 0..K {
        (sin[i], cos[i]) = libm::sincos(x[i]);
    }
    (sin, cos)
}

#[inline(always)]
pub(crate) fn sincos_f32<const K: usize>(x: [f32; K]) -> ([f32; K], [f32; K]) {
    let mut sin = [0.0; K];
    let mut cos = [0.0; K];
    for i in 0..K {
        (sin[i], cos[i]) = libm::sincosf(x[i]);
    }
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place of `reference` (at least the spacing at 2⁻³⁰, so that
    /// results that should be zero are judged by absolute error).
    fn ulps(value: f64, reference: f64) -> f64 {
        let scale = libm::fabs(reference).max(libm::ldexp(1.0, -30));
        libm::fabs(value - reference) / (scale * f64::EPSILON)
    }

    fn check(angles: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        for chunk in angles.chunks(4) {
            let mut x = [0.0; 4];
            x[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = sincos(x);
            for i in 0..4 {
                let (rs, rc) = libm::sincos(x[i]);
                worst = worst.max(ulps(s[i], rs)).max(ulps(c[i], rc));
            }
        }
        worst
    }

    #[test]
    fn agrees_with_libm_within_two_ulp() {
        // A fixed-seed sweep over the joint range, far angles, and every quadrant boundary.
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut angles = std::vec::Vec::new();
        for _ in 0..20_000 {
            angles.push(-7.0 + 14.0 * next());
            angles.push((next() - 0.5) * 1.6e6);
            angles.push((next() - 0.5) * 1e-3);
        }
        for k in -2000..2000 {
            let b = k as f64 * core::f64::consts::FRAC_PI_2;
            angles.extend([
                b,
                f64::from_bits(b.to_bits() + 1),
                f64::from_bits(b.to_bits() - 1),
            ]);
            angles.push(k as f64 * core::f64::consts::FRAC_PI_4);
        }
        let worst = check(&angles);
        assert!(worst <= 2.0, "worst disagreement {worst} ulp");
    }

    /// The 256-bit path gives the portable path's bits (run with `-C target-cpu=native` on an
    /// AVX2 machine to exercise it; elsewhere both sides are the portable path).
    #[test]
    fn vector_path_is_bit_identical() {
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20_000 {
            let x: [f64; 7] =
                core::array::from_fn(|i| (next() - 0.5) * [8.0, 1e3, 1e-3, 16.0, 7.0, 2e5, 3.0][i]);
            let (s, c) = sincos(x);
            let (rs, rc) = sincos_reduced(x);
            for i in 0..7 {
                assert_eq!(
                    (s[i].to_bits(), c[i].to_bits()),
                    (rs[i].to_bits(), rc[i].to_bits()),
                    "{}",
                    x[i]
                );
            }
        }
    }

    #[test]
    fn signs_zeros_and_non_finite_angles() {
        let (s, c) = sincos([0.0, -0.0, f64::NAN, f64::INFINITY]);
        assert!(s[0] == 0.0 && s[0].is_sign_positive() && c[0] == 1.0);
        assert!(s[1] == 0.0 && s[1].is_sign_negative() && c[1] == 1.0);
        assert!(s[2].is_nan() && c[2].is_nan() && s[3].is_nan() && c[3].is_nan());
        // An array with one far angle still gives every lane its value.
        let (s, c) = sincos([0.5, 1e9]);
        assert_eq!((s[0], c[0]), libm::sincos(0.5));
        assert_eq!((s[1], c[1]), libm::sincos(1e9));
        let (s, c) = sincos::<f32, 2>([0.5, -2.0]);
        assert_eq!((s[1], c[1]), libm::sincosf(-2.0));
        assert!((s[0] - libm::sinf(0.5)).abs() < 1e-7 && (c[0] - libm::cosf(0.5)).abs() < 1e-7);
    }
}

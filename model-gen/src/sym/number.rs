//! Numeric constants of the engine: exact rationals where the mechanics produces them (½, 2, −1,
//! the coefficients of collected terms), IEEE doubles where exactness cannot be kept (a literal
//! that is not a short decimal, or a rational whose numerator or denominator would overflow).
//! Every operation is total: overflow degrades to a float instead of panicking.

use std::cmp::Ordering;
use std::fmt;

/// An exact rational `num / den` in lowest terms with `den > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Rational {
    num: i128,
    den: i128,
}

fn gcd(mut a: i128, mut b: i128) -> i128 {
    a = a.abs();
    b = b.abs();
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

// Named like the std::ops traits but total (never panic, degrade to a float): kept as inherent
// methods so that no call site needs a trait import and none can pick up a panicking operator.
#[allow(clippy::should_implement_trait)]
impl Rational {
    pub const ZERO: Rational = Rational { num: 0, den: 1 };
    pub const ONE: Rational = Rational { num: 1, den: 1 };

    /// `num / den` reduced; `None` when `den == 0` or the reduction overflows.
    pub fn new(num: i128, den: i128) -> Option<Rational> {
        if den == 0 || num == i128::MIN || den == i128::MIN {
            return None;
        }
        let g = gcd(num, den).max(1);
        let (mut n, mut d) = (num / g, den / g);
        if d < 0 {
            n = -n;
            d = -d;
        }
        Some(Rational { num: n, den: d })
    }

    pub fn integer(n: i64) -> Rational {
        Rational {
            num: n as i128,
            den: 1,
        }
    }

    pub fn numer(self) -> i128 {
        self.num
    }

    pub fn denom(self) -> i128 {
        self.den
    }

    pub fn to_f64(self) -> f64 {
        self.num as f64 / self.den as f64
    }

    pub fn is_integer(self) -> bool {
        self.den == 1
    }

    pub fn checked_add(self, o: Rational) -> Option<Rational> {
        let n = self
            .num
            .checked_mul(o.den)?
            .checked_add(o.num.checked_mul(self.den)?)?;
        Rational::new(n, self.den.checked_mul(o.den)?)
    }

    pub fn checked_mul(self, o: Rational) -> Option<Rational> {
        // Cross-reduce first so that products of reciprocals stay small.
        let g1 = gcd(self.num, o.den).max(1);
        let g2 = gcd(o.num, self.den).max(1);
        let n = (self.num / g1).checked_mul(o.num / g2)?;
        let d = (self.den / g2).checked_mul(o.den / g1)?;
        Rational::new(n, d)
    }

    pub fn checked_recip(self) -> Option<Rational> {
        Rational::new(self.den, self.num)
    }

    pub fn checked_pow(self, n: i32) -> Option<Rational> {
        let base = if n < 0 { self.checked_recip()? } else { self };
        let mut acc = Rational::ONE;
        for _ in 0..n.unsigned_abs() {
            acc = acc.checked_mul(base)?;
        }
        Some(acc)
    }

    pub fn neg(self) -> Rational {
        Rational {
            num: -self.num,
            den: self.den,
        }
    }

    /// The exact rational equal to `v` when `v` is a decimal with at most 9 digits after the
    /// point (how spec authors write lengths and masses), so that 0.6119 stays 6119/10000.
    pub fn from_f64_decimal(v: f64) -> Option<Rational> {
        if !v.is_finite() || v.abs() > 1e15 {
            return None;
        }
        let mut den: i128 = 1;
        for _ in 0..=9 {
            let scaled = v * den as f64;
            let rounded = scaled.round();
            if (rounded - scaled).abs() <= f64::EPSILON * scaled.abs().max(1.0) {
                let r = Rational::new(rounded as i128, den)?;
                // Only accept when it converts back to the very same double.
                if r.to_f64() == v {
                    return Some(r);
                }
            }
            den *= 10;
        }
        None
    }
}

impl fmt::Display for Rational {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.den == 1 {
            write!(f, "{}", self.num)
        } else {
            write!(f, "{}/{}", self.num, self.den)
        }
    }
}

/// A numeric constant: exact when possible.
#[derive(Debug, Clone, Copy)]
pub enum Number {
    Rational(Rational),
    Float(f64),
}

impl PartialEq for Number {
    fn eq(&self, other: &Number) -> bool {
        match (self, other) {
            (Number::Rational(a), Number::Rational(b)) => a == b,
            (Number::Float(a), Number::Float(b)) => a.to_bits() == b.to_bits(),
            _ => false,
        }
    }
}
impl Eq for Number {}

impl std::hash::Hash for Number {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        match self {
            Number::Rational(r) => {
                0u8.hash(state);
                r.hash(state);
            }
            Number::Float(v) => {
                1u8.hash(state);
                v.to_bits().hash(state);
            }
        }
    }
}

#[allow(clippy::should_implement_trait)]
impl Number {
    pub const ZERO: Number = Number::Rational(Rational::ZERO);
    pub const ONE: Number = Number::Rational(Rational::ONE);

    pub fn int(n: i64) -> Number {
        Number::Rational(Rational::integer(n))
    }

    /// A float literal, kept exact when it is a short decimal.
    pub fn from_f64(v: f64) -> Number {
        match Rational::from_f64_decimal(v) {
            Some(r) => Number::Rational(r),
            None => Number::Float(v),
        }
    }

    pub fn to_f64(self) -> f64 {
        match self {
            Number::Rational(r) => r.to_f64(),
            Number::Float(v) => v,
        }
    }

    pub fn is_zero(self) -> bool {
        match self {
            Number::Rational(r) => r == Rational::ZERO,
            Number::Float(v) => v == 0.0,
        }
    }

    pub fn is_one(self) -> bool {
        match self {
            Number::Rational(r) => r == Rational::ONE,
            Number::Float(v) => v == 1.0,
        }
    }

    pub fn is_negative(self) -> bool {
        self.to_f64() < 0.0
    }

    pub fn add(self, o: Number) -> Number {
        if let (Number::Rational(a), Number::Rational(b)) = (self, o)
            && let Some(r) = a.checked_add(b)
        {
            return Number::Rational(r);
        }
        Number::Float(self.to_f64() + o.to_f64())
    }

    pub fn mul(self, o: Number) -> Number {
        if let (Number::Rational(a), Number::Rational(b)) = (self, o)
            && let Some(r) = a.checked_mul(b)
        {
            return Number::Rational(r);
        }
        Number::Float(self.to_f64() * o.to_f64())
    }

    pub fn neg(self) -> Number {
        match self {
            Number::Rational(r) => Number::Rational(r.neg()),
            Number::Float(v) => Number::Float(-v),
        }
    }

    pub fn powi(self, n: i32) -> Number {
        if let Number::Rational(a) = self
            && let Some(r) = a.checked_pow(n)
        {
            return Number::Rational(r);
        }
        Number::Float(self.to_f64().powi(n))
    }

    /// Total order used for canonical sorting and for printing (numeric value, then kind).
    pub fn total_cmp(self, o: Number) -> Ordering {
        self.to_f64().total_cmp(&o.to_f64())
    }
}

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Number::Rational(r) => write!(f, "{r}"),
            Number::Float(v) => write!(f, "{v:?}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_stay_exact() {
        assert_eq!(
            Rational::from_f64_decimal(0.6119),
            Rational::new(6119, 10000)
        );
        assert_eq!(Rational::from_f64_decimal(0.5), Rational::new(1, 2));
        assert_eq!(Rational::from_f64_decimal(f64::NAN), None);
        assert!(matches!(Number::from_f64(1.0 / 3.0), Number::Float(_)));
    }

    #[test]
    fn overflow_degrades_to_float() {
        let big = Number::Rational(Rational::new(i128::MAX / 3, 7).unwrap());
        let p = big.mul(big);
        assert!(matches!(p, Number::Float(_)));
        assert!(p.to_f64().is_finite());
    }

    #[test]
    fn arithmetic_is_exact() {
        let half = Number::Rational(Rational::new(1, 2).unwrap());
        let third = Number::Rational(Rational::new(1, 3).unwrap());
        assert_eq!(
            half.add(third),
            Number::Rational(Rational::new(5, 6).unwrap())
        );
        assert_eq!(half.powi(-2), Number::int(4));
    }
}

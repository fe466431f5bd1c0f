//! Assembly and working modes. A loop's assembly mode is the sign of the determinant of its
//! passive constraint Jacobian block; an IK chain's working mode is the sign of its 2×2 Jacobian
//! determinant (for a 2R chain, the sign of the sine of its elbow angle). A closed-form dyad
//! picks one of its two circle intersections by a sign derived from the mode.

/// An assembly or working mode: the sign of a determinant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Branch {
    Positive,
    Negative,
}

impl Branch {
    /// +1 or −1.
    pub const fn sign(self) -> f64 {
        match self {
            Branch::Positive => 1.0,
            Branch::Negative => -1.0,
        }
    }

    /// Whether `value` lies strictly on this branch's side of zero (false for 0 and NaN).
    pub fn holds(self, value: f64) -> bool {
        value * self.sign() > 0.0
    }

    /// The branch `value` lies on; `None` for 0 and NaN.
    pub fn of(value: f64) -> Option<Branch> {
        if value > 0.0 {
            Some(Branch::Positive)
        } else if value < 0.0 {
            Some(Branch::Negative)
        } else {
            None
        }
    }

    /// The other branch.
    pub const fn flipped(self) -> Branch {
        match self {
            Branch::Positive => Branch::Negative,
            Branch::Negative => Branch::Positive,
        }
    }

    /// The side argument of [`crate::circle_intersection`] that yields this mode in a dyad
    /// whose positive mode is the `+h` intersection when `positive_is_plus` (the generator
    /// works that out per dyad from the determinant's sign).
    pub const fn dyad_side(self, positive_is_plus: bool) -> f64 {
        match (self, positive_is_plus) {
            (Branch::Positive, true) | (Branch::Negative, false) => 1.0,
            (Branch::Positive, false) | (Branch::Negative, true) => -1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signs_and_sides() {
        assert_eq!(Branch::Positive.sign(), 1.0);
        assert!(Branch::Negative.holds(-1e-300));
        assert!(!Branch::Positive.holds(0.0) && !Branch::Positive.holds(f64::NAN));
        assert_eq!(Branch::of(-2.0), Some(Branch::Negative));
        assert_eq!(Branch::of(0.0), None);
        assert_eq!(Branch::of(f64::NAN), None);
        assert_eq!(Branch::Negative.flipped(), Branch::Positive);
        assert_eq!(Branch::Positive.dyad_side(true), 1.0);
        assert_eq!(Branch::Positive.dyad_side(false), -1.0);
        assert_eq!(Branch::Negative.dyad_side(true), -1.0);
        assert_eq!(Branch::Negative.dyad_side(false), 1.0);
    }
}

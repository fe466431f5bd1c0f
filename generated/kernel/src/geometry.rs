//! The closed-form geometry of dyads: the third vertex of a triangle from two centres and two
//! radii (a 2R loop or IK chain), and angle wrapping into a joint's range.

use crate::{ModelError, Real, all_finite};

/// `angle` shifted by whole turns into (centre − π, centre + π]. Generated IK and loop solves
/// wrap each angle near the midpoint of its joint's limits.
pub fn wrap_angle<T: Real>(angle: T, centre: T) -> T {
    let turn = T::TWO * T::PI;
    let k = ((centre + T::PI - angle) / turn).floor();
    angle + k * turn
}

/// The third vertex X of a triangle with vertices C1, C2 and sides |X − C1| = r1,
/// |X − C2| = r2, on the side `side` (+1: X = C1 + (a D + h R90 D)/d with h > 0, where
/// D = C2 − C1, d = |D|, a = (r1² − r2² + d²)/(2d), h² = r1² − a²). Coincident centres are
/// [`ModelError::Singular`] (measure d²); h² < 0 is [`ModelError::Unreachable`] (measure h²).
pub fn circle_intersection<T: Real>(
    c1: [T; 2],
    c2: [T; 2],
    r1_sq: T,
    r2_sq: T,
    side: T,
) -> Result<[T; 2], ModelError> {
    let dx = c2[0] - c1[0];
    let dy = c2[1] - c1[1];
    let d_sq = dx * dx + dy * dy;
    if !all_finite(&[c1[0], c1[1], dx, dy, r1_sq, r2_sq, side]) {
        return Err(ModelError::NonFinite);
    }
    if !(d_sq > T::COINCIDENT_SQ) {
        return Err(ModelError::Singular {
            measure: d_sq.to_f64(),
        });
    }
    let d = d_sq.sqrt();
    let a = (r1_sq - r2_sq + d_sq) / (T::TWO * d);
    let h_sq = r1_sq - a * a;
    if !(h_sq >= T::ZERO) {
        return Err(ModelError::Unreachable {
            measure: h_sq.to_f64(),
        });
    }
    let h = side * h_sq.sqrt();
    Ok([c1[0] + (a * dx - h * dy) / d, c1[1] + (a * dy + h * dx) / d])
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wraps_into_the_half_open_turn_around_the_centre() {
        assert!((wrap_angle(2.5 * PI, 0.0) - 0.5 * PI).abs() < 1e-12);
        assert!((wrap_angle(-0.1, 3.1) - (2.0 * PI - 0.1)).abs() < 1e-12);
        // The boundary belongs to the upper end: exactly centre + π stays, centre − π moves up.
        assert_eq!(wrap_angle(PI, 0.0), PI);
        assert!((wrap_angle(-PI, 0.0) - PI).abs() < 1e-15);
        for k in -5..=5 {
            let a = 0.3 + k as f64 * 2.0 * PI;
            assert!((wrap_angle(a, 1.0) - 0.3).abs() < 1e-12);
        }
    }

    #[test]
    fn single_precision_has_the_same_geometry() {
        let up = circle_intersection([0.0f32, 0.0], [5.0, 0.0], 9.0, 16.0, 1.0).unwrap();
        assert!((up[0] - 1.8).abs() < 1e-6 && (up[1] - 2.4).abs() < 1e-6);
        assert!(
            (wrap_angle(2.5f32 * core::f32::consts::PI, 0.0) - 0.5 * core::f32::consts::PI).abs()
                < 1e-5
        );
        assert!(matches!(
            circle_intersection([0.0f32, 0.0], [1e-7, 0.0], 1.0, 1.0, 1.0),
            Err(ModelError::Singular { .. })
        ));
    }

    #[test]
    fn intersects_both_sides_and_refuses_the_impossible() {
        // A 3-4-5 triangle: C1 = 0, C2 = (5, 0), r1 = 3, r2 = 4.
        let up = circle_intersection([0.0, 0.0], [5.0, 0.0], 9.0, 16.0, 1.0).unwrap();
        let down = circle_intersection([0.0, 0.0], [5.0, 0.0], 9.0, 16.0, -1.0).unwrap();
        assert!((up[0] - 1.8).abs() < 1e-14 && (up[1] - 2.4).abs() < 1e-14);
        assert!((down[0] - 1.8).abs() < 1e-14 && (down[1] + 2.4).abs() < 1e-14);
        match circle_intersection([0.0, 0.0], [5.0, 0.0], 1.0, 1.0, 1.0) {
            Err(ModelError::Unreachable { measure }) => assert!(measure < 0.0),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            circle_intersection([1.0, 1.0], [1.0, 1.0], 1.0, 1.0, 1.0),
            Err(ModelError::Singular { .. })
        ));
        assert_eq!(
            circle_intersection([0.0, f64::NAN], [5.0, 0.0], 9.0, 16.0, 1.0),
            Err(ModelError::NonFinite)
        );
        // Tangent circles: one point, h = 0.
        let t = circle_intersection([0.0, 0.0], [2.0, 0.0], 1.0, 1.0, 1.0).unwrap();
        assert!((t[0] - 1.0).abs() < 1e-15 && t[1].abs() < 1e-15);
    }
}

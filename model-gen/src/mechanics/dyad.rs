//! 2R dyads in the plane: the closed-form solve behind the forward kinematics of loops (passive
//! coordinates from actuated ones) and the inverse kinematics of task points. Both reduce to a
//! triangle with two known vertices (centres C1, C2) and known side lengths r1, r2 to the third
//! vertex X, found by circle intersection:
//!
//! D = C2 − C1, d = |D|, a = (r1² − r2² + d²) / 2d, h = ±√(r1² − a²), X = C1 + (a D + h R90 D) / d.
//!
//! The sign of h is the branch. With Φ written as p_a − p_b, the branch h > 0 makes the
//! determinant of the loop's 2×2 passive Jacobian negative, for both shapes below (derivation in
//! the module of each shape); a spec's `assembly_mode = "negative"` therefore selects h > 0.
//! Each unknown angle is then `atan2(X − J) − atan2(X₀ − J)`, X₀ being where the same point is
//! when that joint's coordinate is zero: the difference of two directions, exact for any frame
//! offsets.

use crate::sym::{Arena, ExprId, SymbolId, SymbolKind};

use super::kinematics::V3;

/// Which triangle a dyad solves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DyadShape {
    /// One unknown revolute on each side of the cut; X is the pinned point (the five-bar's foot).
    /// det ∂Φ/∂(u_a, u_b) = −(X − C1) × (X − C2).
    Split,
    /// Two unknown revolutes in series on one side, the other side known; X is the middle joint
    /// (the patient's knee). det ∂Φ/∂(u1, u2) = (C2 − C1) × (C2 − X).
    Serial,
}

/// A dyad ready to emit: expressions over known coordinates, parameters, and (for the angles)
/// the symbols of X and of unknowns solved earlier in the same dyad.
#[derive(Debug, Clone)]
pub struct Dyad {
    pub shape: DyadShape,
    /// Coordinate indices of the two unknowns, in the order the angles are computed.
    pub unknowns: [usize; 2],
    pub centre1: [ExprId; 2],
    pub centre2: [ExprId; 2],
    pub radius1_sq: ExprId,
    pub radius2_sq: ExprId,
    /// Symbols bound to X's coordinates once solved.
    pub x_symbols: [SymbolId; 2],
    /// Raw angle of each unknown (before wrapping), over known symbols and X.
    pub angles: [ExprId; 2],
    /// True when, with the unknowns in model coordinate order, h > 0 gives det > 0 (the two
    /// unknowns' model order is the reverse of `unknowns` for a split dyad, and so on).
    pub positive_is_plus: bool,
}

impl Dyad {
    /// What a solve evaluates before the circle intersection: both centres' x and y, then both
    /// squared radii.
    pub fn inputs(&self) -> [ExprId; 6] {
        [
            self.centre1[0],
            self.centre1[1],
            self.centre2[0],
            self.centre2[1],
            self.radius1_sq,
            self.radius2_sq,
        ]
    }
}

/// The planar direction angle of a vector.
pub fn direction(arena: &mut Arena, v: [ExprId; 2]) -> ExprId {
    arena.atan2(v[1], v[0])
}

pub fn diff2(arena: &mut Arena, a: &V3, b: &V3) -> [ExprId; 2] {
    let x = arena.sub(a[0], b[0]);
    let y = arena.sub(a[1], b[1]);
    [arena.expand(x), arena.expand(y)]
}

pub fn norm_sq(arena: &mut Arena, v: [ExprId; 2]) -> ExprId {
    let x2 = arena.pow(v[0], 2);
    let y2 = arena.pow(v[1], 2);
    let s = arena.add2(x2, y2);
    arena.expand(s)
}

/// Declares the two symbols a dyad's X is bound to.
pub fn x_symbols(arena: &mut Arena, tag: &str) -> [SymbolId; 2] {
    [
        arena.fresh_symbol(&format!("{tag}_x"), SymbolKind::Other),
        arena.fresh_symbol(&format!("{tag}_y"), SymbolKind::Other),
    ]
}

//! Joint limits of the device + leg model, as the spec (`knee_5bar_leg.toml`) gives them: the
//! range both routines use for every patient at their best x plus about 10° (the geometry
//! analysis), the relative limits of Q3 and Q4 excluding 0 and ±180° so that a mechanical stop
//! also keeps each chain in its working mode. The generated code does not export limits; a
//! test checks these against the spec.

/// [lo, hi] per coordinate Q1 Q2 Q3 Q4 ρ1 ρ2, rad.
pub const JOINT_LIMITS: [(f64, f64); 6] = [
    (-0.2617993877991494, 1.3089969389957472),
    (-2.181661564992912, 0.6108652381980153),
    (-2.356194490192345, -0.5235987755982988),
    (0.17453292519943295, 2.8797932657906435),
    (1.0, 3.4),
    (-0.2, 2.5),
];

/// Whether the device coordinates Q1..Q4 of `q` lie within their limits.
pub fn device_within_limits(q: &[f64]) -> bool {
    q.iter()
        .take(4)
        .zip(JOINT_LIMITS)
        .all(|(v, (lo, hi))| (lo..=hi).contains(v))
}

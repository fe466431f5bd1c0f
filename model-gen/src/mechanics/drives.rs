//! Drives in the dynamics (`model_spec::Drive`): the inertia each drive adds to its
//! coordinate's diagonal of M (the reflected rotor inertia G²·J_rotor plus the armature, as
//! Pinocchio's `armature`; behind a series spring only the armature), and the joint friction
//! τ_f = viscous·q̇ + coulomb·σ(q̇) with the smooth sign σ(v) = v / √(v² + v_s²), which enters
//! the generalized forces beside C q̇ + G. Both are per coordinate and in model order.

use super::symbols::{CoordinateSymbols, translate};
use crate::sym::{Arena, ExprId};
use model_spec::Linkage;

/// Each coordinate's drive inertia (zero without a drive).
pub fn inertia(arena: &mut Arena, linkage: &Linkage, coords: &[CoordinateSymbols]) -> Vec<ExprId> {
    coords
        .iter()
        .map(|c| match &linkage.joints[c.joint].drive {
            Some(d) => {
                let e = translate(arena, &d.reflected_inertia());
                arena.expand(e)
            }
            None => arena.zero(),
        })
        .collect()
}

/// Each coordinate's friction at the velocities `qd` (model order; zero without a drive).
pub fn friction(
    arena: &mut Arena,
    linkage: &Linkage,
    coords: &[CoordinateSymbols],
    qd: &[ExprId],
) -> Vec<ExprId> {
    coords
        .iter()
        .zip(qd)
        .map(|(c, v)| {
            let Some(d) = &linkage.joints[c.joint].drive else {
                return arena.zero();
            };
            let viscous = translate(arena, &d.viscous);
            let coulomb = translate(arena, &d.coulomb);
            let mut terms = vec![arena.mul2(viscous, *v)];
            if !arena.is_zero(coulomb) {
                // σ(v) = v / √(v² + v_s²): smooth, odd, |σ| < 1; v_s > 0 by validation, so
                // the root never vanishes.
                let vs = translate(arena, &d.coulomb_velocity);
                let v2 = arena.pow(*v, 2);
                let vs2 = arena.pow(vs, 2);
                let r = arena.add2(v2, vs2);
                let root = arena.sqrt(r);
                let sign = arena.div(*v, root);
                terms.push(arena.mul2(coulomb, sign));
            }
            arena.add(&terms)
        })
        .collect()
}

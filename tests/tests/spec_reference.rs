//! The numeric reference's own checks (see `numeric_reference.rs`) on every shipped spec,
//! loaded through `model_spec::load`: Lagrangian identities, independent routes to the same
//! quantity, finite differences on the constraint manifold, and energy conservation and
//! power balance of RK4 simulations; plus a consistency check of each spec's default assembly
//! modes against its joint limits.

mod common;

use common::checks::{BOUNDS, LOWER, Motion, check_properties, energy_run};
use crosscheck::{Acceptance, NumericModel, SplitMix64};
use std::collections::BTreeMap;

/// Specs whose default assembly mode has no configuration within the passive joint limits
/// (a spec error, reported to the spec's owner). Their states are drawn in the default mode
/// with the passive limits ignored. `default_assembly_modes_fit_the_limits` checks this list
/// both ways, so it cannot go stale when a spec is fixed.
const ASSEMBLY_OUTSIDE_LIMITS: &[&str] = &[];

fn load(name: &str) -> NumericModel {
    let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
    let linkage = model_spec::load(&path).unwrap_or_else(|e| panic!("{}", e.render()));
    NumericModel::new(&linkage, &BTreeMap::new()).unwrap()
}

fn acceptance(name: &str) -> Acceptance {
    Acceptance {
        passive_limits: !ASSEMBLY_OUTSIDE_LIMITS.contains(&name),
        ..Acceptance::default()
    }
}

macro_rules! spec_tests {
    ($($spec:ident: $seed:expr, $motion:ident;)*) => {
        mod properties {
            $(#[test] fn $spec() {
                let name = stringify!($spec);
                let m = super::load(name);
                super::check_properties(&m, $seed, 12, super::acceptance(name))
                    .assert_within(name, super::BOUNDS, super::LOWER);
            })*
        }
        mod energy {
            $(#[test] fn $spec() {
                let name = stringify!($spec);
                let m = super::load(name);
                super::energy_run(&m, $seed + 100, super::Motion::$motion, super::acceptance(name));
            })*
        }
        const COVERED: &[&str] = &[$(stringify!($spec)),*];
    };
}

// Held: the leg's weight pulls the device onto a singularity, so it has no usable rest.
spec_tests! {
    knee_5bar: 1, FreeFromRest;
    knee_5bar_leg: 2, Held;
    double_pendulum: 3, FreeFromRest;
    four_bar: 4, FreeFromRest;
    slider_crank: 5, FreeFromRest;
    serial_chain_7: 6, FreeFromRest;
    spatial_arm: 7, FreeFromRest;
    ur5: 8, FreeFromRest;
}

#[test]
fn every_shipped_spec_is_covered() {
    let shipped = model_spec::shipped_specs();
    assert!(!shipped.is_empty(), "no shipped specs found");
    for path in shipped {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_string();
        assert!(
            COVERED.contains(&stem.as_str()),
            "shipped spec {stem} has no numeric-reference test"
        );
    }
}

/// Closes each spec from many random starts and sorts the closed configurations that lie
/// within every joint limit by the signs of their loop determinants: the default assembly
/// mode must be among them, unless the spec is listed in `ASSEMBLY_OUTSIDE_LIMITS` (then it
/// must not be, while other modes are).
#[test]
fn default_assembly_modes_fit_the_limits() {
    for name in COVERED {
        let m = load(name);
        if m.nc() == 0 {
            continue;
        }
        let mut rng = SplitMix64::new(17);
        let (mut default_mode, mut other_modes) = (0usize, 0usize);
        for _ in 0..400 {
            let guess: Vec<f64> = (0..m.n())
                .map(|k| {
                    let (lo, hi) = m.sampling_range(k);
                    rng.range(lo, hi)
                })
                .collect();
            let Ok(mut q) = m.passive_coordinates(&guess[..m.na()], &guess) else {
                continue;
            };
            m.wrap_passive_angles(&mut q);
            if !m.within_limits(q.as_slice()) || m.transmission(q.as_slice()).unwrap() < 1e-3 {
                continue;
            }
            if m.in_default_assembly(q.as_slice()).unwrap() {
                default_mode += 1;
            } else {
                other_modes += 1;
            }
        }
        eprintln!(
            "{name}: closed within limits: {default_mode} in the default assembly mode, {other_modes} in others"
        );
        if ASSEMBLY_OUTSIDE_LIMITS.contains(name) {
            assert!(
                default_mode == 0 && other_modes > 0,
                "{name} is listed as inconsistent but {default_mode} configurations in its default mode fit the limits: remove it from ASSEMBLY_OUTSIDE_LIMITS"
            );
        } else {
            assert!(
                default_mode > 0,
                "{name}: no configuration in the default assembly mode fits the joint limits"
            );
        }
    }
}

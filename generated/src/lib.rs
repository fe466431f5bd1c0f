//! Generated kinematics and dynamics of the shipped specs: one module per spec, `#![no_std]`,
//! math through `libm`, no allocation, no panicking path. `build.rs` runs the generator on
//! `model-spec/specs/*.toml`; golden copies under `golden/` keep the code reviewable in diffs
//! (`cargo test -p generated` fails when they are stale and says how to refresh them). The API
//! of every module is described in `docs/generated-api.md`.
#![no_std]
// Generated code is judged by its tests and op counts, not by style lints: loops index fixed-size
// arrays by design, `!(x > y)` is deliberate (it is true for NaN), and empty `0..NC` ranges are
// what a spec without closures produces.

/// The paper's five-bar device alone (Table 3, L5 chosen by analysis).
#[allow(clippy::all)]
pub mod knee_5bar {
    include!(concat!(env!("OUT_DIR"), "/knee_5bar.rs"));
}

/// The five-bar device with the patient's leg as a second loop (hip, thigh, shank, heel).
#[allow(clippy::all)]
pub mod knee_5bar_leg {
    include!(concat!(env!("OUT_DIR"), "/knee_5bar_leg.rs"));
}

/// A planar double pendulum (two actuated revolutes).
#[allow(clippy::all)]
pub mod double_pendulum {
    include!(concat!(env!("OUT_DIR"), "/double_pendulum.rs"));
}

/// A Grashof crank-rocker four-bar linkage.
#[allow(clippy::all)]
pub mod four_bar {
    include!(concat!(env!("OUT_DIR"), "/four_bar.rs"));
}

/// A slider-crank (a prismatic joint; its loop is solved by Newton).
#[allow(clippy::all)]
pub mod slider_crank {
    include!(concat!(env!("OUT_DIR"), "/slider_crank.rs"));
}

/// A 7-link planar serial chain.
#[allow(clippy::all)]
pub mod serial_chain_7 {
    include!(concat!(env!("OUT_DIR"), "/serial_chain_7.rs"));
}

/// A 3-DoF spatial arm with non-parallel axes.
#[allow(clippy::all)]
pub mod spatial_arm {
    include!(concat!(env!("OUT_DIR"), "/spatial_arm.rs"));
}

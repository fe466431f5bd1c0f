//! Generated kinematics and dynamics of the shipped specs: one module per spec, `#![no_std]`,
//! math through `libm`, no allocation, no panicking path. `build.rs` runs the generator on every
//! `model-spec/specs/*.toml` and declares a module named after each file (documented with the
//! spec's description); [`SPECS`] lists them. Golden copies under `golden/` keep the code
//! reviewable in diffs (`cargo test -p generated` fails when they are stale and says how to
//! refresh them). The API of every module is described in `docs/generated-api.md`.
#![no_std]
// Generated code is judged by its tests and op counts, not by style lints: loops index fixed-size
// arrays by design, `!(x > y)` is deliberate (it is true for NaN), and empty `0..NC` ranges are
// what a spec without closures produces.

include!(concat!(env!("OUT_DIR"), "/modules.rs"));

//! `model-gen`: from a validated linkage to correct, fast, auditable code. The symbolic engine
//! ([`sym`]) derives the mechanics; emitters write allocation-free Rust and readable equations.
//!
//! Without default features the library is what a build script needs: engine, mechanics,
//! emission, and the numeric evaluation (`eval`) that the base-parameter step (`identify`) runs
//! at generation time. The `cli` feature, on by default, adds the `model-gen` binary and the
//! modules behind it: `eval`'s JSON and tables, audit reports (`report`), export (`export`) and
//! URDF import (`import`).

#[cfg(feature = "cli")]
pub mod bench;
pub mod emit;
pub mod eval;
#[cfg(feature = "cli")]
pub mod export;
pub mod identify;
#[cfg(feature = "cli")]
pub mod import;
pub mod mechanics;
#[cfg(feature = "cli")]
pub mod refresh;
#[cfg(feature = "cli")]
pub mod report;
pub mod sym;
pub mod warnings;

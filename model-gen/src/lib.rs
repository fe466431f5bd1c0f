//! `model-gen`: from a validated linkage to correct, fast, auditable code. The symbolic engine
//! ([`sym`]) derives the mechanics; emitters write allocation-free Rust and readable equations.

pub mod emit;
pub mod eval;
pub mod export;
pub mod mechanics;
pub mod report;
pub mod sym;

//! Emitters: Rust modules for the `generated` crate (and `model-gen generate`).

mod prelude;
pub mod rust;

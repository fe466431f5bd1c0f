//! Emitters: Rust modules for the `generated` crate (and `model-gen generate`). The pipeline of
//! one module: [`lower`] the model's expressions (fold fixed parameters, name each sine and
//! cosine), take every identifier from the module's [`namespace`], write expressions as
//! [`tokens`], and assemble, check and print the items in [`rust`].

pub mod fused;
pub mod lower;
pub mod namespace;
pub mod rust;
pub mod tokens;

//! `model-spec`: the declarative linkage spec. A TOML file describing links (bodies), joints,
//! masses, inertias, loop closures and parameters is parsed, validated all at once, and turned
//! into a [`Linkage`]; every problem found is reported with its `file:line:col` and a
//! rustc-style snippet.

pub mod expr;
pub mod linkage;

pub use expr::{Expr, Func};
pub use linkage::*;

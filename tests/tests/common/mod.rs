//! Shared test support: hand-built linkages and the property checks run on every model.

#![allow(dead_code)]

pub mod checks;
pub mod fixtures;

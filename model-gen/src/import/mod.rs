//! Import: other tools' robot descriptions as specs. [`urdf`] reads a URDF into a linkage,
//! which `model-gen import` writes as a spec (`model_spec::to_toml`) after checking it parses
//! and validates like any hand-written one.

pub mod urdf;

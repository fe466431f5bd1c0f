//! The symbolic expression engine.

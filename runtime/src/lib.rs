//! The knee-rehab runtime: links the generated model to drivers, control and safety.

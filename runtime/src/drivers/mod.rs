//! Drivers (being written)

//! Generated kinematics and dynamics of the shipped specs, `#![no_std]`, math through `libm`.
#![no_std]

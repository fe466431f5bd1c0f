//! What the control loop is connected to: two torque-controlled actuators (motor encoder in,
//! torque out), the two spring deflection encoders of the SEAs, and the IMU link-angle sensors
//! of L3 and L4, all through the driver traits, so the loop is the same code on the simulator
//! and on the EPOS4/BNO055 hardware.

use crate::drivers::hal::{Actuator, LinkAngleSensor};
use crate::model::NA;

/// The device's I/O as the controller sees it.
pub struct DeviceIo<A, D, I>
where
    A: Actuator,
    D: LinkAngleSensor,
    I: LinkAngleSensor,
{
    /// Q1's and Q2's drives.
    pub actuators: [A; NA],
    /// Spring deflection θ − q of each SEA.
    pub deflection: [D; NA],
    /// Q3 (L3 relative to L1) and Q4 (L4 relative to L2).
    pub imus: [I; NA],
}

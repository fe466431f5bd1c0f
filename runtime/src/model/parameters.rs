//! The leg model's runtime parameters (the generated `Params` of `knee_5bar_leg`, spec names):
//! where the patient lies (x, hip_y) and their leg segments.

use serde::Serialize;

use crate::patient::Patient;

/// The table height in the device frame: the hip (and the heel on the table) lies 0.45 m below
/// the actuator axes (tests/tests/device_geometry.rs chose it with L5 = 0.40 m).
pub const HIP_Y_M: f64 = -0.45;

/// Runtime parameters of `knee_5bar_leg`, in the spec's order and names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LegParameters {
    /// Patient placement: the hip is at (x + thigh_length + shank_length, hip_y).
    pub x: f64,
    pub hip_y: f64,
    pub thigh_length: f64,
    pub shank_length: f64,
    pub thigh_mass: f64,
    pub shank_mass: f64,
    pub thigh_com: f64,
    pub shank_com: f64,
    pub thigh_inertia: f64,
    pub shank_inertia: f64,
}

impl LegParameters {
    /// The patient's leg placed at `x` on the table at `hip_y`.
    pub fn for_patient(patient: &Patient, x: f64, hip_y: f64) -> Self {
        let [t, s] = [patient.thigh, patient.shank];
        Self {
            x,
            hip_y,
            thigh_length: t.length,
            shank_length: s.length,
            thigh_mass: t.mass,
            shank_mass: s.mass,
            thigh_com: t.com,
            shank_com: s.com,
            thigh_inertia: t.inertia,
            shank_inertia: s.inertia,
        }
    }

    /// The same leg placed at another x.
    pub fn at_x(&self, x: f64) -> Self {
        Self { x, ..*self }
    }

    /// The hip joint in the device frame.
    pub fn hip(&self) -> [f64; 2] {
        [self.x + self.thigh_length + self.shank_length, self.hip_y]
    }

    /// (name, value) in the spec's order.
    pub fn named(&self) -> [(&'static str, f64); 10] {
        [
            ("x", self.x),
            ("hip_y", self.hip_y),
            ("thigh_length", self.thigh_length),
            ("shank_length", self.shank_length),
            ("thigh_mass", self.thigh_mass),
            ("shank_mass", self.shank_mass),
            ("thigh_com", self.thigh_com),
            ("shank_com", self.shank_com),
            ("thigh_inertia", self.thigh_inertia),
            ("shank_inertia", self.shank_inertia),
        ]
    }
}

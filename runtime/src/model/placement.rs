//! Where the patient lies in the device + leg model: the runtime parameters of
//! `knee_5bar_leg` (its generated `Params`, spec names) for a patient's leg placed at x on the
//! table at `hip_y`.

use generated::knee_5bar_leg as leg;

use crate::patient::Patient;

/// The table height in the device frame: the hip (and the heel on the table) lies 0.45 m below
/// the actuator axes (tests/tests/device_geometry.rs chose it with L5 = 0.40 m).
pub const HIP_Y_M: f64 = -0.45;

/// The patient placement on the leg model's runtime parameters.
pub trait LegPlacement: Sized {
    /// The patient's leg placed at `x` on the table at `hip_y`.
    fn for_patient(patient: &Patient, x: f64, hip_y: f64) -> Self;
    /// The same leg placed at another x.
    fn at_x(&self, x: f64) -> Self;
    /// The hip joint in the device frame: (x + thigh_length + shank_length, hip_y), the spec's
    /// `hip_x`.
    fn hip(&self) -> [f64; 2];
    /// The runtime parameters as (spec name, value), in the spec's order.
    fn named(&self) -> [(&'static str, f64); 10];
}

impl LegPlacement for leg::Params {
    fn for_patient(patient: &Patient, x: f64, hip_y: f64) -> Self {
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

    fn at_x(&self, x: f64) -> Self {
        Self { x, ..*self }
    }

    fn hip(&self) -> [f64; 2] {
        [self.x + self.thigh_length + self.shank_length, self.hip_y]
    }

    fn named(&self) -> [(&'static str, f64); 10] {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `named` lists exactly the spec's runtime parameters, in its order, each with the value
    /// the generated module gives it; `hip` is the spec's derived `hip_x`.
    #[test]
    fn named_are_the_specs_runtime_parameters_and_hip_is_its_hip_x() {
        let linkage =
            model_spec::load(&model_spec::shipped_specs_dir().join("knee_5bar_leg.toml")).unwrap();
        let runtime: Vec<&str> = linkage
            .parameters
            .iter()
            .filter(|p| matches!(p.kind, model_spec::ParamKind::Runtime { .. }))
            .map(|p| p.name.as_str())
            .collect();
        let p = leg::Params::default().at_x(0.61);
        let named = p.named();
        assert_eq!(named.map(|(n, _)| n).as_slice(), runtime.as_slice());
        let values = p.values();
        let value = |name: &str| {
            let i = leg::PARAMETERS.iter().position(|n| *n == name).unwrap();
            values[i]
        };
        for (name, v) in named {
            assert_eq!(value(name), v, "{name}");
        }
        assert!((p.hip()[0] - value("hip_x")).abs() < 1e-15);
        assert_eq!(p.hip()[1], value("hip_y"));
    }
}

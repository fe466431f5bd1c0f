//! [`Mechanism`] over the generated modules: `generated::knee_5bar_leg` (device + leg, the
//! model the controller and the simulator run) and `generated::knee_5bar` (the device alone, for
//! the heel-force estimate from measured torques and for `knee-rehab model --device-only`).
//! Thin: each call forwards to the generated function of the same name, in the assembly and
//! working modes of [`super::LEG_ASSEMBLY_MODES`] and [`super::DEVICE_ASSEMBLY_MODES`].

use generated::{knee_5bar as dev, knee_5bar_leg as leg};

use super::{
    Branch, DEVICE_ASSEMBLY_MODES, DEVICE_N, LEG_ASSEMBLY_MODES, LEG_N, LegModel, LegParameters,
    Mechanism, ModelError, NA, ReducedDynamics,
};

/// The generated device + leg model for one patient placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneratedLeg {
    params: leg::Params,
    leg: LegParameters,
}

/// The generated device model (no runtime parameters).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GeneratedDevice {
    params: dev::Params,
}

impl GeneratedLeg {
    /// Checks the parameters against the spec's ranges.
    pub fn new(leg: LegParameters) -> Result<Self, ModelError> {
        let params = leg::Params {
            x: leg.x,
            hip_y: leg.hip_y,
            thigh_length: leg.thigh_length,
            shank_length: leg.shank_length,
            thigh_mass: leg.thigh_mass,
            shank_mass: leg.shank_mass,
            thigh_com: leg.thigh_com,
            shank_com: leg.shank_com,
            thigh_inertia: leg.thigh_inertia,
            shank_inertia: leg.shank_inertia,
        };
        params.check().map_err(leg_error)?;
        Ok(Self { params, leg })
    }

    /// The generated `Params`.
    pub fn params(&self) -> &leg::Params {
        &self.params
    }
}

impl GeneratedDevice {
    pub fn new() -> Self {
        Self::default()
    }
}

fn leg_error(e: leg::ModelError) -> ModelError {
    match e {
        leg::ModelError::Unreachable { measure } => ModelError::Unreachable { measure },
        leg::ModelError::Singular { measure } => ModelError::Singular { measure },
        leg::ModelError::NotConverged { residual } => ModelError::NotConverged { residual },
        leg::ModelError::NonFinite => ModelError::NonFinite,
        // Only Newton-solved loops report it; the knee loops are closed-form dyads.
        leg::ModelError::WrongAssembly { measure } => ModelError::AssemblyFlipped {
            loop_index: 0,
            determinant: measure,
        },
        leg::ModelError::ParameterOutOfRange { index, value } => ModelError::ParameterOutOfRange {
            name: leg::PARAMETERS
                .get(index)
                .map_or_else(|| format!("#{index}"), |n| (*n).to_string()),
            value,
        },
    }
}

fn device_error(e: dev::ModelError) -> ModelError {
    match e {
        dev::ModelError::Unreachable { measure } => ModelError::Unreachable { measure },
        dev::ModelError::Singular { measure } => ModelError::Singular { measure },
        dev::ModelError::NotConverged { residual } => ModelError::NotConverged { residual },
        dev::ModelError::NonFinite => ModelError::NonFinite,
        // Only Newton-solved loops report it; the knee loops are closed-form dyads.
        dev::ModelError::WrongAssembly { measure } => ModelError::AssemblyFlipped {
            loop_index: 0,
            determinant: measure,
        },
        dev::ModelError::ParameterOutOfRange { index, value } => ModelError::ParameterOutOfRange {
            name: dev::PARAMETERS
                .get(index)
                .map_or_else(|| format!("#{index}"), |n| (*n).to_string()),
            value,
        },
    }
}

fn leg_branch(b: Branch) -> leg::Branch {
    match b {
        Branch::Positive => leg::Branch::Positive,
        Branch::Negative => leg::Branch::Negative,
    }
}

fn device_branch(b: Branch) -> dev::Branch {
    match b {
        Branch::Positive => dev::Branch::Positive,
        Branch::Negative => dev::Branch::Negative,
    }
}

fn reduced(mass: [[f64; NA]; NA], bias: [f64; NA], gravity: [f64; NA]) -> ReducedDynamics {
    ReducedDynamics {
        mass,
        bias,
        gravity,
    }
}

/// One `impl Mechanism` per generated module; the bodies only differ in the module path, the
/// error and branch conversions and the loop modes, so a macro writes both.
macro_rules! generated_mechanism {
    ($ty:ty, $m:ident, $n:expr, $nc:expr, $k:expr, $nl:expr, $err:ident, $branch:ident, $modes:expr) => {
        impl Mechanism<$n, $nc, $k, $nl> for $ty {
            fn name(&self) -> &'static str {
                $m::NAME
            }

            fn coordinates(&self) -> [&'static str; $n] {
                $m::COORDINATES
            }

            fn parameters(&self) -> Vec<(String, f64)> {
                $m::PARAMETERS
                    .iter()
                    .zip(self.params.values())
                    .map(|(n, v)| ((*n).to_string(), v))
                    .collect()
            }

            fn passive_coordinates(
                &self,
                qa: &[f64; NA],
                guess: &[f64; $n],
            ) -> Result<[f64; $n], ModelError> {
                let modes = $modes.map($branch);
                $m::passive_coordinates_in(&self.params, qa, guess, &modes).map_err($err)
            }

            fn velocity_map(&self, q: &[f64; $n]) -> Result<[[f64; NA]; $n], ModelError> {
                $m::velocity_map(&self.params, q).map_err($err)
            }

            fn reduced_dynamics(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
            ) -> Result<ReducedDynamics, ModelError> {
                let r = $m::reduced_dynamics(&self.params, q, qd_a).map_err($err)?;
                Ok(reduced(r.mass, r.bias, r.gravity))
            }

            fn inverse_dynamics(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
                qdd_a: &[f64; NA],
            ) -> Result<[f64; NA], ModelError> {
                $m::inverse_dynamics(&self.params, q, qd_a, qdd_a).map_err($err)
            }

            fn forward_dynamics(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
                tau: &[f64; NA],
            ) -> Result<[f64; NA], ModelError> {
                $m::forward_dynamics(&self.params, q, qd_a, tau).map_err($err)
            }

            fn constraint_forces(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
                qdd_a: &[f64; NA],
            ) -> Result<[f64; $nc], ModelError> {
                $m::constraint_forces(&self.params, q, qd_a, qdd_a).map_err($err)
            }

            fn closure_residual(&self, q: &[f64; $n]) -> [f64; $nc] {
                $m::closure_residual(&self.params, q)
            }

            fn closure_jacobian(&self, q: &[f64; $n]) -> [[f64; $n]; $nc] {
                $m::closure_jacobian(&self.params, q)
            }

            fn foot_position(&self, q: &[f64; $n]) -> [f64; 2] {
                $m::foot_position(&self.params, q)
            }

            fn foot_jacobian(&self, q: &[f64; $n]) -> Result<[[f64; NA]; 2], ModelError> {
                $m::foot_jacobian(&self.params, q).map_err($err)
            }

            fn foot_jdot_qd(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
            ) -> Result<[f64; 2], ModelError> {
                $m::foot_jdot_qd(&self.params, q, qd_a).map_err($err)
            }

            fn foot_inverse_kinematics(
                &self,
                target: &[f64; 2],
                modes: &[Branch; $k],
            ) -> Result<[f64; $n], ModelError> {
                let modes = modes.map($branch);
                $m::foot_inverse_kinematics(&self.params, target, &modes).map_err($err)
            }

            fn serial_measures(&self, q: &[f64; $n]) -> [f64; $k] {
                $m::foot_serial_measures(&self.params, q)
            }

            fn parallel_measures(&self, q: &[f64; $n]) -> [f64; $nl] {
                $m::parallel_measures(&self.params, q)
            }

            fn kinetic_energy(&self, q: &[f64; $n], qd: &[f64; $n]) -> f64 {
                $m::kinetic_energy(&self.params, q, qd)
            }

            fn potential_energy(&self, q: &[f64; $n]) -> f64 {
                $m::potential_energy(&self.params, q)
            }

            fn full_velocity(
                &self,
                q: &[f64; $n],
                qd_a: &[f64; NA],
            ) -> Result<[f64; $n], ModelError> {
                $m::full_velocity(&self.params, q, qd_a).map_err($err)
            }
        }
    };
}

generated_mechanism!(
    GeneratedLeg,
    leg,
    LEG_N,
    4,
    3,
    2,
    leg_error,
    leg_branch,
    LEG_ASSEMBLY_MODES
);
generated_mechanism!(
    GeneratedDevice,
    dev,
    DEVICE_N,
    2,
    2,
    1,
    device_error,
    device_branch,
    DEVICE_ASSEMBLY_MODES
);

impl LegModel for GeneratedLeg {
    fn hip(&self) -> [f64; 2] {
        self.leg.hip()
    }

    fn leg_parameters(&self) -> &LegParameters {
        &self.leg
    }
}

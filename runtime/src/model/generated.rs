//! [`Mechanism`] over the generated modules, through the kernel's traits: one adapter,
//! [`Generated`], for any module's `Model` ([`Linkage`]) and its foot task point
//! ([`InverseKinematics`]). The two this device uses are [`GeneratedLeg`]
//! (`generated::knee_5bar_leg`, device + leg: the model the controller and the simulator run)
//! and [`GeneratedDevice`] (`generated::knee_5bar`, the device alone: the heel-force estimate
//! from measured torques and `knee-rehab model --device-only`). Thin: each call forwards to the
//! module's function of the same name, the loops in the module's `DEFAULT_ASSEMBLY` and the
//! chains given the foot's `DEFAULT_WORKING_MODES` as [`Mechanism::working_modes`].
//!
//! The `*_at` calls ([`Mechanism::kinematics`] and the rest) forward to the module's `Kinematics`
//! and `<name>_at` functions, which the kernel's traits do not name: [`FusedLinkage`] and
//! [`FusedTaskPoint`] give them to the adapter, implemented here for the two modules above.

use std::marker::PhantomData;

use generated::{knee_5bar as dev, knee_5bar_leg as leg};
use model_kernel::{InverseKinematics, Linkage};

use super::{
    Branch, Configuration, LegModel, LegPlacement, Mechanism, ModelError, NA, ReducedDynamics,
};

type KernelResult<T> = Result<T, model_kernel::ModelError>;

/// A module's per-configuration state and its fused `<name>_at` functions (the same values as
/// the functions at q, the sines and cosines read instead of computed).
pub trait FusedLinkage<const N: usize, const NC: usize, const NL: usize>:
    Linkage<N, NA, NC, NL>
{
    /// The module's `Kinematics`.
    type Kinematics: Configuration<N>;
    /// `Kinematics::new`.
    fn kinematics(q: &[f64; N]) -> KernelResult<Self::Kinematics>;
    /// The `Kinematics` of q with these sines and cosines of its entries (q checked finite).
    fn kinematics_from(
        q: &[f64; N],
        sin: &[f64; N],
        cos: &[f64; N],
    ) -> KernelResult<Self::Kinematics>;
    fn velocity_map_at(p: &Self::Params, kin: &Self::Kinematics) -> KernelResult<[[f64; NA]; N]>;
    /// `parallel_measures_at`.
    fn parallel_measures_at(p: &Self::Params, kin: &Self::Kinematics) -> [f64; NL];
    fn full_velocity_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> KernelResult<[f64; N]>;
    fn reduced_dynamics_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> KernelResult<ReducedDynamics>;
    fn inverse_dynamics_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> KernelResult<[f64; NA]>;
    fn forward_dynamics_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> KernelResult<[f64; NA]>;
    fn constraint_forces_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> KernelResult<[f64; NC]>;
    /// `inverse_dynamics_with_constraint_forces_at`: (τ, λ) in one body.
    #[allow(clippy::type_complexity)]
    fn inverse_dynamics_with_constraint_forces_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> KernelResult<([f64; NA], [f64; NC])>;
    /// `reduced_mass_matrix_at`: M_r alone.
    fn reduced_mass_matrix_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
    ) -> KernelResult<[[f64; NA]; NA]>;
}

/// A task point's fused `<task>_jacobian_at` and `<task>_jdot_qd_at`.
pub trait FusedTaskPoint<const N: usize, const K: usize> {
    type Params;
    /// The module's `Kinematics`.
    type Kinematics;
    fn jacobian_at(p: &Self::Params, kin: &Self::Kinematics) -> KernelResult<[[f64; NA]; 2]>;
    fn jdot_qd_at(
        p: &Self::Params,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> KernelResult<[f64; 2]>;
    /// `<task>_serial_measures_at`.
    fn serial_measures_at(p: &Self::Params, kin: &Self::Kinematics) -> [f64; K];
}

/// [`FusedLinkage`] for a module's `Model` and [`FusedTaskPoint`] for its `FootPoint`.
macro_rules! fused_module {
    ($m:ident) => {
        impl Configuration<{ $m::N }> for $m::Kinematics {
            fn q(&self) -> &[f64; $m::N] {
                &self.q
            }

            fn sin_cos(&self) -> Option<(&[f64; $m::N], &[f64; $m::N])> {
                Some((&self.sin, &self.cos))
            }
        }

        impl FusedLinkage<{ $m::N }, { $m::NC }, { $m::NL }> for $m::Model {
            type Kinematics = $m::Kinematics;

            fn kinematics(q: &[f64; $m::N]) -> KernelResult<$m::Kinematics> {
                $m::Kinematics::new(q)
            }

            fn kinematics_from(
                q: &[f64; $m::N],
                sin: &[f64; $m::N],
                cos: &[f64; $m::N],
            ) -> KernelResult<$m::Kinematics> {
                if !model_kernel::all_finite(q) {
                    return Err(model_kernel::ModelError::NonFinite);
                }
                Ok($m::Kinematics {
                    q: *q,
                    sin: *sin,
                    cos: *cos,
                })
            }

            fn parallel_measures_at(p: &$m::Params, kin: &$m::Kinematics) -> [f64; $m::NL] {
                $m::parallel_measures_at(p, kin)
            }

            fn velocity_map_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
            ) -> KernelResult<[[f64; NA]; $m::N]> {
                $m::velocity_map_at(p, kin)
            }

            fn full_velocity_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
            ) -> KernelResult<[f64; $m::N]> {
                $m::full_velocity_at(p, kin, qd_a)
            }

            fn reduced_dynamics_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
            ) -> KernelResult<ReducedDynamics> {
                $m::reduced_dynamics_at(p, kin, qd_a)
            }

            fn inverse_dynamics_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
                qdd_a: &[f64; NA],
            ) -> KernelResult<[f64; NA]> {
                $m::inverse_dynamics_at(p, kin, qd_a, qdd_a)
            }

            fn forward_dynamics_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
                tau: &[f64; NA],
            ) -> KernelResult<[f64; NA]> {
                $m::forward_dynamics_at(p, kin, qd_a, tau)
            }

            fn constraint_forces_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
                qdd_a: &[f64; NA],
            ) -> KernelResult<[f64; $m::NC]> {
                $m::constraint_forces_at(p, kin, qd_a, qdd_a)
            }

            fn inverse_dynamics_with_constraint_forces_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
                qdd_a: &[f64; NA],
            ) -> KernelResult<([f64; NA], [f64; $m::NC])> {
                $m::inverse_dynamics_with_constraint_forces_at(p, kin, qd_a, qdd_a)
            }

            fn reduced_mass_matrix_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
            ) -> KernelResult<[[f64; NA]; NA]> {
                $m::reduced_mass_matrix_at(p, kin)
            }
        }

        impl FusedTaskPoint<{ $m::N }, { $m::FOOT_CHAINS }> for $m::FootPoint {
            type Params = $m::Params;
            type Kinematics = $m::Kinematics;

            fn jacobian_at(p: &$m::Params, kin: &$m::Kinematics) -> KernelResult<[[f64; NA]; 2]> {
                $m::foot_jacobian_at(p, kin)
            }

            fn jdot_qd_at(
                p: &$m::Params,
                kin: &$m::Kinematics,
                qd_a: &[f64; NA],
            ) -> KernelResult<[f64; 2]> {
                $m::foot_jdot_qd_at(p, kin, qd_a)
            }

            fn serial_measures_at(p: &$m::Params, kin: &$m::Kinematics) -> [f64; $m::FOOT_CHAINS] {
                $m::foot_serial_measures_at(p, kin)
            }
        }
    };
}

fused_module!(leg);
fused_module!(dev);

/// A generated model for one set of runtime parameters: `M` the module's `Model`, `T` its foot
/// task point, `P` their `Params` (the bounds of [`Generated::checked`] and of the
/// [`Mechanism`] impl tie the three together).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Generated<M, T, P> {
    params: P,
    module: PhantomData<fn() -> (M, T)>,
}

/// The generated device + leg model for one patient placement.
pub type GeneratedLeg = Generated<leg::Model, leg::FootPoint, leg::Params>;
/// The generated device model (no runtime parameters).
pub type GeneratedDevice = Generated<dev::Model, dev::FootPoint, dev::Params>;

impl<M, T, P> Generated<M, T, P> {
    /// The model for `params`, checked against the spec's ranges.
    pub fn checked<const N: usize, const NC: usize, const NL: usize>(
        params: P,
    ) -> Result<Self, ModelError>
    where
        M: Linkage<N, NA, NC, NL, Params = P>,
    {
        M::check(&params).map_err(|e| match e {
            model_kernel::ModelError::ParameterOutOfRange { index, value } => {
                match M::PARAMETERS.get(index).copied() {
                    Some(name) => ModelError::ParameterOutOfRange { name, value },
                    None => e.into(),
                }
            }
            e => e.into(),
        })?;
        Ok(Self {
            params,
            module: PhantomData,
        })
    }

    /// The generated `Params`.
    pub fn params(&self) -> &P {
        &self.params
    }
}

impl GeneratedLeg {
    /// Checks the parameters against the spec's ranges.
    pub fn new(leg: leg::Params) -> Result<Self, ModelError> {
        Self::checked(leg)
    }
}

impl GeneratedDevice {
    pub fn new() -> Self {
        Self::default()
    }
}

impl<M, T, P, const N: usize, const NC: usize, const K: usize, const NL: usize>
    Mechanism<N, NC, K, NL> for Generated<M, T, P>
where
    M: Linkage<N, NA, NC, NL, Params = P> + FusedLinkage<N, NC, NL>,
    T: InverseKinematics<N, NA, K, Params = P>
        + FusedTaskPoint<N, K, Params = P, Kinematics = <M as FusedLinkage<N, NC, NL>>::Kinematics>,
{
    fn name(&self) -> &'static str {
        M::NAME
    }

    fn coordinates(&self) -> [&'static str; N] {
        M::COORDINATES
    }

    fn parameters(&self) -> Vec<(String, f64)> {
        M::PARAMETERS
            .iter()
            .enumerate()
            .filter_map(|(i, n)| M::parameter_value(&self.params, i).map(|v| ((*n).to_string(), v)))
            .collect()
    }

    fn passive_coordinates(
        &self,
        qa: &[f64; NA],
        guess: &[f64; N],
    ) -> Result<[f64; N], ModelError> {
        Ok(M::passive_coordinates(&self.params, qa, guess)?)
    }

    fn velocity_map(&self, q: &[f64; N]) -> Result<[[f64; NA]; N], ModelError> {
        Ok(M::velocity_map(&self.params, q)?)
    }

    fn reduced_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError> {
        Ok(M::reduced_dynamics(&self.params, q, qd_a)?)
    }

    fn inverse_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        Ok(M::inverse_dynamics(&self.params, q, qd_a, qdd_a)?)
    }

    fn forward_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        Ok(M::forward_dynamics(&self.params, q, qd_a, tau)?)
    }

    fn constraint_forces(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError> {
        Ok(M::constraint_forces(&self.params, q, qd_a, qdd_a)?)
    }

    fn closure_residual(&self, q: &[f64; N]) -> [f64; NC] {
        M::closure_residual(&self.params, q)
    }

    fn closure_jacobian(&self, q: &[f64; N]) -> [[f64; N]; NC] {
        M::closure_jacobian(&self.params, q)
    }

    fn foot_position(&self, q: &[f64; N]) -> [f64; 2] {
        T::position(&self.params, q)
    }

    fn foot_jacobian(&self, q: &[f64; N]) -> Result<[[f64; NA]; 2], ModelError> {
        Ok(T::jacobian(&self.params, q)?)
    }

    fn foot_jdot_qd(&self, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; 2], ModelError> {
        Ok(T::jdot_qd(&self.params, q, qd_a)?)
    }

    fn working_modes(&self) -> [Branch; K] {
        T::DEFAULT_WORKING_MODES
    }

    fn foot_inverse_kinematics(
        &self,
        target: &[f64; 2],
        modes: &[Branch; K],
    ) -> Result<[f64; N], ModelError> {
        Ok(T::inverse_kinematics(&self.params, target, modes)?)
    }

    fn serial_measures(&self, q: &[f64; N]) -> [f64; K] {
        T::serial_measures(&self.params, q)
    }

    fn parallel_measures(&self, q: &[f64; N]) -> [f64; NL] {
        M::parallel_measures(&self.params, q)
    }

    fn kinetic_energy(&self, q: &[f64; N], qd: &[f64; N]) -> f64 {
        M::kinetic_energy(&self.params, q, qd)
    }

    fn potential_energy(&self, q: &[f64; N]) -> f64 {
        M::potential_energy(&self.params, q)
    }

    fn full_velocity(&self, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; N], ModelError> {
        Ok(M::full_velocity(&self.params, q, qd_a)?)
    }

    type Kinematics = <M as FusedLinkage<N, NC, NL>>::Kinematics;

    fn kinematics(&self, q: &[f64; N]) -> Result<Self::Kinematics, ModelError> {
        Ok(M::kinematics(q)?)
    }

    fn kinematics_from(
        &self,
        q: &[f64; N],
        sin: &[f64; N],
        cos: &[f64; N],
    ) -> Result<Self::Kinematics, ModelError> {
        Ok(M::kinematics_from(q, sin, cos)?)
    }

    fn velocity_map_at(&self, kin: &Self::Kinematics) -> Result<[[f64; NA]; N], ModelError> {
        Ok(M::velocity_map_at(&self.params, kin)?)
    }

    fn serial_measures_at(&self, kin: &Self::Kinematics) -> [f64; K] {
        T::serial_measures_at(&self.params, kin)
    }

    fn parallel_measures_at(&self, kin: &Self::Kinematics) -> [f64; NL] {
        M::parallel_measures_at(&self.params, kin)
    }

    fn full_velocity_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<[f64; N], ModelError> {
        Ok(M::full_velocity_at(&self.params, kin, qd_a)?)
    }

    fn reduced_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError> {
        Ok(M::reduced_dynamics_at(&self.params, kin, qd_a)?)
    }

    fn inverse_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        Ok(M::inverse_dynamics_at(&self.params, kin, qd_a, qdd_a)?)
    }

    fn forward_dynamics_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        Ok(M::forward_dynamics_at(&self.params, kin, qd_a, tau)?)
    }

    fn constraint_forces_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError> {
        Ok(M::constraint_forces_at(&self.params, kin, qd_a, qdd_a)?)
    }

    fn inverse_dynamics_with_constraint_forces_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<([f64; NA], [f64; NC]), ModelError> {
        Ok(M::inverse_dynamics_with_constraint_forces_at(
            &self.params,
            kin,
            qd_a,
            qdd_a,
        )?)
    }

    fn reduced_mass_matrix_at(
        &self,
        kin: &Self::Kinematics,
    ) -> Result<[[f64; NA]; NA], ModelError> {
        Ok(M::reduced_mass_matrix_at(&self.params, kin)?)
    }

    fn foot_jacobian_at(&self, kin: &Self::Kinematics) -> Result<[[f64; NA]; 2], ModelError> {
        Ok(T::jacobian_at(&self.params, kin)?)
    }

    fn foot_jdot_qd_at(
        &self,
        kin: &Self::Kinematics,
        qd_a: &[f64; NA],
    ) -> Result<[f64; 2], ModelError> {
        Ok(T::jdot_qd_at(&self.params, kin, qd_a)?)
    }
}

impl LegModel for GeneratedLeg {
    fn hip(&self) -> [f64; 2] {
        self.params.hip()
    }

    fn leg_parameters(&self) -> &leg::Params {
        &self.params
    }
}

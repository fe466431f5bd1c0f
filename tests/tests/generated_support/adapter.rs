//! One dynamic interface over the generated modules: each `generated::<spec>` module has its own
//! `Params`, `Branch` and `ModelError` types and fixed-size arrays; [`Generated`] takes slices
//! and returns nalgebra matrices, so the cross-checks are written once for every spec. The
//! `generated_model!` macro implements it per module, naming the module's task-point functions
//! explicitly (their names depend on the spec).

use nalgebra::{DMatrix, DVector};

/// An assembly or working mode, independent of the module's own `Branch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Positive,
    Negative,
}

impl Mode {
    /// The mode a determinant (or a signed measure) with this sign stands for.
    pub fn of(measure: f64) -> Mode {
        if measure > 0.0 {
            Mode::Positive
        } else {
            Mode::Negative
        }
    }

    pub fn sign(self) -> f64 {
        match self {
            Mode::Positive => 1.0,
            Mode::Negative => -1.0,
        }
    }

    pub fn flipped(self) -> Mode {
        match self {
            Mode::Positive => Mode::Negative,
            Mode::Negative => Mode::Positive,
        }
    }
}

/// A generated module's `ModelError`, independent of the module.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GenError {
    Unreachable { measure: f64 },
    Singular { measure: f64 },
    NotConverged { residual: f64 },
    NonFinite,
    ParameterOutOfRange { index: usize, value: f64 },
    WrongAssembly { measure: f64 },
}

/// The reduced dynamics M_r, h_r, G_r.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduced {
    pub mass: DMatrix<f64>,
    pub bias: DVector<f64>,
    pub gravity: DVector<f64>,
}

/// A task point with a closed-form inverse kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Ik {
    /// Index of the task point (in `Generated::task_names`).
    pub task: usize,
    pub chains: usize,
    pub default_modes: Vec<Mode>,
}

/// A generated module behind slices and nalgebra types.
pub trait Generated {
    fn name(&self) -> &'static str;
    fn n(&self) -> usize;
    fn na(&self) -> usize;
    fn nc(&self) -> usize;
    fn nl(&self) -> usize;
    fn coordinates(&self) -> Vec<&'static str>;
    /// Every parameter name with its value (`PARAMETERS` zipped with `Params::values`).
    fn parameters(&self) -> Vec<(&'static str, f64)>;
    fn check_params(&self) -> Result<(), GenError>;
    fn default_assembly(&self) -> Vec<Mode>;

    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64>;
    fn coriolis_matrix(&self, q: &[f64], qd: &[f64]) -> DMatrix<f64>;
    fn gravity_vector(&self, q: &[f64]) -> DVector<f64>;
    fn kinetic_energy(&self, q: &[f64], qd: &[f64]) -> f64;
    fn potential_energy(&self, q: &[f64]) -> f64;

    fn closure_residual(&self, q: &[f64]) -> DVector<f64>;
    fn closure_jacobian(&self, q: &[f64]) -> DMatrix<f64>;
    fn closure_bias(&self, q: &[f64], qd: &[f64]) -> DVector<f64>;
    fn passive_coordinates(&self, qa: &[f64], guess: &[f64]) -> Result<DVector<f64>, GenError>;
    fn passive_coordinates_in(
        &self,
        qa: &[f64],
        guess: &[f64],
        modes: &[Mode],
    ) -> Result<DVector<f64>, GenError>;
    fn parallel_measures(&self, q: &[f64]) -> DVector<f64>;

    fn velocity_map(&self, q: &[f64]) -> Result<DMatrix<f64>, GenError>;
    fn full_velocity(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, GenError>;
    fn acceleration_bias(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, GenError>;
    fn reduced_dynamics(&self, q: &[f64], qd_a: &[f64]) -> Result<Reduced, GenError>;
    fn inverse_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, GenError>;
    fn forward_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<DVector<f64>, GenError>;
    fn constraint_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, GenError>;

    fn task_names(&self) -> Vec<&'static str>;
    fn task_position(&self, task: usize, q: &[f64]) -> DVector<f64>;
    fn task_jacobian(&self, task: usize, q: &[f64]) -> Result<DMatrix<f64>, GenError>;
    fn task_jdot_qd(&self, task: usize, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, GenError>;
    fn task_jacobian_tree(&self, task: usize, q: &[f64]) -> DMatrix<f64>;
    fn task_bias_tree(&self, task: usize, q: &[f64], qd: &[f64]) -> DVector<f64>;

    /// The task point with a closed-form inverse kinematics, if the module has one.
    fn ik(&self) -> Option<Ik>;
    fn inverse_kinematics(&self, target: &[f64], modes: &[Mode]) -> Result<DVector<f64>, GenError>;
    fn serial_measures(&self, q: &[f64]) -> DVector<f64>;
}

/// A row-major fixed-size matrix as a `DMatrix`.
pub fn mat<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |r, c| m[r][c])
}

pub fn vecd(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// A slice as a fixed-size array reference (the caller passes the module's length).
pub fn arr<const K: usize>(x: &[f64]) -> &[f64; K] {
    x.try_into()
        .unwrap_or_else(|_| panic!("expected {K} values, got {}", x.len()))
}

/// Implements [`Generated`] for one generated module as `$adapter { params }`.
macro_rules! generated_model {
    (
        $adapter:ident, $m:ident,
        tasks: [$($pos:ident, $jac:ident, $jdot:ident, $jtree:ident, $btree:ident);* $(;)?],
        ik: [$($ik:ident, $serial:ident, $chains:ident, $modes:ident, $task:expr)?]
    ) => {
        #[derive(Debug, Clone, Copy, Default)]
        pub struct $adapter {
            pub params: generated::$m::Params,
        }

        impl $adapter {
            pub fn new(params: generated::$m::Params) -> $adapter {
                $adapter { params }
            }

            #[allow(dead_code)]
            fn error(e: generated::$m::ModelError) -> $crate::generated_support::adapter::GenError {
                use generated::$m::ModelError as E;
                use $crate::generated_support::adapter::GenError as G;
                match e {
                    E::Unreachable { measure } => G::Unreachable { measure },
                    E::Singular { measure } => G::Singular { measure },
                    E::NotConverged { residual } => G::NotConverged { residual },
                    E::NonFinite => G::NonFinite,
                    E::ParameterOutOfRange { index, value } => {
                        G::ParameterOutOfRange { index, value }
                    }
                    E::WrongAssembly { measure } => G::WrongAssembly { measure },
                }
            }

            #[allow(dead_code)]
            fn branch(m: $crate::generated_support::adapter::Mode) -> generated::$m::Branch {
                match m {
                    $crate::generated_support::adapter::Mode::Positive => {
                        generated::$m::Branch::Positive
                    }
                    $crate::generated_support::adapter::Mode::Negative => {
                        generated::$m::Branch::Negative
                    }
                }
            }

            #[allow(dead_code)]
            fn mode(b: generated::$m::Branch) -> $crate::generated_support::adapter::Mode {
                match b {
                    generated::$m::Branch::Positive => {
                        $crate::generated_support::adapter::Mode::Positive
                    }
                    generated::$m::Branch::Negative => {
                        $crate::generated_support::adapter::Mode::Negative
                    }
                }
            }
        }

        impl $crate::generated_support::adapter::Generated for $adapter {
            fn name(&self) -> &'static str {
                generated::$m::NAME
            }
            fn n(&self) -> usize {
                generated::$m::N
            }
            fn na(&self) -> usize {
                generated::$m::NA
            }
            fn nc(&self) -> usize {
                generated::$m::NC
            }
            fn nl(&self) -> usize {
                generated::$m::NL
            }
            fn coordinates(&self) -> Vec<&'static str> {
                generated::$m::COORDINATES.to_vec()
            }
            fn parameters(&self) -> Vec<(&'static str, f64)> {
                generated::$m::PARAMETERS
                    .iter()
                    .copied()
                    .zip(self.params.values())
                    .collect()
            }
            fn check_params(&self) -> Result<(), $crate::generated_support::adapter::GenError> {
                self.params.check().map_err(Self::error)
            }
            fn default_assembly(&self) -> Vec<$crate::generated_support::adapter::Mode> {
                generated::$m::DEFAULT_ASSEMBLY.iter().map(|b| Self::mode(*b)).collect()
            }

            fn mass_matrix(&self, q: &[f64]) -> nalgebra::DMatrix<f64> {
                use $crate::generated_support::adapter::{arr, mat};
                mat(&generated::$m::mass_matrix(&self.params, arr(q)))
            }
            fn coriolis_matrix(&self, q: &[f64], qd: &[f64]) -> nalgebra::DMatrix<f64> {
                use $crate::generated_support::adapter::{arr, mat};
                mat(&generated::$m::coriolis_matrix(&self.params, arr(q), arr(qd)))
            }
            fn gravity_vector(&self, q: &[f64]) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                vecd(&generated::$m::gravity_vector(&self.params, arr(q)))
            }
            fn kinetic_energy(&self, q: &[f64], qd: &[f64]) -> f64 {
                use $crate::generated_support::adapter::arr;
                generated::$m::kinetic_energy(&self.params, arr(q), arr(qd))
            }
            fn potential_energy(&self, q: &[f64]) -> f64 {
                use $crate::generated_support::adapter::arr;
                generated::$m::potential_energy(&self.params, arr(q))
            }

            fn closure_residual(&self, q: &[f64]) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                vecd(&generated::$m::closure_residual(&self.params, arr(q)))
            }
            fn closure_jacobian(&self, q: &[f64]) -> nalgebra::DMatrix<f64> {
                use $crate::generated_support::adapter::{arr, mat};
                mat(&generated::$m::closure_jacobian(&self.params, arr(q)))
            }
            fn closure_bias(&self, q: &[f64], qd: &[f64]) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                vecd(&generated::$m::closure_bias(&self.params, arr(q), arr(qd)))
            }
            fn passive_coordinates(
                &self,
                qa: &[f64],
                guess: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::passive_coordinates(&self.params, arr(qa), arr(guess))
                    .map(|q| vecd(&q))
                    .map_err(Self::error)
            }
            fn passive_coordinates_in(
                &self,
                qa: &[f64],
                guess: &[f64],
                modes: &[$crate::generated_support::adapter::Mode],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                let modes: [generated::$m::Branch; generated::$m::NL] =
                    core::array::from_fn(|i| Self::branch(modes[i]));
                generated::$m::passive_coordinates_in(&self.params, arr(qa), arr(guess), &modes)
                    .map(|q| vecd(&q))
                    .map_err(Self::error)
            }
            fn parallel_measures(&self, q: &[f64]) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                vecd(&generated::$m::parallel_measures(&self.params, arr(q)))
            }

            fn velocity_map(
                &self,
                q: &[f64],
            ) -> Result<nalgebra::DMatrix<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, mat};
                generated::$m::velocity_map(&self.params, arr(q))
                    .map(|s| mat(&s))
                    .map_err(Self::error)
            }
            fn full_velocity(
                &self,
                q: &[f64],
                qd_a: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::full_velocity(&self.params, arr(q), arr(qd_a))
                    .map(|v| vecd(&v))
                    .map_err(Self::error)
            }
            fn acceleration_bias(
                &self,
                q: &[f64],
                qd_a: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::acceleration_bias(&self.params, arr(q), arr(qd_a))
                    .map(|v| vecd(&v))
                    .map_err(Self::error)
            }
            fn reduced_dynamics(
                &self,
                q: &[f64],
                qd_a: &[f64],
            ) -> Result<
                $crate::generated_support::adapter::Reduced,
                $crate::generated_support::adapter::GenError,
            > {
                use $crate::generated_support::adapter::{arr, mat, vecd, Reduced};
                generated::$m::reduced_dynamics(&self.params, arr(q), arr(qd_a))
                    .map(|r| Reduced {
                        mass: mat(&r.mass),
                        bias: vecd(&r.bias),
                        gravity: vecd(&r.gravity),
                    })
                    .map_err(Self::error)
            }
            fn inverse_dynamics(
                &self,
                q: &[f64],
                qd_a: &[f64],
                qdd_a: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::inverse_dynamics(&self.params, arr(q), arr(qd_a), arr(qdd_a))
                    .map(|v| vecd(&v))
                    .map_err(Self::error)
            }
            fn forward_dynamics(
                &self,
                q: &[f64],
                qd_a: &[f64],
                tau: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::forward_dynamics(&self.params, arr(q), arr(qd_a), arr(tau))
                    .map(|v| vecd(&v))
                    .map_err(Self::error)
            }
            fn constraint_forces(
                &self,
                q: &[f64],
                qd_a: &[f64],
                qdd_a: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                generated::$m::constraint_forces(&self.params, arr(q), arr(qd_a), arr(qdd_a))
                    .map(|v| vecd(&v))
                    .map_err(Self::error)
            }

            fn task_names(&self) -> Vec<&'static str> {
                vec![$(stringify!($pos).trim_end_matches("_position")),*]
            }
            #[allow(unused_assignments)]
            fn task_position(&self, task: usize, q: &[f64]) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                let mut k = 0;
                $(
                    if k == task {
                        return vecd(&generated::$m::$pos(&self.params, arr(q)));
                    }
                    k += 1;
                )*
                panic!("no task point {task}")
            }
            #[allow(unused_assignments)]
            fn task_jacobian(
                &self,
                task: usize,
                q: &[f64],
            ) -> Result<nalgebra::DMatrix<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, mat};
                let mut k = 0;
                $(
                    if k == task {
                        return generated::$m::$jac(&self.params, arr(q))
                            .map(|j| mat(&j))
                            .map_err(Self::error);
                    }
                    k += 1;
                )*
                panic!("no task point {task}")
            }
            #[allow(unused_assignments)]
            fn task_jdot_qd(
                &self,
                task: usize,
                q: &[f64],
                qd_a: &[f64],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                use $crate::generated_support::adapter::{arr, vecd};
                let mut k = 0;
                $(
                    if k == task {
                        return generated::$m::$jdot(&self.params, arr(q), arr(qd_a))
                            .map(|v| vecd(&v))
                            .map_err(Self::error);
                    }
                    k += 1;
                )*
                panic!("no task point {task}")
            }
            #[allow(unused_assignments)]
            fn task_jacobian_tree(&self, task: usize, q: &[f64]) -> nalgebra::DMatrix<f64> {
                use $crate::generated_support::adapter::{arr, mat};
                let mut k = 0;
                $(
                    if k == task {
                        return mat(&generated::$m::$jtree(&self.params, arr(q)));
                    }
                    k += 1;
                )*
                panic!("no task point {task}")
            }
            #[allow(unused_assignments)]
            fn task_bias_tree(
                &self,
                task: usize,
                q: &[f64],
                qd: &[f64],
            ) -> nalgebra::DVector<f64> {
                use $crate::generated_support::adapter::{arr, vecd};
                let mut k = 0;
                $(
                    if k == task {
                        return vecd(&generated::$m::$btree(&self.params, arr(q), arr(qd)));
                    }
                    k += 1;
                )*
                panic!("no task point {task}")
            }

            #[allow(unreachable_code)]
            fn ik(&self) -> Option<$crate::generated_support::adapter::Ik> {
                $(
                    return Some($crate::generated_support::adapter::Ik {
                        task: $task,
                        chains: generated::$m::$chains,
                        default_modes: generated::$m::$modes
                            .iter()
                            .map(|b| Self::mode(*b))
                            .collect(),
                    });
                )?
                None
            }
            #[allow(unused_variables)]
            fn inverse_kinematics(
                &self,
                target: &[f64],
                modes: &[$crate::generated_support::adapter::Mode],
            ) -> Result<nalgebra::DVector<f64>, $crate::generated_support::adapter::GenError> {
                $(
                    use $crate::generated_support::adapter::{arr, vecd};
                    let modes: [generated::$m::Branch; generated::$m::$chains] =
                        core::array::from_fn(|i| Self::branch(modes[i]));
                    return generated::$m::$ik(&self.params, arr(target), &modes)
                        .map(|q| vecd(&q))
                        .map_err(Self::error);
                )?
                #[allow(unreachable_code)]
                {
                    panic!("{} has no inverse kinematics", generated::$m::NAME)
                }
            }
            #[allow(unused_variables)]
            fn serial_measures(&self, q: &[f64]) -> nalgebra::DVector<f64> {
                $(
                    use $crate::generated_support::adapter::{arr, vecd};
                    return vecd(&generated::$m::$serial(&self.params, arr(q)));
                )?
                #[allow(unreachable_code)]
                {
                    panic!("{} has no serial measures", generated::$m::NAME)
                }
            }
        }
    };
}

generated_model!(Knee5bar, knee_5bar,
    tasks: [foot_position, foot_jacobian, foot_jdot_qd, foot_jacobian_tree, foot_bias_tree],
    ik: [foot_inverse_kinematics, foot_serial_measures, FOOT_CHAINS, FOOT_DEFAULT_WORKING_MODES, 0]
);

generated_model!(Knee5barLeg, knee_5bar_leg,
    tasks: [
        foot_position, foot_jacobian, foot_jdot_qd, foot_jacobian_tree, foot_bias_tree;
        knee_position, knee_jacobian, knee_jdot_qd, knee_jacobian_tree, knee_bias_tree
    ],
    ik: [foot_inverse_kinematics, foot_serial_measures, FOOT_CHAINS, FOOT_DEFAULT_WORKING_MODES, 0]
);

generated_model!(DoublePendulum, double_pendulum,
    tasks: [tip_position, tip_jacobian, tip_jdot_qd, tip_jacobian_tree, tip_bias_tree],
    ik: [tip_inverse_kinematics, tip_serial_measures, TIP_CHAINS, TIP_DEFAULT_WORKING_MODES, 0]
);

generated_model!(FourBar, four_bar,
    tasks: [tip_position, tip_jacobian, tip_jdot_qd, tip_jacobian_tree, tip_bias_tree],
    ik: []
);

generated_model!(SliderCrank, slider_crank,
    tasks: [tip_position, tip_jacobian, tip_jdot_qd, tip_jacobian_tree, tip_bias_tree],
    ik: []
);

generated_model!(SerialChain7, serial_chain_7,
    tasks: [tip_position, tip_jacobian, tip_jdot_qd, tip_jacobian_tree, tip_bias_tree],
    ik: []
);

generated_model!(SpatialArm, spatial_arm,
    tasks: [tip_position, tip_jacobian, tip_jdot_qd, tip_jacobian_tree, tip_bias_tree],
    ik: []
);

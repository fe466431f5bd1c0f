//! One dynamic interface over the generated modules, written once over the kernel's traits:
//! an [`Adapter`] is a module's `Model` (its `model_kernel::Linkage` impl) at runtime parameters,
//! with its task points (their `TaskPoint` / `InverseKinematics` impls), and implements
//! [`Generated`] generically: slices in, nalgebra matrices out, modes as `Branch`, errors as
//! `ModelError`, so the cross-checks are written once for every spec. Names, sizes, limits and
//! default modes are the trait impls'; the [`shipped!`] table lists each shipped module once,
//! with its task point types in spec order.

use model_kernel::{Branch, InverseKinematics, Linkage, ModelError, TaskPoint};
use nalgebra::{DMatrix, DVector};
use std::marker::PhantomData;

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
    pub default_modes: Vec<Branch>,
}

/// A generated module behind slices and nalgebra types.
pub trait Generated {
    fn name(&self) -> &'static str;
    fn n(&self) -> usize;
    fn na(&self) -> usize;
    fn nc(&self) -> usize;
    fn nl(&self) -> usize;
    fn coordinates(&self) -> Vec<&'static str>;
    /// `(min, max)` per coordinate, `(-∞, +∞)` where the spec gives none.
    fn joint_limits(&self) -> Vec<(f64, f64)>;
    /// Every parameter name with its value under the adapter's parameters.
    fn parameters(&self) -> Vec<(&'static str, f64)>;
    fn check_params(&self) -> Result<(), ModelError>;
    fn default_assembly(&self) -> Vec<Branch>;

    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64>;
    fn coriolis_matrix(&self, q: &[f64], qd: &[f64]) -> DMatrix<f64>;
    fn gravity_vector(&self, q: &[f64]) -> DVector<f64>;
    fn kinetic_energy(&self, q: &[f64], qd: &[f64]) -> f64;
    fn potential_energy(&self, q: &[f64]) -> f64;

    fn closure_residual(&self, q: &[f64]) -> DVector<f64>;
    fn closure_jacobian(&self, q: &[f64]) -> DMatrix<f64>;
    fn closure_bias(&self, q: &[f64], qd: &[f64]) -> DVector<f64>;
    fn passive_coordinates(&self, qa: &[f64], guess: &[f64]) -> Result<DVector<f64>, ModelError>;
    fn passive_coordinates_in(
        &self,
        qa: &[f64],
        guess: &[f64],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError>;
    fn parallel_measures(&self, q: &[f64]) -> DVector<f64>;

    fn velocity_map(&self, q: &[f64]) -> Result<DMatrix<f64>, ModelError>;
    fn full_velocity(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, ModelError>;
    fn acceleration_bias(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, ModelError>;
    fn reduced_dynamics(&self, q: &[f64], qd_a: &[f64]) -> Result<Reduced, ModelError>;
    fn inverse_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError>;
    fn forward_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<DVector<f64>, ModelError>;
    fn constraint_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError>;

    /// The module's task point names (`Linkage::TASK_POINTS`), which index the `task_*`
    /// functions.
    fn task_names(&self) -> Vec<&'static str>;
    fn task_position(&self, task: usize, q: &[f64]) -> DVector<f64>;
    fn task_jacobian(&self, task: usize, q: &[f64]) -> Result<DMatrix<f64>, ModelError>;
    fn task_jdot_qd(
        &self,
        task: usize,
        q: &[f64],
        qd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError>;
    fn task_jacobian_tree(&self, task: usize, q: &[f64]) -> DMatrix<f64>;
    fn task_bias_tree(&self, task: usize, q: &[f64], qd: &[f64]) -> DVector<f64>;

    /// The task point with a closed-form inverse kinematics, if the module has one.
    fn ik(&self) -> Option<Ik>;
    fn inverse_kinematics(
        &self,
        target: &[f64],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError>;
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
pub fn arr<T, const K: usize>(x: &[T]) -> &[T; K] {
    x.try_into()
        .unwrap_or_else(|_| panic!("expected {K} values, got {}", x.len()))
}

/// One task point of a model with parameters `P`, its dimension erased.
trait Point<P, const N: usize, const NA: usize> {
    fn name(&self) -> &'static str;
    fn position(&self, p: &P, q: &[f64; N]) -> DVector<f64>;
    fn jacobian(&self, p: &P, q: &[f64; N]) -> Result<DMatrix<f64>, ModelError>;
    fn jdot_qd(&self, p: &P, q: &[f64; N], qd_a: &[f64; NA]) -> Result<DVector<f64>, ModelError>;
    fn jacobian_tree(&self, p: &P, q: &[f64; N]) -> DMatrix<f64>;
    fn bias_tree(&self, p: &P, q: &[f64; N], qd: &[f64; N]) -> DVector<f64>;
}

/// The inverse kinematics of a task point, its chain count erased.
trait Chains<P, const N: usize> {
    fn default_modes(&self) -> Vec<Branch>;
    fn inverse_kinematics(
        &self,
        p: &P,
        target: &[f64; 2],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError>;
    fn serial_measures(&self, p: &P, q: &[f64; N]) -> DVector<f64>;
}

/// The `TaskPoint<N, NA, D>` impl of `T` as a [`Point`].
struct ByTaskPoint<T, const D: usize>(PhantomData<T>);

impl<T, P, const N: usize, const NA: usize, const D: usize> Point<P, N, NA> for ByTaskPoint<T, D>
where
    T: TaskPoint<N, NA, D, Params = P>,
{
    fn name(&self) -> &'static str {
        T::NAME
    }
    fn position(&self, p: &P, q: &[f64; N]) -> DVector<f64> {
        vecd(&T::position(p, q))
    }
    fn jacobian(&self, p: &P, q: &[f64; N]) -> Result<DMatrix<f64>, ModelError> {
        T::jacobian(p, q).map(|j| mat(&j))
    }
    fn jdot_qd(&self, p: &P, q: &[f64; N], qd_a: &[f64; NA]) -> Result<DVector<f64>, ModelError> {
        T::jdot_qd(p, q, qd_a).map(|v| vecd(&v))
    }
    fn jacobian_tree(&self, p: &P, q: &[f64; N]) -> DMatrix<f64> {
        mat(&T::jacobian_tree(p, q))
    }
    fn bias_tree(&self, p: &P, q: &[f64; N], qd: &[f64; N]) -> DVector<f64> {
        vecd(&T::bias_tree(p, q, qd))
    }
}

/// The `InverseKinematics<N, NA, K>` impl of `T` as [`Chains`].
struct ByInverseKinematics<T, const NA: usize, const K: usize>(PhantomData<T>);

impl<T, P, const N: usize, const NA: usize, const K: usize> Chains<P, N>
    for ByInverseKinematics<T, NA, K>
where
    T: InverseKinematics<N, NA, K, Params = P>,
{
    fn default_modes(&self) -> Vec<Branch> {
        T::DEFAULT_WORKING_MODES.to_vec()
    }
    fn inverse_kinematics(
        &self,
        p: &P,
        target: &[f64; 2],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError> {
        T::inverse_kinematics(p, target, arr(modes)).map(|q| vecd(&q))
    }
    fn serial_measures(&self, p: &P, q: &[f64; N]) -> DVector<f64> {
        vecd(&T::serial_measures(p, q))
    }
}

/// The generated model `M` at runtime parameters `params`, with its task points.
pub struct Adapter<M, const N: usize, const NA: usize, const NC: usize, const NL: usize>
where
    M: Linkage<N, NA, NC, NL>,
{
    pub params: M::Params,
    points: Vec<Box<dyn Point<M::Params, N, NA>>>,
    /// The point with an inverse kinematics, if any.
    ik: Option<IkPoint<M::Params, N>>,
}

/// The task point with an inverse kinematics: its index in `Adapter::points`, and its chains.
struct IkPoint<P, const N: usize> {
    task: usize,
    chains: Box<dyn Chains<P, N>>,
}

impl<M, const N: usize, const NA: usize, const NC: usize, const NL: usize> Adapter<M, N, NA, NC, NL>
where
    M: Linkage<N, NA, NC, NL>,
    M::Params: 'static,
{
    /// `model` (its `Model` unit struct, which fixes the sizes) at `params`, without task
    /// points yet.
    pub fn new(_model: M, params: M::Params) -> Self {
        Adapter {
            params,
            points: Vec::new(),
            ik: None,
        }
    }

    /// Adds the next task point (in `Linkage::TASK_POINTS` order).
    pub fn point<T, const D: usize>(mut self, _point: T) -> Self
    where
        T: TaskPoint<N, NA, D, Params = M::Params> + 'static,
    {
        let k = self.points.len();
        assert_eq!(
            M::TASK_POINTS.get(k).copied(),
            Some(T::NAME),
            "{}: task point #{k} of the adapter table is not the module's",
            M::NAME
        );
        self.points.push(Box::new(ByTaskPoint::<T, D>(PhantomData)));
        self
    }

    /// Adds the next task point, with its inverse kinematics.
    pub fn ik_point<T, const K: usize>(self, point: T) -> Self
    where
        T: InverseKinematics<N, NA, K, Params = M::Params> + 'static,
    {
        assert!(
            self.ik.is_none(),
            "{}: the cross-checks know one IK task point per spec",
            M::NAME
        );
        let mut adapter = self.point(point);
        let task = adapter.points.len() - 1;
        adapter.ik = Some(IkPoint {
            task,
            chains: Box::new(ByInverseKinematics::<T, NA, K>(PhantomData)),
        });
        adapter
    }

    /// Refuses a table that leaves task points out.
    fn complete(self) -> Self {
        let listed: Vec<&str> = self.points.iter().map(|t| t.name()).collect();
        assert_eq!(
            listed,
            M::TASK_POINTS,
            "{}: the adapter table's task points vs TASK_POINTS",
            M::NAME
        );
        self
    }

    fn point_at(&self, task: usize) -> &dyn Point<M::Params, N, NA> {
        self.points
            .get(task)
            .unwrap_or_else(|| panic!("{}: no task point {task}", M::NAME))
            .as_ref()
    }

    fn chains(&self) -> &dyn Chains<M::Params, N> {
        match &self.ik {
            Some(ik) => ik.chains.as_ref(),
            None => panic!("{} has no inverse kinematics", M::NAME),
        }
    }
}

impl<M, const N: usize, const NA: usize, const NC: usize, const NL: usize> Generated
    for Adapter<M, N, NA, NC, NL>
where
    M: Linkage<N, NA, NC, NL>,
    M::Params: 'static,
{
    fn name(&self) -> &'static str {
        M::NAME
    }
    fn n(&self) -> usize {
        N
    }
    fn na(&self) -> usize {
        NA
    }
    fn nc(&self) -> usize {
        NC
    }
    fn nl(&self) -> usize {
        NL
    }
    fn coordinates(&self) -> Vec<&'static str> {
        M::COORDINATES.to_vec()
    }
    fn joint_limits(&self) -> Vec<(f64, f64)> {
        M::JOINT_LIMITS.to_vec()
    }
    fn parameters(&self) -> Vec<(&'static str, f64)> {
        M::PARAMETERS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let value = M::parameter_value(&self.params, i)
                    .unwrap_or_else(|| panic!("{}: no value of parameter {name}", M::NAME));
                (*name, value)
            })
            .collect()
    }
    fn check_params(&self) -> Result<(), ModelError> {
        M::check(&self.params)
    }
    fn default_assembly(&self) -> Vec<Branch> {
        M::DEFAULT_ASSEMBLY.to_vec()
    }

    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        mat(&M::mass_matrix(&self.params, arr(q)))
    }
    fn coriolis_matrix(&self, q: &[f64], qd: &[f64]) -> DMatrix<f64> {
        mat(&M::coriolis_matrix(&self.params, arr(q), arr(qd)))
    }
    fn gravity_vector(&self, q: &[f64]) -> DVector<f64> {
        vecd(&M::gravity_vector(&self.params, arr(q)))
    }
    fn kinetic_energy(&self, q: &[f64], qd: &[f64]) -> f64 {
        M::kinetic_energy(&self.params, arr(q), arr(qd))
    }
    fn potential_energy(&self, q: &[f64]) -> f64 {
        M::potential_energy(&self.params, arr(q))
    }

    fn closure_residual(&self, q: &[f64]) -> DVector<f64> {
        vecd(&M::closure_residual(&self.params, arr(q)))
    }
    fn closure_jacobian(&self, q: &[f64]) -> DMatrix<f64> {
        mat(&M::closure_jacobian(&self.params, arr(q)))
    }
    fn closure_bias(&self, q: &[f64], qd: &[f64]) -> DVector<f64> {
        vecd(&M::closure_bias(&self.params, arr(q), arr(qd)))
    }
    fn passive_coordinates(&self, qa: &[f64], guess: &[f64]) -> Result<DVector<f64>, ModelError> {
        M::passive_coordinates(&self.params, arr(qa), arr(guess)).map(|q| vecd(&q))
    }
    fn passive_coordinates_in(
        &self,
        qa: &[f64],
        guess: &[f64],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError> {
        M::passive_coordinates_in(&self.params, arr(qa), arr(guess), arr(modes)).map(|q| vecd(&q))
    }
    fn parallel_measures(&self, q: &[f64]) -> DVector<f64> {
        vecd(&M::parallel_measures(&self.params, arr(q)))
    }

    fn velocity_map(&self, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        M::velocity_map(&self.params, arr(q)).map(|s| mat(&s))
    }
    fn full_velocity(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, ModelError> {
        M::full_velocity(&self.params, arr(q), arr(qd_a)).map(|v| vecd(&v))
    }
    fn acceleration_bias(&self, q: &[f64], qd_a: &[f64]) -> Result<DVector<f64>, ModelError> {
        M::acceleration_bias(&self.params, arr(q), arr(qd_a)).map(|v| vecd(&v))
    }
    fn reduced_dynamics(&self, q: &[f64], qd_a: &[f64]) -> Result<Reduced, ModelError> {
        M::reduced_dynamics(&self.params, arr(q), arr(qd_a)).map(|r| Reduced {
            mass: mat(&r.mass),
            bias: vecd(&r.bias),
            gravity: vecd(&r.gravity),
        })
    }
    fn inverse_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        M::inverse_dynamics(&self.params, arr(q), arr(qd_a), arr(qdd_a)).map(|v| vecd(&v))
    }
    fn forward_dynamics(
        &self,
        q: &[f64],
        qd_a: &[f64],
        tau: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        M::forward_dynamics(&self.params, arr(q), arr(qd_a), arr(tau)).map(|v| vecd(&v))
    }
    fn constraint_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        M::constraint_forces(&self.params, arr(q), arr(qd_a), arr(qdd_a)).map(|v| vecd(&v))
    }

    fn task_names(&self) -> Vec<&'static str> {
        M::TASK_POINTS.to_vec()
    }
    fn task_position(&self, task: usize, q: &[f64]) -> DVector<f64> {
        self.point_at(task).position(&self.params, arr(q))
    }
    fn task_jacobian(&self, task: usize, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        self.point_at(task).jacobian(&self.params, arr(q))
    }
    fn task_jdot_qd(
        &self,
        task: usize,
        q: &[f64],
        qd_a: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        self.point_at(task).jdot_qd(&self.params, arr(q), arr(qd_a))
    }
    fn task_jacobian_tree(&self, task: usize, q: &[f64]) -> DMatrix<f64> {
        self.point_at(task).jacobian_tree(&self.params, arr(q))
    }
    fn task_bias_tree(&self, task: usize, q: &[f64], qd: &[f64]) -> DVector<f64> {
        self.point_at(task).bias_tree(&self.params, arr(q), arr(qd))
    }

    fn ik(&self) -> Option<Ik> {
        self.ik.as_ref().map(|ik| {
            let default_modes = ik.chains.default_modes();
            Ik {
                task: ik.task,
                chains: default_modes.len(),
                default_modes,
            }
        })
    }
    fn inverse_kinematics(
        &self,
        target: &[f64],
        modes: &[Branch],
    ) -> Result<DVector<f64>, ModelError> {
        self.chains()
            .inverse_kinematics(&self.params, arr(target), modes)
    }
    fn serial_measures(&self, q: &[f64]) -> DVector<f64> {
        self.chains().serial_measures(&self.params, arr(q))
    }
}

/// The table of shipped modules: `spec: point TaskType, ik_point TaskType, …;` with the task
/// points in spec order, `ik_point` for the one with an inverse kinematics. Declares, per spec,
/// `fn <spec>(params) -> impl Generated` and [`SHIPPED`], every adapter at the spec defaults.
macro_rules! shipped {
    ($($m:ident: $($how:ident $point:ident),+;)+) => {
        $(
            #[doc = concat!("`generated::", stringify!($m), "` at `params`.")]
            pub fn $m(params: generated::$m::Params) -> impl Generated {
                Adapter::new(generated::$m::Model, params)
                    $(.$how(generated::$m::$point))+
                    .complete()
            }
        )+

        /// Every adapted module by spec name, at the spec defaults.
        pub const SHIPPED: &[(&str, fn() -> Box<dyn Generated>)] = &[
            $((stringify!($m), || Box::new($m(Default::default())))),+
        ];
    };
}

shipped! {
    double_pendulum: ik_point TipPoint;
    four_bar: point TipPoint;
    knee_5bar: ik_point FootPoint;
    knee_5bar_leg: ik_point FootPoint, point KneePoint;
    serial_chain_7: point TipPoint;
    slider_crank: point TipPoint;
    spatial_arm: point TipPoint;
    ur5: point Tool0Point;
}

/// The adapter of the shipped spec `name` at its defaults, if the table lists it.
pub fn by_name(name: &str) -> Option<Box<dyn Generated>> {
    SHIPPED
        .iter()
        .find(|(spec, _)| *spec == name)
        .map(|(_, adapter)| adapter())
}

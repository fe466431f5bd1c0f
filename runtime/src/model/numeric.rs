//! [`Mechanism`] over the independent numeric Lagrangian (`crosscheck::NumericModel`, built from
//! the shipped spec, never from the symbolic engine): the reference the runtime's own tests
//! check against and the baseline `knee-rehab bench` measures the generated code against.
//!
//! The numeric model has no closed-form IK or singularity measures, so this adapter computes
//! them from plain geometry: each chain is a 2R dyad whose first coordinate is an absolute
//! angle from its base and whose second is the relative elbow angle (true for both knee specs),
//! so the elbow sine is sin of that coordinate, and each loop's parallel measure is the
//! normalised determinant of its block of Φ_q. The assembly and working modes are the spec's
//! (each closure's `assembly_mode`, the `foot` task point's `working_modes`), read with it.
//! Behind the `baseline` feature.

use std::collections::BTreeMap;

use crosscheck::NumericModel;
use generated::knee_5bar_leg as leg;
use model_kernel::ModelError as KernelError;
use model_spec::AssemblyMode;

use super::linalg::normalised_det2;
use super::{
    Branch, DEVICE_N, LEG_N, LegModel, LegPlacement, Mechanism, ModelError, NA, ReducedDynamics,
    check_finite,
};

/// Where the shipped specs are: a spec that `extends` another (the leg extends the device) reads
/// its base from there.
const SPECS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../model-spec/specs");
const LEG_SPEC: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../model-spec/specs/knee_5bar_leg.toml"
));
const DEVICE_SPEC: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../model-spec/specs/knee_5bar.toml"
));

/// Where a chain's first joint sits.
#[derive(Debug, Clone, Copy)]
struct Chain {
    base: [f64; 2],
    first: f64,
    second: f64,
    /// Coordinates (model order) of the absolute first angle and the relative elbow angle.
    coordinates: (usize, usize),
}

/// The numeric model of one spec with its loop and chain layout.
#[derive(Debug, Clone)]
pub struct Numeric<const N: usize, const NC: usize, const K: usize, const NL: usize, X> {
    model: NumericModel,
    name: &'static str,
    coordinates: [&'static str; N],
    chains: [Chain; K],
    /// Per loop: its closure rows start and its two passive columns.
    loops: [(usize, [usize; 2]); NL],
    assembly: [Branch; NL],
    /// The spec's working mode of each chain to the foot.
    working: [Branch; K],
    /// Parameter names in the spec's (dependency) order.
    parameter_names: Vec<String>,
    /// What else the model was built from (the leg's runtime parameters).
    extra: X,
}

/// The device + leg (`knee_5bar_leg.toml`).
pub type NumericLeg = Numeric<LEG_N, 4, 3, 2, leg::Params>;
/// The device alone (`knee_5bar.toml`).
pub type NumericDevice = Numeric<DEVICE_N, 2, 2, 1, ()>;

fn backend(e: crosscheck::Error) -> ModelError {
    match e {
        crosscheck::Error::Singular { measure } => KernelError::Singular { measure }.into(),
        crosscheck::Error::NoConvergence { residual, .. } => {
            KernelError::NotConverged { residual }.into()
        }
        crosscheck::Error::NonFinite { .. } => KernelError::NonFinite.into(),
        crosscheck::Error::NotPositiveDefinite(_) => KernelError::Singular { measure: 0.0 }.into(),
        other => ModelError::Backend(other.to_string()),
    }
}

/// What one spec gives the numeric model: the model, the parameter names in spec order, and
/// the assembly mode of each closure and the working mode of each chain to the foot.
struct Loaded<const K: usize, const NL: usize> {
    model: NumericModel,
    parameter_names: Vec<String>,
    assembly: [Branch; NL],
    working: [Branch; K],
}

fn branch(mode: &AssemblyMode) -> Branch {
    match mode {
        AssemblyMode::Positive => Branch::Positive,
        AssemblyMode::Negative => Branch::Negative,
    }
}

/// Exactly `M` modes, or what the spec gives instead.
fn modes<const M: usize>(
    given: impl Iterator<Item = Branch>,
    what: &str,
) -> Result<[Branch; M], ModelError> {
    let v: Vec<Branch> = given.collect();
    v.as_slice().try_into().map_err(|_| {
        ModelError::Backend(format!("expected {M} {what}, the spec gives {}", v.len()))
    })
}

fn load<const K: usize, const NL: usize>(
    source: &str,
    file: &str,
    overrides: &BTreeMap<String, f64>,
) -> Result<Loaded<K, NL>, ModelError> {
    let path = std::path::Path::new(SPECS_DIR).join(file);
    let linkage = model_spec::parse_at(source, file, &path)
        .map_err(|d| ModelError::Backend(format!("{file}: {}", d.render())))?;
    let foot = linkage
        .task_points
        .iter()
        .find(|t| t.name == "foot")
        .ok_or_else(|| ModelError::Backend(format!("{file}: no task point `foot`")))?;
    Ok(Loaded {
        model: NumericModel::new(&linkage, overrides).map_err(backend)?,
        parameter_names: linkage.parameters.iter().map(|p| p.name.clone()).collect(),
        assembly: modes(
            linkage.closures.iter().map(|c| branch(&c.assembly_mode)),
            "closures",
        )?,
        working: modes(foot.working_modes.iter().map(branch), "foot working modes")?,
    })
}

fn parameter(model: &NumericModel, name: &str) -> Result<f64, ModelError> {
    model
        .parameters
        .get(name)
        .copied()
        .ok_or_else(|| ModelError::Backend(format!("spec has no parameter `{name}`")))
}

/// The device's chains of both specs: L1–L3 from A1 (Q1, Q3) and L2–L4 from A2 (Q2, Q4).
fn device_chains(model: &NumericModel) -> Result<[Chain; 2], ModelError> {
    let l = |n| parameter(model, n);
    Ok([
        Chain {
            base: [0.0, 0.0],
            first: l("L1")?,
            second: l("L3")?,
            coordinates: (0, 2),
        },
        Chain {
            base: [l("L5")?, 0.0],
            first: l("L2")?,
            second: l("L4")?,
            coordinates: (1, 3),
        },
    ])
}

impl NumericLeg {
    /// The numeric device + leg model with the given runtime parameters.
    pub fn new(leg: leg::Params) -> Result<Self, ModelError> {
        let overrides: BTreeMap<String, f64> = leg
            .named()
            .iter()
            .map(|(n, v)| ((*n).to_string(), *v))
            .collect();
        let loaded = load(LEG_SPEC, "knee_5bar_leg.toml", &overrides)?;
        let model = loaded.model;
        let [l1_l3, l2_l4] = device_chains(&model)?;
        let chains = [
            l1_l3,
            l2_l4,
            Chain {
                base: leg.hip(),
                first: leg.thigh_length,
                second: leg.shank_length,
                coordinates: (4, 5),
            },
        ];
        Ok(Self {
            model,
            name: "knee_5bar_leg",
            coordinates: ["Q1", "Q2", "Q3", "Q4", "rho1", "rho2"],
            chains,
            loops: [(0, [2, 3]), (2, [4, 5])],
            assembly: loaded.assembly,
            working: loaded.working,
            parameter_names: loaded.parameter_names,
            extra: leg,
        })
    }
}

impl NumericDevice {
    /// The numeric device model.
    pub fn new() -> Result<Self, ModelError> {
        let loaded = load(DEVICE_SPEC, "knee_5bar.toml", &BTreeMap::new())?;
        let model = loaded.model;
        let chains = device_chains(&model)?;
        Ok(Self {
            model,
            name: "knee_5bar",
            coordinates: ["Q1", "Q2", "Q3", "Q4"],
            chains,
            loops: [(0, [2, 3])],
            assembly: loaded.assembly,
            working: loaded.working,
            parameter_names: loaded.parameter_names,
            extra: (),
        })
    }
}

impl<const N: usize, const NC: usize, const K: usize, const NL: usize, X> Numeric<N, NC, K, NL, X> {
    /// The underlying numeric model.
    pub fn numeric(&self) -> &NumericModel {
        &self.model
    }

    fn array<const M: usize>(v: &[f64]) -> Result<[f64; M], ModelError> {
        if v.len() != M {
            return Err(ModelError::Backend(format!(
                "expected {M} values, got {}",
                v.len()
            )));
        }
        let out: [f64; M] = std::array::from_fn(|i| v[i]);
        check_finite(&out)?;
        Ok(out)
    }

    fn loop_block(&self, jac: &[[f64; N]; NC], l: usize) -> [[f64; 2]; 2] {
        let (row, [c0, c1]) = self.loops[l];
        [
            [jac[row][c0], jac[row][c1]],
            [jac[row + 1][c0], jac[row + 1][c1]],
        ]
    }
}

/// 2R dyad from `base` (links `a`, `b`) reaching `p` with the elbow sine's sign `mode`:
/// (absolute angle of the first link, relative angle of the second). Refused as the kernel's
/// circle intersection refuses it: coincident centres are `Singular` (measure d²), a target out
/// of reach `Unreachable` with h² = a² − e² < 0 (e: the elbow's projection on the base–target
/// line).
fn dyad(
    base: [f64; 2],
    a: f64,
    b: f64,
    p: &[f64; 2],
    mode: Branch,
) -> Result<(f64, f64), ModelError> {
    let (dx, dy) = (p[0] - base[0], p[1] - base[1]);
    let d2 = dx * dx + dy * dy;
    if d2 <= 1e-24 {
        return Err(KernelError::Singular { measure: d2 }.into());
    }
    let e = (d2 + a * a - b * b) / (2.0 * d2.sqrt());
    let h2 = a * a - e * e;
    if h2 < 0.0 {
        return Err(KernelError::Unreachable { measure: h2 }.into());
    }
    let c = ((d2 - a * a - b * b) / (2.0 * a * b)).clamp(-1.0, 1.0);
    let elbow = mode.sign() * c.acos();
    let first = dy.atan2(dx) - (b * elbow.sin()).atan2(a + b * elbow.cos());
    Ok((first, elbow))
}

impl<const N: usize, const NC: usize, const K: usize, const NL: usize, X> Mechanism<N, NC, K, NL>
    for Numeric<N, NC, K, NL, X>
{
    fn name(&self) -> &'static str {
        self.name
    }

    fn coordinates(&self) -> [&'static str; N] {
        self.coordinates
    }

    fn parameters(&self) -> Vec<(String, f64)> {
        self.parameter_names
            .iter()
            .filter_map(|n| self.model.parameters.get(n).map(|v| (n.clone(), *v)))
            .collect()
    }

    fn passive_coordinates(
        &self,
        qa: &[f64; NA],
        guess: &[f64; N],
    ) -> Result<[f64; N], ModelError> {
        check_finite(qa)?;
        check_finite(guess)?;
        let q = self.model.passive_coordinates(qa, guess).map_err(backend)?;
        let q: [f64; N] = Self::array(q.as_slice())?;
        let jac = self.closure_jacobian(&q);
        for l in 0..NL {
            let b = self.loop_block(&jac, l);
            let det = b[0][0] * b[1][1] - b[0][1] * b[1][0];
            if !self.assembly[l].holds(det) {
                return Err(ModelError::AssemblyFlipped {
                    loop_index: l,
                    determinant: det,
                });
            }
        }
        Ok(q)
    }

    fn velocity_map(&self, q: &[f64; N]) -> Result<[[f64; NA]; N], ModelError> {
        check_finite(q)?;
        let s = self.model.projection(q).map_err(backend)?;
        let out: [[f64; NA]; N] = std::array::from_fn(|i| [s[(i, 0)], s[(i, 1)]]);
        check_finite(out.as_flattened())?;
        Ok(out)
    }

    fn reduced_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError> {
        check_finite(q)?;
        check_finite(qd_a)?;
        let r = self.model.reduced_dynamics(q, qd_a).map_err(backend)?;
        let out = ReducedDynamics {
            mass: [
                [r.mass[(0, 0)], r.mass[(0, 1)]],
                [r.mass[(1, 0)], r.mass[(1, 1)]],
            ],
            bias: [r.bias[0], r.bias[1]],
            gravity: [r.gravity[0], r.gravity[1]],
        };
        check_finite(out.mass.as_flattened())?;
        check_finite(&out.bias)?;
        Ok(out)
    }

    fn inverse_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        check_finite(q)?;
        check_finite(qd_a)?;
        check_finite(qdd_a)?;
        let tau = self
            .model
            .inverse_dynamics(q, qd_a, qdd_a)
            .map_err(backend)?;
        Self::array(tau.as_slice())
    }

    fn forward_dynamics(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        check_finite(q)?;
        check_finite(qd_a)?;
        check_finite(tau)?;
        let qdd = self.model.forward_dynamics(q, qd_a, tau).map_err(backend)?;
        Self::array(qdd.as_slice())
    }

    fn constraint_forces(
        &self,
        q: &[f64; N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NC], ModelError> {
        let tau = self.inverse_dynamics(q, qd_a, qdd_a)?;
        let sol = self
            .model
            .constraint_forces(q, qd_a, &tau)
            .map_err(backend)?;
        Self::array(sol.lambda.as_slice())
    }

    fn closure_residual(&self, q: &[f64; N]) -> [f64; NC] {
        match self.model.closure_residual(q) {
            Ok(r) if r.len() == NC => std::array::from_fn(|i| r[i]),
            _ => [f64::NAN; NC],
        }
    }

    fn closure_jacobian(&self, q: &[f64; N]) -> [[f64; N]; NC] {
        match self.model.closure_jacobian(q) {
            Ok(j) if j.nrows() == NC && j.ncols() == N => {
                std::array::from_fn(|r| std::array::from_fn(|c| j[(r, c)]))
            }
            _ => [[f64::NAN; N]; NC],
        }
    }

    fn foot_position(&self, q: &[f64; N]) -> [f64; 2] {
        match self
            .model
            .task_index("foot")
            .and_then(|t| self.model.task_position(t, q))
        {
            Ok(p) => [p[0], p[1]],
            Err(_) => [f64::NAN; 2],
        }
    }

    fn foot_jacobian(&self, q: &[f64; N]) -> Result<[[f64; NA]; 2], ModelError> {
        check_finite(q)?;
        let t = self.model.task_index("foot").map_err(backend)?;
        let j = self.model.task_jacobian(t, q).map_err(backend)?;
        let out = [[j[(0, 0)], j[(0, 1)]], [j[(1, 0)], j[(1, 1)]]];
        check_finite(out.as_flattened())?;
        Ok(out)
    }

    fn foot_jdot_qd(&self, q: &[f64; N], qd_a: &[f64; NA]) -> Result<[f64; 2], ModelError> {
        check_finite(q)?;
        check_finite(qd_a)?;
        let t = self.model.task_index("foot").map_err(backend)?;
        let b = self.model.task_jdot_qd(t, q, qd_a).map_err(backend)?;
        Self::array(b.as_slice())
    }

    fn working_modes(&self) -> [Branch; K] {
        self.working
    }

    fn foot_inverse_kinematics(
        &self,
        target: &[f64; 2],
        modes: &[Branch; K],
    ) -> Result<[f64; N], ModelError> {
        check_finite(target)?;
        let mut q = [0.0; N];
        for (chain, mode) in self.chains.iter().zip(modes) {
            let (first, elbow) = dyad(chain.base, chain.first, chain.second, target, *mode)?;
            q[chain.coordinates.0] = first;
            q[chain.coordinates.1] = elbow;
        }
        // Angles wrapped into the turn centred on the middle of each joint's limits (as the
        // generated code does), so both give the same representative.
        for (k, v) in q.iter_mut().enumerate() {
            if let Some(Some((lo, hi))) = self.model.limits.get(k) {
                let centre = 0.5 * (lo + hi);
                let tau = std::f64::consts::TAU;
                *v = centre + (*v - centre + std::f64::consts::PI).rem_euclid(tau)
                    - std::f64::consts::PI;
            }
        }
        Ok(q)
    }

    fn serial_measures(&self, q: &[f64; N]) -> [f64; K] {
        std::array::from_fn(|k| q[self.chains[k].coordinates.1].sin())
    }

    fn parallel_measures(&self, q: &[f64; N]) -> [f64; NL] {
        let jac = self.closure_jacobian(q);
        std::array::from_fn(|l| normalised_det2(&self.loop_block(&jac, l)))
    }

    fn kinetic_energy(&self, q: &[f64; N], qd: &[f64; N]) -> f64 {
        self.model.kinetic_energy(q, qd).unwrap_or(f64::NAN)
    }

    fn potential_energy(&self, q: &[f64; N]) -> f64 {
        self.model.potential_energy(q).unwrap_or(f64::NAN)
    }

    /// No per-configuration state: the `*_at` calls are the calls at q (the trait's defaults).
    type Kinematics = [f64; N];

    fn kinematics(&self, q: &[f64; N]) -> Result<[f64; N], ModelError> {
        check_finite(q)?;
        Ok(*q)
    }
}

impl LegModel for NumericLeg {
    fn hip(&self) -> [f64; 2] {
        self.extra.hip()
    }

    fn leg_parameters(&self) -> &leg::Params {
        &self.extra
    }
}

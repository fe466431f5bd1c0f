//! Numeric evaluation of a model, straight from its symbolic expressions (no generated code):
//! the `model-gen eval` subcommand and a reference the generated crate can be checked against.
//!
//! Given the actuated coordinates, the passive ones are found by running the model's loop plan
//! numerically ([`assembly`]: closed-form dyads in the spec's default assembly mode, damped
//! Newton otherwise). With Φ_q = [Φ_a Φ_p] at that configuration, the velocities and the
//! reduced dynamics follow as everywhere else in the project:
//!
//! S = [I; −Φ_p⁻¹ Φ_a], q̇ = S q̇_a, Ṡ q̇_a = [0; −Φ_p⁻¹ Φ̇_q q̇],
//! M_r = Sᵀ M S, h_r = Sᵀ (M Ṡ q̇_a + C q̇ + G), G_r = Sᵀ G, τ_a = M_r q̈_a + h_r.
//!
//! Every failure (a bad count, an unknown or out-of-range parameter, a loop that cannot close, a
//! parallel singularity, a non-finite result) is an [`EvalError`] naming the cause; no NaN is
//! ever returned.
//!
//! The support code the generated modules share (circle intersection, angle wrapping, modes) is
//! `model_kernel`'s, called here too, so that this reference cannot drift from what it checks;
//! [`linalg`] is the kernel's solve and normalised determinant at sizes known only at run time.

mod assembly;
pub mod linalg;
mod reference;
#[cfg(feature = "cli")]
mod report;

use crate::mechanics::Model;
use crate::sym::{Program, SymbolId};
use model_kernel::Branch;
use model_spec::{AssemblyMode, JointType, ParamError};
use std::collections::{BTreeMap, HashMap};

pub use linalg::{Lu, Matrix, is_positive_definite};

/// Below this normalised determinant of Φ_p the mechanism counts as singular.
const SINGULAR: f64 = 1e-9;
/// Below this normalised determinant a result carries a note that it is near a singularity.
const NEAR_SINGULAR: f64 = 0.05;
/// Largest closure residual (m) a solved configuration may leave.
const CLOSURE_TOLERANCE: f64 = 1e-8;

/// Why an evaluation was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Parameter(#[from] ParamError),
    #[error("{what} needs {expected} value{} ({names}), got {got}", if *.expected == 1 { "" } else { "s" })]
    WrongCount {
        what: String,
        expected: usize,
        got: usize,
        names: String,
    },
    #[error("{what} of `{name}` is {value}: values must be finite")]
    NotFinite {
        what: String,
        name: String,
        value: f64,
    },
    #[error("{closures} cannot be assembled at {at}: {reason}")]
    Unreachable {
        /// "closure `foot`" or "closures `a`, `b`".
        closures: String,
        at: String,
        reason: String,
    },
    #[error("the mechanism is singular at {at}: {reason}")]
    Singular { at: String, reason: String },
    #[error("the {what} is not finite at {at}")]
    NonFiniteResult { what: String, at: String },
    #[error("internal error in model-gen (please report): {0}")]
    Internal(String),
}

/// A model with its parameter values fixed and its expressions compiled for evaluation.
#[derive(Debug)]
pub struct Evaluator<'m> {
    model: &'m Model,
    params: BTreeMap<String, f64>,
    param_env: HashMap<SymbolId, f64>,
    steps: Vec<assembly::Step>,
    /// Φ (NC), then Φ_q row-major (NC × N).
    constraints: Program,
    /// The closure rows dropped as dependent (`ClosureModel::dependent`), checked at assembly.
    dependent: Program,
    /// M (N × N), C (N × N), G (N), Φ̇_q q̇ (NC).
    dynamics: Program,
    /// Each task point's position (D) then tree Jacobian (D × N), in task order.
    tasks: Program,
}

/// A configuration closing every loop, with the closure Jacobian there.
#[derive(Debug, Clone)]
pub struct Assembly {
    /// All coordinates, model order.
    pub q: Vec<f64>,
    /// Φ(q).
    pub residual: Vec<f64>,
    /// Φ_q(q), NC × N.
    pub jacobian: Matrix,
    /// |normalised det Φ_p|: 1 far from a parallel singularity, 0 at one (1 without closures).
    pub transmission: f64,
    /// Passive coordinates that came out outside their joint limits.
    pub outside_limits: Vec<usize>,
}

/// A task point's position and reduced Jacobian at an evaluated state.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskValue {
    pub name: String,
    pub position: Vec<f64>,
    pub jacobian: Matrix,
}

/// The base regressor Y_b (NA × NB) at a state and the base parameters' values, in column
/// order: Y_b · values = τ_a.
#[derive(Debug, Clone, PartialEq)]
pub struct RegressorValue {
    pub rows: Vec<Vec<f64>>,
    pub names: Vec<String>,
    pub values: Vec<f64>,
}

/// What the motion's acceleration is given by, if anything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Acceleration<'a> {
    None,
    /// q̈_a: the actuator forces follow (inverse dynamics).
    Given(&'a [f64]),
    /// τ_a: the accelerations follow (forward dynamics).
    Forces(&'a [f64]),
}

/// Everything `model-gen eval` reports for one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    pub model: String,
    /// Every numeric parameter (fixed, runtime, derived) by name.
    pub params: BTreeMap<String, f64>,
    /// Coordinate names, model order (actuated first).
    pub coordinates: Vec<String>,
    pub actuated: usize,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// M_r (NA × NA).
    pub mass_matrix: Matrix,
    /// h_r = Sᵀ (M Ṡ q̇_a + C q̇ + G + τ_f), τ_f the joint friction (zero without drives).
    pub bias: Vec<f64>,
    /// G_r = Sᵀ G.
    pub gravity: Vec<f64>,
    /// The joint friction on the actuated coordinates, Sᵀ τ_f(q̇) (part of `bias`).
    pub friction: Vec<f64>,
    /// τ_f(q̇) in tree coordinates.
    pub tree_friction: Vec<f64>,
    /// τ_a = M_r q̈_a + h_r, when q̈_a was given.
    pub tau: Option<Vec<f64>>,
    /// Φ at the solved configuration.
    pub closure_residual: Vec<f64>,
    /// Tree-coordinate M (N × N), C q̇ (N) and G (N), at the full q and q̇.
    pub tree_mass_matrix: Matrix,
    pub tree_coriolis: Vec<f64>,
    pub tree_gravity: Vec<f64>,
    /// q̈_a: given (`--qdd`) or from the actuator forces (`--tau`: M_r⁻¹ (τ − h_r)).
    pub qdd: Option<Vec<f64>>,
    /// The whole tree's q̈ = S q̈_a + Ṡ q̇_a, when q̈_a is known.
    pub qdd_tree: Option<Vec<f64>>,
    /// Closure forces λ (NC), when q̈_a is known: M q̈ + C q̇ + G = [τ; 0] + Φ_qᵀ λ, the force of
    /// each cut joint on its closure's point `a`, as the generated `constraint_forces` reports.
    pub lambda: Option<Vec<f64>>,
    /// Each task point: its world position and reduced Jacobian ∂p/∂q_a = J S (D × NA).
    pub tasks: Vec<TaskValue>,
    /// See [`Assembly::transmission`].
    pub transmission: f64,
    /// The base regressor and base parameter values at this state, when asked for
    /// ([`Evaluation::with_regressor`]).
    pub regressor: Option<RegressorValue>,
    /// Things worth knowing about the state that do not make it invalid (a passive coordinate
    /// outside its limits, closeness to a singularity).
    pub notes: Vec<String>,
}

impl<'m> Evaluator<'m> {
    /// Fixes the parameters (defaults, with `overrides` applied and derived ones recomputed) and
    /// compiles the model's expressions.
    pub fn new(model: &'m Model, overrides: &BTreeMap<String, f64>) -> Result<Self, EvalError> {
        let params = model.linkage.parameter_values(overrides)?;
        let mut param_env = HashMap::new();
        for p in &model.parameters {
            let value = params.get(&p.name).copied().ok_or_else(|| {
                EvalError::Internal(format!("parameter `{}` has no value", p.name))
            })?;
            param_env.insert(p.sym, value);
        }
        let closures = &model.closures;
        let mut roots = closures.residual.clone();
        roots.extend(closures.jacobian.iter().flatten());
        let constraints = Program::new(&model.arena, &roots);
        let dependent_rows: Vec<_> = closures.dependent.iter().map(|d| d.residual).collect();
        let dependent = Program::new(&model.arena, &dependent_rows);
        let d = &model.dynamics;
        let mut roots: Vec<_> = d.mass_matrix.iter().flatten().copied().collect();
        roots.extend(d.coriolis.iter().flatten());
        roots.extend(&d.gravity);
        roots.extend(&d.friction);
        roots.extend(&closures.bias);
        let dynamics = Program::new(&model.arena, &roots);
        let mut roots = Vec::new();
        for t in &model.tasks {
            roots.extend(&t.position);
            roots.extend(t.jacobian.iter().flatten());
        }
        let tasks = Program::new(&model.arena, &roots);
        Ok(Evaluator {
            model,
            params,
            param_env,
            steps: assembly::compile(model),
            constraints,
            dependent,
            dynamics,
            tasks,
        })
    }

    pub fn model(&self) -> &Model {
        self.model
    }

    /// Every parameter value in use, by name.
    pub fn params(&self) -> &BTreeMap<String, f64> {
        &self.params
    }

    /// `Q1=0.1000, Q2=-0.2000`: the actuated state, for messages.
    pub fn describe(&self, qa: &[f64]) -> String {
        let names = self.model.coordinates.iter().filter(|c| c.actuated);
        let parts: Vec<String> = names
            .zip(qa)
            .map(|(c, v)| format!("{}={v:.4}", c.name))
            .collect();
        parts.join(", ")
    }

    /// The midpoint of each coordinate's joint limits (0 without limits), model order.
    pub fn limit_midpoints(&self) -> Vec<f64> {
        self.model
            .coordinates
            .iter()
            .map(|c| {
                self.model.linkage.joints[c.joint]
                    .limits
                    .map_or(0.0, |(lo, hi)| 0.5 * (lo + hi))
            })
            .collect()
    }

    fn check_values(
        &self,
        what: &str,
        values: &[f64],
        actuated_only: bool,
    ) -> Result<(), EvalError> {
        let coords: Vec<&str> = self
            .model
            .coordinates
            .iter()
            .filter(|c| c.actuated || !actuated_only)
            .map(|c| c.name.as_str())
            .collect();
        if values.len() != coords.len() {
            return Err(EvalError::WrongCount {
                what: what.to_string(),
                expected: coords.len(),
                got: values.len(),
                names: coords.join(", "),
            });
        }
        if let Some((name, v)) = coords.iter().zip(values).find(|(_, v)| !v.is_finite()) {
            return Err(EvalError::NotFinite {
                what: what.to_string(),
                name: name.to_string(),
                value: *v,
            });
        }
        Ok(())
    }

    fn run(
        &self,
        program: &Program,
        values: &HashMap<SymbolId, f64>,
        what: &str,
    ) -> Result<Vec<f64>, EvalError> {
        let env = |s: SymbolId| values.get(&s).or_else(|| self.param_env.get(&s)).copied();
        program
            .run(&self.model.arena, &env)
            .map_err(|e| EvalError::Internal(format!("{e} while evaluating {what}")))
    }

    fn constraint_values(&self, q: &[f64]) -> Result<(Vec<f64>, Matrix), EvalError> {
        let mut env = HashMap::new();
        for (c, v) in self.model.coordinates.iter().zip(q) {
            env.insert(c.q, *v);
        }
        let out = self.run(&self.constraints, &env, "the closure constraints")?;
        let (nc, n) = (self.model.nc(), self.model.n());
        let residual = out[..nc].to_vec();
        let jacobian = Matrix::from_rows(nc, n, out[nc..].to_vec());
        Ok((residual, jacobian))
    }

    /// Solves the passive coordinates for the actuated `qa` (model order) in the default
    /// assembly mode of every loop.
    pub fn assemble(&self, qa: &[f64]) -> Result<Assembly, EvalError> {
        self.assemble_with(qa, assembly::Seeds::All)
    }

    fn assemble_with(&self, qa: &[f64], seeds: assembly::Seeds) -> Result<Assembly, EvalError> {
        self.check_values("the actuated position", qa, true)?;
        let model = self.model;
        let na = model.na();
        let mut q = self.limit_midpoints();
        q[..na].copy_from_slice(qa);
        let mut known = HashMap::new();
        for (c, v) in model.coordinates.iter().zip(&q).take(na) {
            known.insert(c.q, *v);
        }
        let at = self.describe(qa);
        for step in &self.steps {
            step.solve(self, &mut known, &mut q, &at, seeds)?;
        }
        let (residual, jacobian) = self.constraint_values(&q)?;
        let mut env = HashMap::new();
        for (c, v) in model.coordinates.iter().zip(&q) {
            env.insert(c.q, *v);
        }
        let dependent = self.run(&self.dependent, &env, "the dependent closure rows")?;
        // A NaN residual counts as the worst (f64::max would skip it).
        let worst = residual.iter().chain(&dependent).fold(0.0f64, |m, r| {
            if r.is_nan() {
                f64::INFINITY
            } else {
                m.max(r.abs())
            }
        });
        if worst > CLOSURE_TOLERANCE {
            return Err(EvalError::Internal(format!(
                "the loop solve left a closure residual of {worst:e} at {at}"
            )));
        }
        let transmission = jacobian
            .columns(na, model.n())
            .normalized_determinant()
            .abs();
        let outside_limits = (na..model.n())
            .filter(|i| {
                model.linkage.joints[model.coordinates[*i].joint]
                    .limits
                    .is_some_and(|(lo, hi)| q[*i] < lo || q[*i] > hi)
            })
            .collect();
        Ok(Assembly {
            q,
            residual,
            jacobian,
            transmission,
            outside_limits,
        })
    }

    /// Evaluates the reduced dynamics at the actuated position `qa` and velocity `qda` (and the
    /// actuator forces for the acceleration `qdda`, when given).
    pub fn evaluate(
        &self,
        qa: &[f64],
        qda: &[f64],
        qdda: Option<&[f64]>,
    ) -> Result<Evaluation, EvalError> {
        let acceleration = match qdda {
            Some(a) => Acceleration::Given(a),
            None => Acceleration::None,
        };
        self.evaluate_with(qa, qda, acceleration)
    }

    /// [`Evaluator::evaluate`], with the acceleration given either way (see [`Acceleration`]).
    pub fn evaluate_with(
        &self,
        qa: &[f64],
        qda: &[f64],
        acceleration: Acceleration,
    ) -> Result<Evaluation, EvalError> {
        self.check_values("the actuated velocity", qda, true)?;
        match acceleration {
            Acceleration::Given(a) => self.check_values("the actuated acceleration", a, true)?,
            Acceleration::Forces(t) => self.check_values("the actuator force", t, true)?,
            Acceleration::None => {}
        }
        let asm = self.assemble(qa)?;
        let at = self.describe(qa);
        let model = self.model;
        let (n, na, nc) = (model.n(), model.na(), model.nc());
        // S = [I; −Φ_p⁻¹ Φ_a]
        let passive = if nc > 0 {
            if asm.transmission < SINGULAR {
                return Err(EvalError::Singular {
                    at,
                    reason: format!(
                        "the passive constraint Jacobian Φ_p is singular (normalised determinant {:.1e}): a parallel singularity, where the actuators lose control of the passive joints",
                        asm.transmission
                    ),
                });
            }
            let phi_p = asm.jacobian.columns(na, n);
            Some(Lu::factor(&phi_p).ok_or_else(|| EvalError::Singular {
                at: at.clone(),
                reason: "the passive constraint Jacobian Φ_p has a zero pivot".into(),
            })?)
        } else {
            None
        };
        let mut s = Matrix::zeros(n, na);
        for i in 0..na {
            s[(i, i)] = 1.0;
        }
        if let Some(lu) = &passive {
            let x = lu.solve_matrix(&asm.jacobian.columns(0, na));
            for r in 0..nc {
                for c in 0..na {
                    s[(na + r, c)] = -x[(r, c)];
                }
            }
        }
        let qd = s.mul_vec(qda);
        let mut env = HashMap::new();
        for (i, c) in model.coordinates.iter().enumerate() {
            env.insert(c.q, asm.q[i]);
            env.insert(c.qd, qd[i]);
        }
        let out = self.run(&self.dynamics, &env, "the dynamics")?;
        let mass = Matrix::from_rows(n, n, out[..n * n].to_vec());
        let coriolis = Matrix::from_rows(n, n, out[n * n..2 * n * n].to_vec());
        let gravity = out[2 * n * n..2 * n * n + n].to_vec();
        let friction_tree = out[2 * n * n + n..2 * n * n + 2 * n].to_vec();
        let bias = &out[2 * n * n + 2 * n..];
        // Ṡ q̇_a: zero in the actuated rows; Φ_p (Ṡ q̇_a)_p = −Φ̇_q q̇ below.
        let mut sdot_qd = vec![0.0; n];
        if let Some(lu) = &passive {
            let neg: Vec<f64> = bias.iter().map(|b| -b).collect();
            sdot_qd[na..].copy_from_slice(&lu.solve(&neg));
        }
        let st = s.transpose();
        let mass_r = st.mul(&mass).mul(&s);
        let m_sdot = mass.mul_vec(&sdot_qd);
        let c_qd = coriolis.mul_vec(&qd);
        let full: Vec<f64> = (0..n)
            .map(|i| m_sdot[i] + c_qd[i] + gravity[i] + friction_tree[i])
            .collect();
        let h_r = st.mul_vec(&full);
        let g_r = st.mul_vec(&gravity);
        let friction = st.mul_vec(&friction_tree);
        let (qdda, tau): (Option<Vec<f64>>, Option<Vec<f64>>) = match acceleration {
            Acceleration::None => (None, None),
            Acceleration::Given(a) => {
                let m_a = mass_r.mul_vec(a);
                let tau = m_a.iter().zip(&h_r).map(|(x, h)| x + h).collect();
                (Some(a.to_vec()), Some(tau))
            }
            Acceleration::Forces(t) => {
                let lu = Lu::factor(&mass_r).ok_or_else(|| EvalError::Singular {
                    at: at.clone(),
                    reason: "the reduced mass matrix M_r has a zero pivot".into(),
                })?;
                let rhs: Vec<f64> = t.iter().zip(&h_r).map(|(x, h)| x - h).collect();
                (Some(lu.solve(&rhs)), Some(t.to_vec()))
            }
        };
        // With q̈_a: the tree's q̈ and the closure forces from the passive rows,
        // Φ_pᵀ λ = (M q̈ + C q̇ + G)_p.
        let qdd_tree: Option<Vec<f64>> = qdda.as_ref().map(|a| {
            let sa = s.mul_vec(a);
            (0..n).map(|i| sa[i] + sdot_qd[i]).collect()
        });
        // Φ_p was factored for S above; its transpose solve needs no second factorisation.
        let lambda = match (&qdd_tree, &passive) {
            (Some(qdd), Some(lu)) => {
                let mq = mass.mul_vec(qdd);
                let rows: Vec<f64> = (na..n)
                    .map(|i| mq[i] + c_qd[i] + gravity[i] + friction_tree[i])
                    .collect();
                Some(lu.solve_transposed(&rows))
            }
            (Some(_), None) => Some(Vec::new()),
            (None, _) => None,
        };
        let task_out = self.run(&self.tasks, &env, "the task points")?;
        let mut tasks = Vec::new();
        let mut at_value = 0;
        for t in &model.tasks {
            let d = t.position.len();
            let position = task_out[at_value..at_value + d].to_vec();
            at_value += d;
            let tree = Matrix::from_rows(d, n, task_out[at_value..at_value + d * n].to_vec());
            at_value += d * n;
            tasks.push(TaskValue {
                name: t.name.clone(),
                position,
                jacobian: tree.mul(&s),
            });
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (what, ok) in [
            ("passive velocity", finite(&qd)),
            ("mass matrix", mass_r.is_finite()),
            ("bias h", finite(&h_r)),
            ("gravity term", finite(&g_r)),
            ("actuator force", tau.as_deref().is_none_or(finite)),
            ("acceleration", qdd_tree.as_deref().is_none_or(finite)),
            ("closure force", lambda.as_deref().is_none_or(finite)),
            (
                "task point",
                tasks
                    .iter()
                    .all(|t| finite(&t.position) && t.jacobian.is_finite()),
            ),
        ] {
            if !ok {
                return Err(EvalError::NonFiniteResult {
                    what: what.into(),
                    at,
                });
            }
        }
        let mut notes = Vec::new();
        for (i, c) in model.coordinates.iter().enumerate().take(na) {
            if let Some((lo, hi)) = model.linkage.joints[c.joint].limits
                && (asm.q[i] < lo || asm.q[i] > hi)
            {
                notes.push(format!(
                    "actuated coordinate `{}` = {:.4} is outside its limits [{lo}, {hi}]",
                    c.name, asm.q[i]
                ));
            }
        }
        for i in &asm.outside_limits {
            let c = &model.coordinates[*i];
            if let Some((lo, hi)) = model.linkage.joints[c.joint].limits {
                notes.push(format!(
                    "passive coordinate `{}` = {:.4} is outside its limits [{lo}, {hi}] in this assembly mode",
                    c.name, asm.q[*i]
                ));
            }
        }
        if nc > 0 && asm.transmission < NEAR_SINGULAR {
            notes.push(format!(
                "close to a parallel singularity (normalised det Φ_p = {:.3})",
                asm.transmission
            ));
        }
        Ok(Evaluation {
            model: model.linkage.name.clone(),
            params: self.params.clone(),
            coordinates: model.coordinates.iter().map(|c| c.name.clone()).collect(),
            actuated: na,
            q: asm.q,
            qd,
            mass_matrix: mass_r,
            bias: h_r,
            gravity: g_r,
            friction,
            tree_friction: friction_tree,
            tau,
            closure_residual: asm.residual,
            transmission: asm.transmission,
            tree_mass_matrix: mass,
            tree_coriolis: c_qd,
            tree_gravity: gravity,
            qdd: qdda,
            qdd_tree,
            lambda,
            tasks,
            regressor: None,
            notes,
        })
    }

    /// `evaluation` with the base regressor at its state (at its q̈_a, or q̈_a = 0 when none
    /// was known) and the base values under this evaluator's parameters.
    pub fn with_regressor(&self, mut evaluation: Evaluation) -> Result<Evaluation, EvalError> {
        let model = self.model;
        let base = crate::identify::BaseParameters::find(model)
            .map_err(|e| EvalError::Internal(e.to_string()))?;
        let na = model.na();
        let qdda = evaluation.qdd.clone().unwrap_or_else(|| vec![0.0; na]);
        let qa = &evaluation.q[..na];
        // q̇_a is the leading part of q̇ (S has the identity on the actuated rows).
        let qda = &evaluation.qd[..na];
        let (rows, values) = crate::identify::evaluate(model, &base, self, qa, qda, &qdda)
            .map_err(|reason| EvalError::Singular {
                at: self.describe(qa),
                reason,
            })?;
        if rows.iter().flatten().chain(&values).any(|v| !v.is_finite()) {
            return Err(EvalError::NonFiniteResult {
                what: "regressor".into(),
                at: self.describe(qa),
            });
        }
        evaluation.regressor = Some(RegressorValue {
            rows,
            names: base.parameters.iter().map(|b| b.name.clone()).collect(),
            values,
        });
        Ok(evaluation)
    }

    /// Whether coordinate `i` is an angle (wrapped) rather than a length.
    fn is_angle(&self, i: usize) -> bool {
        self.model.linkage.joints[self.model.coordinates[i].joint].joint_type == JointType::Revolute
    }
}

/// The kernel's branch for a spec's assembly or working mode: both are the sign of the same
/// determinant, so the evaluators pick a dyad's side (`Branch::dyad_side`) and check a Newton
/// result's mode exactly as the generated code does.
pub fn branch(mode: AssemblyMode) -> Branch {
    match mode {
        AssemblyMode::Positive => Branch::Positive,
        AssemblyMode::Negative => Branch::Negative,
    }
}

#[cfg(test)]
mod tests;

//! The report's formulas evaluated in f64: single formulas at a state, and the recipes the
//! report prints (the circle intersection and Newton solve of the loops, the inverse
//! kinematics, S = [I; −Φ_p⁻¹Φ_a], the reduced dynamics, the constraint forces) run on the
//! printed expressions. Used for the reference pose and its numbers in the report, and by the
//! tests that hold every printed formula to the generated code.
//!
//! The recipes run on the generated code's own support code, so that a printed number is the
//! generated code's number: `model_kernel`'s circle intersection, angle wrapping, modes and
//! Newton constants, and its solve and normalised determinant at run-time sizes
//! ([`crate::eval::linalg`]). The kernel's errors are located here: [`SolveError`] names the loop,
//! chain or matrix that failed.

use super::content::{HalfAnglePart, IkRecipe, LoopRecipe, Quantity, Report};
use crate::eval::branch;
use crate::eval::linalg::{self, Matrix};
use crate::sym::{EvalError, ExprId, Program, SymbolId, SymbolKind};
use model_kernel::{ModelError, NEWTON_ACCEPT, NEWTON_ITERATIONS, NEWTON_TOLERANCE, wrap_angle};
use std::collections::HashMap;

/// Why a recipe produced no result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("{0}")]
    Eval(#[from] EvalError),
    #[error("a formula the recipe needs is not in the report ({0})")]
    Missing(String),
    #[error("the circles of {what} do not intersect (r1² − a² = {measure:.3e})")]
    Unreachable { what: String, measure: f64 },
    #[error("the circle centres of {what} coincide")]
    Coincident { what: String },
    #[error("{what} is singular")]
    Singular { what: String },
    #[error("the Newton solve of {what} did not converge (residual {residual:.3e})")]
    NotConverged { what: String, residual: f64 },
    #[error("{what} has a non-finite value")]
    NonFinite { what: String },
    #[error("the Newton solve of {what} landed in the other assembly mode (measure {measure:.3e})")]
    WrongAssembly { what: String, measure: f64 },
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), SolveError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(SolveError::Dimension {
            what,
            expected,
            got: v.len(),
        })
    }
}

impl SolveError {
    /// A kernel error, located at `what`. A circle intersection's `Singular` is not this: it
    /// means coincident centres ([`circle_intersection`]).
    fn located(error: ModelError, what: String) -> SolveError {
        match error {
            ModelError::Unreachable { measure } => SolveError::Unreachable { what, measure },
            ModelError::Singular { .. } => SolveError::Singular { what },
            ModelError::NotConverged { residual } => SolveError::NotConverged { what, residual },
            ModelError::WrongAssembly { measure } => SolveError::WrongAssembly { what, measure },
            // The recipes pass the kernel no runtime parameters: only a non-finite value here.
            ModelError::NonFinite | ModelError::ParameterOutOfRange { .. } => {
                SolveError::NonFinite { what }
            }
        }
    }
}

/// The circle intersection the report prints, X = C1 + (a D + h R90 D)/d with h of sign
/// `side`: the kernel's, with coincident centres named as such.
fn circle_intersection(
    c1: [f64; 2],
    c2: [f64; 2],
    r1_sq: f64,
    r2_sq: f64,
    side: f64,
    what: String,
) -> Result<[f64; 2], SolveError> {
    model_kernel::circle_intersection(c1, c2, r1_sq, r2_sq, side).map_err(|e| match e {
        ModelError::Singular { .. } => SolveError::Coincident { what },
        e => SolveError::located(e, what),
    })
}

/// What [`SolveError`] names when Φ_p cannot be factorised.
const PASSIVE_JACOBIAN: &str = "the passive constraint Jacobian";

/// Solves `a x = b` (each column of `b`, `cols` of them) as the kernel's `solve` does, for the
/// nested rows the report's results are kept in.
fn solve(
    a: &[Vec<f64>],
    b: &[Vec<f64>],
    cols: usize,
    what: &str,
) -> Result<Vec<Vec<f64>>, SolveError> {
    let a = Matrix::from_nested(a.len(), a);
    let x = linalg::solve(&a, &Matrix::from_nested(cols, b))
        .map_err(|e| SolveError::located(e, what.into()))?;
    Ok(x.to_nested())
}

/// The reduced dynamics at a state, from the printed M, C, G and Φ_q.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduced {
    /// S (N × NA).
    pub velocity_map: Vec<Vec<f64>>,
    /// M_r = SᵀMS.
    pub mass: Vec<Vec<f64>>,
    /// h_r = Sᵀ(M Ṡq̇_a + C q̇ + G).
    pub bias: Vec<f64>,
    /// G_r = SᵀG.
    pub gravity: Vec<f64>,
    /// q̇ = S q̇_a.
    pub qd: Vec<f64>,
    /// Ṡ q̇_a.
    pub sqd: Vec<f64>,
}

/// Evaluates a report's formulas at given parameter values.
pub struct Evaluator<'r> {
    report: &'r Report,
    params: HashMap<SymbolId, f64>,
}

impl<'r> Evaluator<'r> {
    /// At the parameter values of the report (runtime parameters at their defaults).
    pub fn new(report: &'r Report) -> Evaluator<'r> {
        let params = report
            .model
            .parameters
            .iter()
            .filter_map(|p| report.values.get(&p.name).map(|v| (p.sym, *v)))
            .collect();
        Evaluator { report, params }
    }

    pub fn report(&self) -> &Report {
        self.report
    }

    /// Evaluates `exprs` at coordinates `q`, velocities `qd` and extra symbol values.
    pub fn eval_many(
        &self,
        exprs: &[ExprId],
        q: &[f64],
        qd: &[f64],
        extra: &HashMap<SymbolId, f64>,
    ) -> Result<Vec<f64>, EvalError> {
        let arena = &self.report.model.arena;
        let env = |s: SymbolId| -> Option<f64> {
            match arena.symbol(s).kind {
                SymbolKind::Coordinate(i) => q.get(i).copied(),
                SymbolKind::Velocity(i) => qd.get(i).copied(),
                SymbolKind::Parameter => self.params.get(&s).copied(),
                SymbolKind::Acceleration(_) | SymbolKind::Other => extra.get(&s).copied(),
            }
        };
        Program::new(arena, exprs).run(arena, &env)
    }

    /// The printed formula of `quantity` at (q, q̇).
    pub fn formula(&self, quantity: Quantity, q: &[f64], qd: &[f64]) -> Result<f64, SolveError> {
        let e = self.need(quantity)?;
        Ok(self.eval_many(&[e], q, qd, &HashMap::new())?[0])
    }

    fn need(&self, quantity: Quantity) -> Result<ExprId, SolveError> {
        self.report
            .expr(quantity)
            .ok_or_else(|| SolveError::Missing(format!("{quantity:?}")))
    }

    fn values(
        &self,
        qs: &[Quantity],
        q: &[f64],
        extra: &HashMap<SymbolId, f64>,
    ) -> Result<Vec<f64>, SolveError> {
        let es: Vec<ExprId> = qs.iter().map(|x| self.need(*x)).collect::<Result<_, _>>()?;
        Ok(self.eval_many(&es, q, &[], extra)?)
    }

    /// Forward kinematics of the loops, by the printed recipe, in the spec's assembly modes:
    /// every coordinate from the actuated ones (`guess` seeds Newton steps).
    pub fn passive_coordinates(&self, qa: &[f64], guess: &[f64]) -> Result<Vec<f64>, SolveError> {
        let model = &self.report.model;
        let na = model.na();
        check_len("actuated coordinates", qa, na)?;
        check_len("guess", guess, model.n())?;
        let mut q: Vec<f64> = guess.to_vec();
        q.resize(model.n(), 0.0);
        q[..na].copy_from_slice(&qa[..na]);
        for (step, recipe) in self.report.loops.iter().enumerate() {
            match recipe {
                LoopRecipe::Dyad {
                    closure,
                    unknowns,
                    point,
                    sign,
                    ..
                } => {
                    let what = format!("loop `{}`", model.linkage.closures[*closure].name);
                    let v = self.values(
                        &[
                            Quantity::LoopCentre {
                                step,
                                centre: 0,
                                axis: 0,
                            },
                            Quantity::LoopCentre {
                                step,
                                centre: 0,
                                axis: 1,
                            },
                            Quantity::LoopCentre {
                                step,
                                centre: 1,
                                axis: 0,
                            },
                            Quantity::LoopCentre {
                                step,
                                centre: 1,
                                axis: 1,
                            },
                            Quantity::LoopRadiusSq { step, centre: 0 },
                            Quantity::LoopRadiusSq { step, centre: 1 },
                        ],
                        &q,
                        &HashMap::new(),
                    )?;
                    let x =
                        circle_intersection([v[0], v[1]], [v[2], v[3]], v[4], v[5], *sign, what)?;
                    let mut extra: HashMap<SymbolId, f64> = HashMap::new();
                    extra.insert(point[0], x[0]);
                    extra.insert(point[1], x[1]);
                    // The angles in order: the second may use the first.
                    for (k, u) in unknowns.iter().enumerate() {
                        let a =
                            self.values(&[Quantity::LoopAngle { step, unknown: k }], &q, &extra)?
                                [0];
                        q[*u] = wrap_angle(a, self.report.limit_midpoint(*u));
                    }
                }
                LoopRecipe::Newton {
                    rows,
                    unknowns,
                    closures,
                } => {
                    let names: Vec<&str> = closures
                        .iter()
                        .map(|c| model.linkage.closures[*c].name.as_str())
                        .collect();
                    let what = format!("loops {}", names.join(", "));
                    let mut norm = f64::INFINITY;
                    for _ in 0..NEWTON_ITERATIONS {
                        let mut qs: Vec<Quantity> = rows
                            .iter()
                            .map(|r| Quantity::ClosureResidual { row: *r })
                            .collect();
                        for r in rows {
                            for u in unknowns {
                                qs.push(Quantity::ClosureJacobian { row: *r, col: *u });
                            }
                        }
                        let v = self.values(&qs, &q, &HashMap::new())?;
                        let k = rows.len();
                        norm = model_kernel::norm(&v[..k]);
                        if !norm.is_finite() {
                            return Err(SolveError::NonFinite { what });
                        }
                        if norm < NEWTON_TOLERANCE {
                            break;
                        }
                        let jac = Matrix::from_rows(k, k, v[k..].to_vec());
                        let rhs = Matrix::from_rows(k, 1, v[..k].to_vec());
                        let step = linalg::solve(&jac, &rhs).map_err(|e| {
                            SolveError::located(e, format!("the Newton Jacobian of {what}"))
                        })?;
                        for (i, u) in unknowns.iter().enumerate() {
                            q[*u] -= step.data[i];
                        }
                    }
                    // Never NaN: the loop refused a non-finite norm.
                    if norm >= NEWTON_ACCEPT {
                        return Err(SolveError::NotConverged {
                            what,
                            residual: norm,
                        });
                    }
                    // Newton keeps the guess's branch: a single loop must land in its
                    // assembly mode (the sign of det ∂Φ/∂u over the unknowns in this order).
                    if let [_] = closures.as_slice() {
                        let wanted = branch(model.loops[step].assembly_mode());
                        let qs: Vec<Quantity> = rows
                            .iter()
                            .flat_map(|r| {
                                unknowns
                                    .iter()
                                    .map(move |u| Quantity::ClosureJacobian { row: *r, col: *u })
                            })
                            .collect();
                        let v = self.values(&qs, &q, &HashMap::new())?;
                        let k = unknowns.len();
                        let measure = Matrix::from_rows(k, k, v).normalized_determinant();
                        if !wanted.holds(measure) {
                            return Err(SolveError::WrongAssembly { what, measure });
                        }
                    }
                }
            }
        }
        if q.iter().all(|v| v.is_finite()) {
            Ok(q)
        } else {
            Err(SolveError::NonFinite {
                what: "the loop solve".into(),
            })
        }
    }

    /// Inverse kinematics of task point `task` by the printed recipe, in the default working
    /// modes: every coordinate from the target.
    pub fn inverse_kinematics(
        &self,
        task: usize,
        target: [f64; 2],
    ) -> Result<Vec<f64>, SolveError> {
        let chains = self.chains(task)?;
        let model = &self.report.model;
        let mut q = vec![0.0; model.n()];
        let mut extra: HashMap<SymbolId, f64> = HashMap::new();
        extra.insert(self.report.targets[task][0], target[0]);
        extra.insert(self.report.targets[task][1], target[1]);
        for (c, chain) in chains.iter().enumerate() {
            let v = self.values(
                &[
                    Quantity::IkCentre {
                        task,
                        chain: c,
                        axis: 0,
                    },
                    Quantity::IkCentre {
                        task,
                        chain: c,
                        axis: 1,
                    },
                    Quantity::IkRadiusSq {
                        task,
                        chain: c,
                        centre: 0,
                    },
                    Quantity::IkRadiusSq {
                        task,
                        chain: c,
                        centre: 1,
                    },
                ],
                &q,
                &extra,
            )?;
            let what = format!("the chain through `{}`", chain.body);
            let x = circle_intersection([v[0], v[1]], target, v[2], v[3], chain.sign, what)?;
            extra.insert(chain.point[0], x[0]);
            extra.insert(chain.point[1], x[1]);
            for (k, u) in chain.unknowns.iter().enumerate() {
                let a = self.values(
                    &[Quantity::IkAngle {
                        task,
                        chain: c,
                        unknown: k,
                    }],
                    &q,
                    &extra,
                )?[0];
                q[*u] = wrap_angle(a, self.report.limit_midpoint(*u));
            }
        }
        Ok(q)
    }

    /// The half-angle form of chain `chain`'s proximal angle, 2 tan⁻¹(u_c / v_c) + offset, wrapped.
    pub fn half_angle(
        &self,
        task: usize,
        chain: usize,
        target: [f64; 2],
    ) -> Result<f64, SolveError> {
        let recipe = self
            .chains(task)?
            .get(chain)
            .ok_or_else(|| SolveError::Missing(format!("chain {chain} of task {task}")))?;
        let mut extra: HashMap<SymbolId, f64> = HashMap::new();
        extra.insert(self.report.targets[task][0], target[0]);
        extra.insert(self.report.targets[task][1], target[1]);
        let v = self.values(
            &[
                Quantity::HalfAngle {
                    task,
                    chain,
                    part: HalfAnglePart::Numerator,
                },
                Quantity::HalfAngle {
                    task,
                    chain,
                    part: HalfAnglePart::Denominator,
                },
                Quantity::HalfAngle {
                    task,
                    chain,
                    part: HalfAnglePart::Offset,
                },
            ],
            &vec![0.0; self.report.model.n()],
            &extra,
        )?;
        let angle = 2.0 * (v[0] / v[1]).atan() + v[2];
        Ok(wrap_angle(
            angle,
            self.report.limit_midpoint(recipe.unknowns[0]),
        ))
    }

    fn chains(&self, task: usize) -> Result<&[IkRecipe], SolveError> {
        self.report
            .ik
            .get(task)
            .and_then(|c| c.as_deref())
            .ok_or_else(|| SolveError::Missing(format!("inverse kinematics of task {task}")))
    }

    /// Φ_q at q, from the printed entries.
    pub fn closure_jacobian(&self, q: &[f64]) -> Result<Vec<Vec<f64>>, SolveError> {
        let (n, nc) = (self.report.model.n(), self.report.model.nc());
        let qs: Vec<Quantity> = (0..nc)
            .flat_map(|row| (0..n).map(move |col| Quantity::ClosureJacobian { row, col }))
            .collect();
        let v = self.values(&qs, q, &HashMap::new())?;
        Ok((0..nc).map(|r| v[r * n..(r + 1) * n].to_vec()).collect())
    }

    /// M at q (the printed upper triangle, mirrored).
    pub fn mass_matrix(&self, q: &[f64]) -> Result<Vec<Vec<f64>>, SolveError> {
        let n = self.report.model.n();
        // The report prints the upper triangle; M is symmetric.
        let m: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        let (row, col) = (i.min(j), i.max(j));
                        self.formula(Quantity::MassMatrix { row, col }, q, &[])
                    })
                    .collect::<Result<Vec<f64>, SolveError>>()
            })
            .collect::<Result<_, _>>()?;
        Ok(m)
    }

    /// The reduced dynamics at (q, q̇_a) by the definitions the report prints.
    pub fn reduced(&self, q: &[f64], qd_a: &[f64]) -> Result<Reduced, SolveError> {
        let model = &self.report.model;
        let (n, na) = (model.n(), model.na());
        check_len("coordinates", q, n)?;
        check_len("actuated velocities", qd_a, na)?;
        let jac = self.closure_jacobian(q)?;
        let passive: Vec<Vec<f64>> = jac.iter().map(|r| r[na..].to_vec()).collect();
        let minus_active: Vec<Vec<f64>> = jac
            .iter()
            .map(|r| r[..na].iter().map(|v| -v).collect())
            .collect();
        let mut s = vec![vec![0.0; na]; n];
        for (i, row) in s.iter_mut().enumerate().take(na) {
            row[i] = 1.0;
        }
        if n > na {
            let x = solve(&passive, &minus_active, na, PASSIVE_JACOBIAN)?;
            s[na..].clone_from_slice(&x);
        }
        let qd: Vec<f64> = (0..n)
            .map(|i| (0..na).map(|j| s[i][j] * qd_a[j]).sum())
            .collect();
        let mut sqd = vec![0.0; n];
        if n > na {
            let bias: Vec<Vec<f64>> = (0..model.nc())
                .map(|r| {
                    self.formula(Quantity::ClosureBias { row: r }, q, &qd)
                        .map(|v| vec![-v])
                })
                .collect::<Result<_, _>>()?;
            let x = solve(&passive, &bias, 1, PASSIVE_JACOBIAN)?;
            for i in 0..n - na {
                sqd[na + i] = x[i][0];
            }
        }
        let m = self.mass_matrix(q)?;
        let mut tree_bias = vec![0.0; n];
        let mut g = vec![0.0; n];
        for i in 0..n {
            g[i] = self.formula(Quantity::Gravity { row: i }, q, &qd)?;
            let cq = self.formula(Quantity::CoriolisForce { row: i }, q, &qd)?;
            let msqd: f64 = (0..n).map(|k| m[i][k] * sqd[k]).sum();
            tree_bias[i] = msqd + cq + g[i];
        }
        let mut mass = vec![vec![0.0; na]; na];
        let mut bias = vec![0.0; na];
        let mut gravity = vec![0.0; na];
        for a in 0..na {
            for b in 0..na {
                mass[a][b] = (0..n)
                    .map(|i| (0..n).map(|k| s[i][a] * m[i][k] * s[k][b]).sum::<f64>())
                    .sum();
            }
            bias[a] = (0..n).map(|k| s[k][a] * tree_bias[k]).sum();
            gravity[a] = (0..n).map(|k| s[k][a] * g[k]).sum();
        }
        Ok(Reduced {
            velocity_map: s,
            mass,
            bias,
            gravity,
            qd,
            sqd,
        })
    }

    /// λ from Φ_pᵀ λ = (M q̈ + C q̇ + G)_p with q̈ = S q̈_a + Ṡ q̇_a.
    pub fn constraint_forces(
        &self,
        q: &[f64],
        qd_a: &[f64],
        qdd_a: &[f64],
    ) -> Result<Vec<f64>, SolveError> {
        let model = &self.report.model;
        let (n, na) = (model.n(), model.na());
        check_len("actuated accelerations", qdd_a, na)?;
        let r = self.reduced(q, qd_a)?;
        let qdd: Vec<f64> = (0..n)
            .map(|i| {
                (0..na)
                    .map(|j| r.velocity_map[i][j] * qdd_a[j])
                    .sum::<f64>()
                    + r.sqd[i]
            })
            .collect();
        let m = self.mass_matrix(q)?;
        let jac = self.closure_jacobian(q)?;
        let transposed: Vec<Vec<f64>> = (na..n)
            .map(|i| jac.iter().map(|row| row[i]).collect())
            .collect();
        let rhs: Vec<Vec<f64>> = (na..n)
            .map(|i| {
                let mq: f64 = (0..n).map(|k| m[i][k] * qdd[k]).sum();
                let cq = self.formula(Quantity::CoriolisForce { row: i }, q, &r.qd)?;
                let g = self.formula(Quantity::Gravity { row: i }, q, &r.qd)?;
                Ok(vec![mq + cq + g])
            })
            .collect::<Result<_, SolveError>>()?;
        let x = solve(&transposed, &rhs, 1, PASSIVE_JACOBIAN)?;
        Ok(x.into_iter().map(|v| v[0]).collect())
    }

    /// The reference pose: actuated coordinates at their limit midpoints, the loops solved by
    /// the printed recipe in the spec's assembly modes from the midpoints of the others.
    pub fn reference_pose(&self) -> Result<Vec<f64>, SolveError> {
        let n = self.report.model.n();
        let mid: Vec<f64> = (0..n).map(|i| self.report.limit_midpoint(i)).collect();
        self.passive_coordinates(&mid[..self.report.model.na()], &mid)
    }
}

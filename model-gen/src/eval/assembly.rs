//! The loop plan run numerically: each step of [`Model::loops`] finds the passive coordinates it
//! owns from the ones already known.
//!
//! A dyad is a circle intersection (mechanics/dyad.rs), computed by the generated code's own
//! `model_kernel::circle_intersection`: with D = C2 − C1, d = |D|, a = (r1² − r2² + d²) / 2d and
//! h = ±√(r1² − a²), X = C1 + (a D + h R90 D) / d. The side is the closure's assembly mode
//! through `Branch::dyad_side`: h > 0 gives det > 0 of the loop's passive Jacobian (in model
//! order) exactly when the dyad's `positive_is_plus` says so. When r1² − a² < 0 the two circles
//! miss each other and the message says by how much. Angles are wrapped by the kernel's
//! `wrap_angle` to (m − π, m + π] around their joint limits' midpoint m (0 without limits).
//!
//! A Newton step iterates on the step's residual and Jacobian from the limits' midpoints, with
//! the step halved until the residual decreases. A single-loop step must land in the loop's
//! assembly mode (the sign of the determinant of its Jacobian, columns in model order); other
//! starting guesses (angles turned by ±π/2, π, then seeds spread over the limit box) are tried
//! when it does not, and a solution within the joint limits is preferred (one outside them is
//! returned only when none is found inside, and the evaluation's notes say so). A coupled group
//! of loops lands in the product of its loops' modes (`LoopSolve::assembly_mode`).

use super::{EvalError, Evaluator, Lu, Matrix, branch};
use crate::mechanics::{Dyad, DyadShape, LoopSolve, Model};
use crate::sym::{Program, SymbolId};
use model_kernel::{ModelError, circle_intersection, wrap_angle};
use model_spec::AssemblyMode;
use std::collections::HashMap;
use std::f64::consts::{FRAC_PI_2, PI};

/// Seeds spread over the limit box, after the guesses around the midpoints.
const SPREAD_SEEDS: usize = 48;

/// How hard a Newton step searches for its solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Seeds {
    /// The guesses around the limits' midpoints, then [`SPREAD_SEEDS`] over the limit box.
    All,
    /// The guesses around the midpoints only: a prefix of [`Seeds::All`]'s list, so a solution
    /// found in the limits and the mode is the one [`Seeds::All`] returns too (the reference
    /// search scores hundreds of candidates this way; a candidate it misses is only not scored).
    Near,
}

/// Bases of the Halton sequence, one per unknown (cycled beyond).
const PRIMES: [usize; 8] = [2, 3, 5, 7, 11, 13, 17, 19];

/// The `i`-th element of the van der Corput sequence in base `b`, in (0, 1).
fn halton(mut i: usize, b: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

/// Newton iterations per starting guess.
const MAX_ITERATIONS: usize = 100;
/// Step halvings before a Newton start counts as stalled.
const MAX_HALVINGS: usize = 40;
/// A Newton start that has not halved its residual over this many iterations is abandoned for
/// the next: damped steps that crawl (a start wedged against a fold of the loop's
/// configuration space) would otherwise run all [`MAX_ITERATIONS`], and in a multistart solve
/// they were nearly all the cost (the 7R loop of model-gen/tests/cut_joints.rs: 88% of
/// 3.6 million residual evaluations in `eval`'s reference search, at 595 per failed start).
const STALL_WINDOW: usize = 10;
/// Largest |Φ| entry (m) at which a Newton solve has converged. Not the kernel's
/// `NEWTON_TOLERANCE`: this damped, multi-start solve measures the largest entry, not the norm.
const NEWTON_TOLERANCE: f64 = 1e-12;

/// One compiled step of the loop plan.
#[derive(Debug)]
pub(super) enum Step {
    Dyad {
        closure: usize,
        dyad: Dyad,
        /// The kernel's `side` for the spec's mode: +1 takes h > 0.
        side: f64,
        /// C1x, C1y, C2x, C2y, r1², r2².
        centres: Program,
        angles: [Program; 2],
    },
    Newton {
        closures: Vec<usize>,
        unknowns: Vec<usize>,
        /// The residual (`unknowns.len()` rows), then its Jacobian row-major.
        system: Program,
        /// The mode a single-loop step must land in.
        mode: Option<AssemblyMode>,
        /// The step's closure rows dropped as dependent, checked at a converged start: the
        /// kept rows alone can have roots where the dropped ones do not vanish.
        dependent: Option<Program>,
    },
}

pub(super) fn compile(model: &Model) -> Vec<Step> {
    let arena = &model.arena;
    model
        .loops
        .iter()
        .map(|step| match step {
            LoopSolve::Dyad {
                closure,
                dyad,
                mode,
            } => {
                let roots = dyad.inputs();
                Step::Dyad {
                    closure: *closure,
                    dyad: dyad.clone(),
                    side: branch(*mode).dyad_side(dyad.positive_is_plus),
                    centres: Program::new(arena, &roots),
                    angles: [
                        Program::new(arena, &[dyad.angles[0]]),
                        Program::new(arena, &[dyad.angles[1]]),
                    ],
                }
            }
            LoopSolve::Newton {
                closures,
                unknowns,
                residual,
                jacobian,
                dependent,
                ..
            } => {
                let mut roots = residual.clone();
                roots.extend(jacobian.iter().flatten());
                Step::Newton {
                    closures: closures.clone(),
                    unknowns: unknowns.clone(),
                    system: Program::new(arena, &roots),
                    mode: Some(step.assembly_mode()),
                    dependent: (!dependent.is_empty()).then(|| Program::new(arena, dependent)),
                }
            }
        })
        .collect()
}

fn closure_names(model: &Model, closures: &[usize]) -> String {
    let names: Vec<String> = closures
        .iter()
        .map(|c| format!("`{}`", model.linkage.closures[*c].name))
        .collect();
    let plural = if names.len() == 1 { "" } else { "s" };
    format!("closure{plural} {}", names.join(", "))
}

fn mode_name(mode: AssemblyMode) -> &'static str {
    match mode {
        AssemblyMode::Positive => "positive",
        AssemblyMode::Negative => "negative",
    }
}

impl Step {
    /// Solves this step's unknowns, writing them into `q` and `known`.
    pub(super) fn solve(
        &self,
        ev: &Evaluator,
        known: &mut HashMap<SymbolId, f64>,
        q: &mut [f64],
        at: &str,
        seeds: Seeds,
    ) -> Result<(), EvalError> {
        match self {
            Step::Dyad {
                closure,
                dyad,
                side,
                centres,
                angles,
            } => solve_dyad(ev, *closure, dyad, *side, centres, angles, known, q, at),
            Step::Newton {
                closures,
                unknowns,
                system,
                mode,
                dependent,
            } => {
                let system = Newton {
                    closures,
                    unknowns,
                    program: system,
                    mode: *mode,
                    dependent: dependent.as_ref(),
                };
                solve_newton(ev, &system, known, q, at, seeds)
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn solve_dyad(
    ev: &Evaluator,
    closure: usize,
    dyad: &Dyad,
    side: f64,
    centres: &Program,
    angles: &[Program; 2],
    known: &mut HashMap<SymbolId, f64>,
    q: &mut [f64],
    at: &str,
) -> Result<(), EvalError> {
    let model = ev.model();
    let v = ev.run(centres, known, "a dyad's centres")?;
    let (c1, c2, r1_sq, r2_sq) = ([v[0], v[1]], [v[2], v[3]], v[4], v[5]);
    let x = match circle_intersection(c1, c2, r1_sq, r2_sq, side) {
        Ok(x) => x,
        Err(e) => dyad_failure(ev, closure, dyad, e, [c1, c2], [r1_sq, r2_sq], at)?,
    };
    known.insert(dyad.x_symbols[0], x[0]);
    known.insert(dyad.x_symbols[1], x[1]);
    let mid = ev.limit_midpoints();
    for (k, program) in angles.iter().enumerate() {
        let i = dyad.unknowns[k];
        let raw = ev.run(program, known, "a dyad's angle")?[0];
        if !raw.is_finite() {
            return Err(EvalError::NonFiniteResult {
                what: format!("angle `{}`", model.coordinates[i].name),
                at: at.to_string(),
            });
        }
        let value = wrap_angle(raw, mid[i]);
        q[i] = value;
        known.insert(model.coordinates[i].q, value);
    }
    Ok(())
}

/// What a dyad whose circle intersection the kernel refused means for the mechanism, named:
/// which joints coincide, or by how much the chains miss each other. The one refusal that is
/// not an error here is round-off at a fully stretched or folded chain, where the two
/// intersections merge: the generated code refuses it (as it must, having no tolerance to
/// judge by), but the evaluation takes the tangent point (h = 0) and then reports the
/// configuration as the singularity it is, with its measure.
fn dyad_failure(
    ev: &Evaluator,
    closure: usize,
    dyad: &Dyad,
    error: ModelError,
    [c1, c2]: [[f64; 2]; 2],
    [r1_sq, r2_sq]: [f64; 2],
    at: &str,
) -> Result<[f64; 2], EvalError> {
    let model = ev.model();
    let unreachable = |reason: String| EvalError::Unreachable {
        closures: closure_names(model, &[closure]),
        at: at.to_string(),
        reason,
    };
    let names = |k: usize| model.coordinates[dyad.unknowns[k]].name.as_str();
    let (dx, dy) = (c2[0] - c1[0], c2[1] - c1[1]);
    let d_sq = dx * dx + dy * dy;
    let d = d_sq.sqrt();
    let (r1, r2) = (r1_sq.max(0.0).sqrt(), r2_sq.max(0.0).sqrt());
    match error {
        ModelError::Singular { .. } => Err(unreachable(match dyad.shape {
            DyadShape::Split => format!(
                "the joints of `{}` and `{}` coincide, so where the chains meet is undetermined",
                names(0),
                names(1)
            ),
            DyadShape::Serial => format!(
                "the point to reach coincides with the joint of `{}`, so the chain's pose is undetermined",
                names(0)
            ),
        })),
        ModelError::Unreachable { measure } => {
            let scale = r1 + r2 + d;
            if measure > -1e-12 * scale * scale {
                // h = 0 in the kernel's X = C1 + (a D + h R90 D) / d.
                let a = (r1_sq - r2_sq + d_sq) / (2.0 * d);
                return Ok([c1[0] + a * dx / d, c1[1] + a * dy / d]);
            }
            let too_far = d > r1 + r2;
            let gap = if too_far {
                d - r1 - r2
            } else {
                (r1 - r2).abs() - d
            };
            Err(unreachable(match (dyad.shape, too_far) {
                (DyadShape::Split, true) => format!(
                    "the chains are {gap:.4} m too short (the joints of `{}` and `{}` are {d:.4} m apart, the links after them {r1:.4} m + {r2:.4} m long)",
                    names(0),
                    names(1)
                ),
                (DyadShape::Split, false) => format!(
                    "the chains cannot fold that close: the joints of `{}` and `{}` are {d:.4} m apart, {gap:.4} m less than the difference of the links after them ({r1:.4} m and {r2:.4} m)",
                    names(0),
                    names(1)
                ),
                (DyadShape::Serial, true) => format!(
                    "the chain of `{}` and `{}` is {gap:.4} m too short to reach (the point is {d:.4} m from its base joint, the links are {r1:.4} m + {r2:.4} m long)",
                    names(0),
                    names(1)
                ),
                (DyadShape::Serial, false) => format!(
                    "the chain of `{}` and `{}` cannot fold that tight: the point is {d:.4} m from its base joint, {gap:.4} m less than the difference of its links ({r1:.4} m and {r2:.4} m)",
                    names(0),
                    names(1)
                ),
            }))
        }
        // A non-finite centre or radius (the only other refusal of a circle intersection).
        _ => Err(EvalError::NonFiniteResult {
            what: format!(
                "geometry of the dyad for closure `{}`",
                model.linkage.closures[closure].name
            ),
            at: at.to_string(),
        }),
    }
}

/// How one Newton start ended.
enum Outcome {
    Converged(Vec<f64>),
    Failed { residual: f64 },
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| {
        if x.is_finite() {
            m.max(x.abs())
        } else {
            f64::INFINITY
        }
    })
}

/// A Newton iterate: the unknowns, the residual and Jacobian there, the residual's size.
type Iterate = (Vec<f64>, Vec<f64>, Matrix, f64);

struct NewtonSystem<'a> {
    ev: &'a Evaluator<'a>,
    program: &'a Program,
    unknowns: &'a [usize],
    env: HashMap<SymbolId, f64>,
}

impl NewtonSystem<'_> {
    fn eval(&mut self, x: &[f64]) -> Result<(Vec<f64>, Matrix), EvalError> {
        let model = self.ev.model();
        for (u, v) in self.unknowns.iter().zip(x) {
            self.env.insert(model.coordinates[*u].q, *v);
        }
        let out = self.ev.run(self.program, &self.env, "a loop's residual")?;
        let k = self.unknowns.len();
        Ok((
            out[..k].to_vec(),
            Matrix::from_rows(k, k, out[k..].to_vec()),
        ))
    }

    /// One Newton step from `x` (residual `r`, Jacobian `j`, size `size`): the full step, halved
    /// until the residual decreases (`halvings` tries). `None` when it does not.
    fn step(
        &mut self,
        x: &[f64],
        r: &[f64],
        j: &Matrix,
        size: f64,
        halvings: usize,
    ) -> Result<Option<Iterate>, EvalError> {
        let measure = j.normalized_determinant().abs();
        if measure.is_nan() || measure <= 1e-14 {
            return Ok(None);
        }
        let Some(lu) = Lu::factor(j) else {
            return Ok(None);
        };
        let neg: Vec<f64> = r.iter().map(|v| -v).collect();
        let step = lu.solve(&neg);
        let mut alpha = 1.0;
        for _ in 0..halvings {
            let trial: Vec<f64> = x.iter().zip(&step).map(|(a, s)| a + alpha * s).collect();
            let (tr, tj) = self.eval(&trial)?;
            let ts = max_abs(&tr);
            if ts < size {
                return Ok(Some((trial, tr, tj, ts)));
            }
            alpha *= 0.5;
        }
        Ok(None)
    }

    fn run(&mut self, mut x: Vec<f64>) -> Result<Outcome, EvalError> {
        let (mut r, mut j) = self.eval(&x)?;
        let mut size = max_abs(&r);
        let mut window_start = size;
        for iteration in 0..MAX_ITERATIONS {
            if size <= NEWTON_TOLERANCE {
                // One more full step where it helps, so the result is exact to round-off.
                if let Some((polished, ..)) = self.step(&x, &r, &j, size, 1)? {
                    x = polished;
                }
                return Ok(Outcome::Converged(x));
            }
            if iteration > 0 && iteration % STALL_WINDOW == 0 {
                if size > 0.5 * window_start {
                    break;
                }
                window_start = size;
            }
            match self.step(&x, &r, &j, size, MAX_HALVINGS)? {
                Some(next) => (x, r, j, size) = next,
                None => break,
            }
        }
        Ok(Outcome::Failed { residual: size })
    }
}

/// A Newton step's compiled parts.
struct Newton<'a> {
    closures: &'a [usize],
    unknowns: &'a [usize],
    program: &'a Program,
    mode: Option<AssemblyMode>,
    dependent: Option<&'a Program>,
}

/// Largest |Φ| entry (m) of a dependent row at a solution: the kept rows are solved to
/// [`NEWTON_TOLERANCE`], and a dependent row follows them to round-off.
const DEPENDENT_TOLERANCE: f64 = 1e-9;

fn solve_newton(
    ev: &Evaluator,
    step: &Newton,
    known: &mut HashMap<SymbolId, f64>,
    q: &mut [f64],
    at: &str,
    seeds: Seeds,
) -> Result<(), EvalError> {
    let Newton {
        closures,
        unknowns,
        program,
        mode,
        dependent,
    } = *step;
    let model = ev.model();
    let mid = ev.limit_midpoints();
    let base: Vec<f64> = unknowns.iter().map(|u| mid[*u]).collect();
    let angles: Vec<usize> = (0..unknowns.len())
        .filter(|k| ev.is_angle(unknowns[*k]))
        .collect();
    let mut guesses = vec![base.clone()];
    for offset in [PI, FRAC_PI_2, -FRAC_PI_2] {
        if angles.is_empty() {
            break;
        }
        let mut g = base.clone();
        for k in &angles {
            g[*k] += offset;
        }
        guesses.push(g);
    }
    if angles.len() > 1 {
        for k in &angles {
            let mut g = base.clone();
            g[*k] += PI;
            guesses.push(g);
        }
    }
    // Then seeds spread over the limit box (a Halton sequence, so the same every run): a loop
    // whose branches have both determinant signs (a U-joint, a ball joint) or that closes far
    // from the midpoints is still found in the declared mode, within the limits when it can be.
    let span: Vec<(f64, f64)> = unknowns
        .iter()
        .zip(&base)
        .map(
            |(u, m)| match model.linkage.joints[model.coordinates[*u].joint].limits {
                Some((lo, hi)) => (lo, hi),
                None if ev.is_angle(*u) => (m - PI, m + PI),
                None => (m - 1.0, m + 1.0),
            },
        )
        .collect();
    let spread = match seeds {
        Seeds::All => SPREAD_SEEDS,
        Seeds::Near => 0,
    };
    for i in 1..=spread {
        guesses.push(
            span.iter()
                .enumerate()
                .map(|(d, (lo, hi))| lo + (hi - lo) * halton(i, PRIMES[d % PRIMES.len()]))
                .collect(),
        );
    }
    // Model-order column permutation, for the assembly-mode sign (the unknowns are in model
    // order already; the permutation keeps the sign right should that change).
    let mut order: Vec<usize> = (0..unknowns.len()).collect();
    order.sort_by_key(|k| unknowns[*k]);
    let mut system = NewtonSystem {
        ev,
        program,
        unknowns,
        env: known.clone(),
    };
    let mut best_residual = f64::INFINITY;
    let mut other_mode = false;
    let mut spurious: Option<f64> = None;
    let mut chosen: Option<Vec<f64>> = None;
    for guess in &guesses {
        let x = match system.run(guess.clone())? {
            Outcome::Converged(x) => x,
            Outcome::Failed { residual } => {
                best_residual = best_residual.min(residual);
                continue;
            }
        };
        let x: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(k, v)| {
                if ev.is_angle(unknowns[k]) {
                    wrap_angle(*v, mid[unknowns[k]])
                } else {
                    *v
                }
            })
            .collect();
        if let Some(program) = dependent {
            let mut env = system.env.clone();
            for (u, v) in unknowns.iter().zip(&x) {
                env.insert(model.coordinates[*u].q, *v);
            }
            let off = max_abs(&ev.run(program, &env, "a loop's dependent rows")?);
            if off > DEPENDENT_TOLERANCE {
                spurious = Some(spurious.map_or(off, |s: f64| s.min(off)));
                continue;
            }
        }
        if let Some(mode) = mode {
            let (_, j) = system.eval(&x)?;
            let mut ordered = Matrix::zeros(j.rows, j.cols);
            for r in 0..j.rows {
                for (c, k) in order.iter().enumerate() {
                    ordered[(r, c)] = j[(r, *k)];
                }
            }
            if !branch(mode).holds(ordered.normalized_determinant()) {
                other_mode = true;
                continue;
            }
        }
        let in_limits = unknowns.iter().zip(&x).all(|(u, v)| {
            model.linkage.joints[model.coordinates[*u].joint]
                .limits
                .is_none_or(|(lo, hi)| *v >= lo && *v <= hi)
        });
        if in_limits {
            chosen = Some(x);
            break;
        }
        chosen.get_or_insert(x);
    }
    let Some(x) = chosen else {
        let reason = match (other_mode, mode) {
            (true, Some(mode)) => format!(
                "it closes only in the other assembly mode, not the spec's `{}`",
                mode_name(mode)
            ),
            _ if let Some(off) = spurious => format!(
                "Newton's method found only roots of the independent rows where the rows dropped as dependent do not vanish (smallest {off:.3e} m): the mechanism's geometry does not move there with these parameters"
            ),
            _ => format!(
                "Newton's method did not converge from {} starting guesses (smallest residual {best_residual:.3e} m): the loop most likely cannot close there",
                guesses.len()
            ),
        };
        return Err(EvalError::Unreachable {
            closures: closure_names(model, closures),
            at: at.to_string(),
            reason,
        });
    };
    for (u, v) in unknowns.iter().zip(&x) {
        q[*u] = *v;
        known.insert(model.coordinates[*u].q, *v);
    }
    Ok(())
}

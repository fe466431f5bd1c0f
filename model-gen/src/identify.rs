//! The base parameters: the minimal set of combinations of the standard parameters
//! ([`crate::mechanics::regressor`]) that the actuated forces τ_a = Sᵀ Y θ determine, and the
//! exact map from the standard values to them (Gautier and Khalil's base inertial parameters,
//! found numerically as SYMORO's numeric variant and Pinocchio's users do).
//!
//! The step: stack the projected regressor Sᵀ Y at random consistent states (the loops closed
//! by the numeric evaluator, random velocities and accelerations); scale each column to unit
//! norm; walk the columns in the preference order of the standard parameters and keep one when
//! its residual after projection onto the kept ones (twice-orthogonalised Gram–Schmidt) is not
//! negligible. A column that is zero at every state is unidentifiable and dropped; every other
//! dropped column d is a combination Σ β_dj Y_j of kept ones (least squares on the stack), and
//! its parameter regroups into them: base_j = θ_j + Σ_d β_dj θ_d. The rank is checked against
//! nalgebra's SVD of the whole scaled standard stack.
//!
//! Exactness: β is a function of the geometry. With the runtime geometry (the parameters the
//! regressor depends on that the controller sets, e.g. a patient's thigh length) held, β is a
//! number; each β is fitted as a polynomial of degree ≤ 3 in those runtime parameters (and
//! the reciprocals of those that cannot be 0) over random parameter samples and verified at
//! fresh ones, and every coefficient is recognised,
//! where it is one within 1e-9, as a small rational times 1, a parameter, a product of two or
//! a square (so that `L1` reads `L1` and is folded by the emitter as the spec's value). A
//! coefficient that is none of these stays the number fitted. Every random draw comes from a
//! fixed seed, so the generated code is reproducible.

use crate::eval::{Assembly, Evaluator, Matrix};
use crate::mechanics::Model;
use crate::sym::{Arena, ExprId, Number, Program, Rational, SymbolId};
use model_spec::ParamKind;
use nalgebra::{DMatrix, DVector};
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// Rows of the stack per column (states × actuated coordinates ≥ this × columns).
const ROWS_PER_COLUMN: usize = 4;
/// A scaled column whose residual is below this is a combination of the kept ones.
const DEPENDENT: f64 = 1e-7;
/// A column whose norm is below this times the largest is zero (unidentifiable).
const ZERO_COLUMN: f64 = 1e-11;
/// Transmission (normalised det Φ_p) below which a random state is not used.
const GOOD_TRANSMISSION: f64 = 0.05;
/// Largest relative misfit of a recognised coefficient.
const RECOGNISED: f64 = 1e-9;
/// Largest relative misfit of a recognised coefficient fitted over parameter samples (each
/// sample's β carries the stack's rounding, amplified by its condition).
const FITTED_RECOGNISED: f64 = 1e-6;
/// Thresholds (relative contribution) below which a fitted monomial is taken for noise, tried
/// from the sparsest.
const PRUNE: [f64; 5] = [1e-3, 1e-4, 1e-5, 1e-6, 0.0];
/// Largest relative misfit of the fitted polynomial at fresh parameter samples.
const FITTED: f64 = 1e-7;
/// Degree of the polynomials in the runtime geometry (and its reciprocals) a regrouping
/// coefficient is fitted with: a first moment carried through the patient's leg loop brings
/// terms such as l_t² / l_s.
const DEGREE: usize = 3;
/// Relative half-width of the box the runtime geometry is sampled in.
const SPREAD: f64 = 0.1;

/// Why the base parameters could not be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error(
        "spec `{spec}`: the base parameters need random states closing every loop, and only {found} of {needed} could be assembled ({reason})"
    )]
    States {
        spec: String,
        found: usize,
        needed: usize,
        reason: String,
    },
    #[error(
        "spec `{spec}`: the regrouping of `{dependent}` into `{base}` is not a polynomial of degree ≤ 3 in the runtime parameters and their reciprocals {parameters} (misfit {misfit:.1e})"
    )]
    NotPolynomial {
        spec: String,
        dependent: String,
        base: String,
        parameters: String,
        misfit: f64,
    },
    #[error("spec `{spec}`: {message}")]
    Numeric { spec: String, message: String },
}

/// One monomial of a regrouping coefficient: c · Π pᵢ^kᵢ (indices into `Model::parameters`,
/// ascending, powers non-zero; a negative power only of a parameter whose range excludes 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Monomial {
    pub coefficient: Number,
    pub parameters: Vec<(usize, i32)>,
}

/// How much of a standard parameter a base parameter holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    /// Index into `Model::regressor.parameters`.
    pub standard: usize,
    /// Σ monomials (exactly one monomial `1` for the base parameter's own column).
    pub coefficient: Vec<Monomial>,
}

/// One base parameter: a column of the base regressor and what it regroups.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameter {
    /// `izz_link1_plus_L1sq_m_link2`: text, never an identifier.
    pub name: String,
    /// `izz_link1 + L1^2*m_link2`.
    pub definition: String,
    /// The standard parameter whose column this is.
    pub column: usize,
    pub terms: Vec<Term>,
}

/// The base parameters of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameters {
    pub parameters: Vec<BaseParameter>,
    /// Standard parameters with a zero column (no effect on the actuated forces).
    pub unidentifiable: Vec<usize>,
    /// Numerical rank of the scaled standard stack (= the number of base parameters).
    pub rank: usize,
    /// Condition number of the scaled base stack at the sampled states.
    pub condition: f64,
}

/// A deterministic generator (SplitMix64): reproducible draws without a dependency.
pub struct Draws(u64);

impl Draws {
    pub fn new(seed: u64) -> Draws {
        Draws(seed)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// The projected regressor evaluated at random consistent states of one parameter set.
struct Stacker<'m> {
    model: &'m Model,
    /// Φ̇_q q̇ (NC), then the tree columns column-major (NS × N).
    program: Program,
}

impl<'m> Stacker<'m> {
    fn new(model: &'m Model) -> Stacker<'m> {
        let mut roots = model.closures.bias.clone();
        for col in &model.regressor.columns {
            roots.extend(col);
        }
        Stacker {
            model,
            program: Program::new(&model.arena, &roots),
        }
    }

    /// Sᵀ Y (NA × NS) at an assembled state, or why not (a reason to draw another state).
    fn at(
        &self,
        param_env: &HashMap<SymbolId, f64>,
        asm: &Assembly,
        qda: &[f64],
        qdda: &[f64],
    ) -> Result<Result<DMatrix<f64>, String>, IdentifyError> {
        let m = self.model;
        let (n, na, nc, ns) = (m.n(), m.na(), m.nc(), m.regressor.columns.len());
        let Some(s) = velocity_map(&asm.jacobian, n, na) else {
            return Ok(Err("Φ_p could not be solved".into()));
        };
        let qd = &s * DVector::from_column_slice(qda);
        let mut env = param_env.clone();
        for (i, c) in m.coordinates.iter().enumerate() {
            env.insert(c.q, asm.q[i]);
            env.insert(c.qd, qd[i]);
            env.insert(c.qdd, 0.0);
        }
        let run = |env: &HashMap<SymbolId, f64>| {
            self.program
                .run(&m.arena, &|sym| env.get(&sym).copied())
                .map_err(|e| IdentifyError::Numeric {
                    spec: m.linkage.name.clone(),
                    message: e.to_string(),
                })
        };
        let first = run(&env)?;
        // q̈ = S q̈_a + Ṡq̇_a, Φ_p (Ṡq̇_a)_p = −Φ̇_q q̇.
        let mut qdd = &s * DVector::from_column_slice(qdda);
        if nc > 0 {
            let phi_p = DMatrix::from_fn(nc, n - na, |r, c| asm.jacobian[(r, na + c)]);
            let rhs = DVector::from_iterator(nc, first[..nc].iter().map(|b| -b));
            let Some(x) = phi_p.lu().solve(&rhs) else {
                return Ok(Err("Φ_p could not be solved".into()));
            };
            for r in 0..nc {
                qdd[na + r] += x[r];
            }
        }
        for (i, c) in m.coordinates.iter().enumerate() {
            env.insert(c.qdd, qdd[i]);
        }
        let out = run(&env)?;
        let y_tree = DMatrix::from_fn(n, ns, |i, k| out[nc + k * n + i]);
        let y = s.transpose() * y_tree;
        if y.iter().any(|v| !v.is_finite()) {
            return Ok(Err("a non-finite regressor".into()));
        }
        Ok(Ok(y))
    }

    /// Sᵀ Y at `states` random consistent states: (rows, NS).
    fn stack(
        &self,
        overrides: &BTreeMap<String, f64>,
        states: usize,
        draws: &mut Draws,
    ) -> Result<DMatrix<f64>, IdentifyError> {
        let m = self.model;
        let spec = || m.linkage.name.clone();
        let ev = Evaluator::new(m, overrides).map_err(|e| IdentifyError::Numeric {
            spec: spec(),
            message: e.to_string(),
        })?;
        let param_env = parameter_env(m, &ev);
        let (na, nc, ns) = (m.na(), m.nc(), m.regressor.columns.len());
        let mut rows: Vec<f64> = Vec::with_capacity(states * na * ns);
        let mut found = 0;
        let mut last_reason = String::from("no attempt");
        let attempts = states * 40;
        for _ in 0..attempts {
            if found == states {
                break;
            }
            let qa: Vec<f64> = m.coordinates[..na]
                .iter()
                .map(|c| {
                    let (lo, hi) = actuated_range(m, c.joint);
                    draws.between(lo, hi)
                })
                .collect();
            let asm = match ev.assemble(&qa) {
                Ok(a) => a,
                Err(e) => {
                    last_reason = e.to_string();
                    continue;
                }
            };
            if nc > 0 && asm.transmission < GOOD_TRANSMISSION {
                last_reason = "near a parallel singularity".into();
                continue;
            }
            let qda: Vec<f64> = (0..na).map(|_| draws.between(-2.0, 2.0)).collect();
            let qdda: Vec<f64> = (0..na).map(|_| draws.between(-5.0, 5.0)).collect();
            let y = match self.at(&param_env, &asm, &qda, &qdda)? {
                Ok(y) => y,
                Err(reason) => {
                    last_reason = reason;
                    continue;
                }
            };
            for r in 0..na {
                rows.extend((0..ns).map(|k| y[(r, k)]));
            }
            found += 1;
        }
        if found < states {
            return Err(IdentifyError::States {
                spec: spec(),
                found,
                needed: states,
                reason: last_reason,
            });
        }
        Ok(DMatrix::from_row_slice(states * na, ns, &rows))
    }
}

/// Every parameter symbol's value under an evaluator's parameters.
fn parameter_env(m: &Model, ev: &Evaluator) -> HashMap<SymbolId, f64> {
    m.parameters
        .iter()
        .filter_map(|p| ev.params().get(&p.name).map(|v| (p.sym, *v)))
        .collect()
}

/// The base regressor (NA × NB) and the base values at one state, numerically: what `model-gen
/// eval` reports beside the inverse dynamics, so that `regressor · values = tau` can be read off.
pub fn evaluate(
    model: &Model,
    base: &BaseParameters,
    ev: &Evaluator,
    qa: &[f64],
    qda: &[f64],
    qdda: &[f64],
) -> Result<(Vec<Vec<f64>>, Vec<f64>), String> {
    let asm = ev.assemble(qa).map_err(|e| e.to_string())?;
    let env = parameter_env(model, ev);
    let stacker = Stacker::new(model);
    let y = stacker
        .at(&env, &asm, qda, qdda)
        .map_err(|e| e.to_string())?
        .map_err(|reason| {
            format!(
                "the regressor cannot be evaluated at {}: {reason}",
                ev.describe(qa)
            )
        })?;
    let columns = base.columns();
    let rows = (0..y.nrows())
        .map(|r| columns.iter().map(|k| y[(r, *k)]).collect())
        .collect();
    let mut arena = model.arena.clone();
    let roots: Vec<ExprId> = (0..base.parameters.len())
        .map(|j| base.value(model, &mut arena, j))
        .collect();
    let values = Program::new(&arena, &roots)
        .run(&arena, &|s| env.get(&s).copied())
        .map_err(|e| e.to_string())?;
    Ok((rows, values))
}

/// The range actuated coordinates are drawn from: the joint limits, else a turn (or ±0.5 m).
fn actuated_range(m: &Model, joint: usize) -> (f64, f64) {
    let j = &m.linkage.joints[joint];
    match j.limits {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() => (lo, hi),
        _ if j.joint_type == model_spec::JointType::Revolute => {
            (-std::f64::consts::PI, std::f64::consts::PI)
        }
        _ => (-0.5, 0.5),
    }
}

/// S = [I; −Φ_p⁻¹ Φ_a].
fn velocity_map(jac: &Matrix, n: usize, na: usize) -> Option<DMatrix<f64>> {
    let mut s = DMatrix::zeros(n, na);
    for i in 0..na {
        s[(i, i)] = 1.0;
    }
    let np = n - na;
    if np == 0 {
        return Some(s);
    }
    let phi_p = DMatrix::from_fn(np, np, |r, c| jac[(r, na + c)]);
    let phi_a = DMatrix::from_fn(np, na, |r, c| jac[(r, c)]);
    let x = phi_p.lu().solve(&phi_a)?;
    for r in 0..np {
        for c in 0..na {
            s[(na + r, c)] = -x[(r, c)];
        }
    }
    Some(s)
}

/// The states to stack for `columns` columns and `na` rows per state.
fn states_for(columns: usize, na: usize) -> usize {
    (ROWS_PER_COLUMN * columns).div_ceil(na.max(1)).max(8)
}

/// The kept columns (preference order) and the zero ones, by the greedy orthogonalisation.
fn select(y: &DMatrix<f64>) -> (Vec<usize>, Vec<usize>) {
    let norms: Vec<f64> = (0..y.ncols()).map(|k| y.column(k).norm()).collect();
    let largest = norms.iter().copied().fold(0.0, f64::max);
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let (mut kept, mut zero) = (Vec::new(), Vec::new());
    for (k, norm) in norms.iter().enumerate() {
        // A NaN norm counts as zero: never kept.
        if norm.is_nan() || *norm <= ZERO_COLUMN * largest {
            zero.push(k);
            continue;
        }
        let mut r: DVector<f64> = y.column(k) / *norm;
        for _ in 0..2 {
            for b in &basis {
                let d = b.dot(&r);
                r -= b * d;
            }
        }
        let rn = r.norm();
        if rn > DEPENDENT {
            basis.push(r / rn);
            kept.push(k);
        }
    }
    (kept, zero)
}

/// Numerical rank of the column-scaled matrix (nalgebra's SVD).
fn scaled_rank_and_condition(y: &DMatrix<f64>, columns: &[usize]) -> (usize, f64) {
    if columns.is_empty() {
        return (0, 1.0);
    }
    let mut scaled = DMatrix::zeros(y.nrows(), columns.len());
    for (j, k) in columns.iter().enumerate() {
        let c = y.column(*k);
        let norm = c.norm();
        if norm > 0.0 {
            scaled.set_column(j, &(c / norm));
        }
    }
    let sv = scaled.singular_values();
    let max = sv.max();
    let rank = sv.iter().filter(|s| **s > DEPENDENT * max).count();
    let min = sv.iter().copied().fold(f64::INFINITY, f64::min);
    (rank, if min > 0.0 { max / min } else { f64::INFINITY })
}

/// β: dependent columns as combinations of the kept ones, (dependent, kept) in physical units.
fn regrouping(y: &DMatrix<f64>, kept: &[usize], dependent: &[usize]) -> DMatrix<f64> {
    // Columns scaled to unit norm: the stack's ill-conditioning is mostly units and lever
    // arms, and the scaled solve keeps β to a few ulps of the condition.
    let norms: Vec<f64> = kept
        .iter()
        .map(|k| y.column(*k).norm().max(f64::MIN_POSITIVE))
        .collect();
    let yk = DMatrix::from_fn(y.nrows(), kept.len(), |r, j| y[(r, kept[j])] / norms[j]);
    let svd = yk.svd(true, true);
    let mut beta = DMatrix::zeros(dependent.len(), kept.len());
    for (i, d) in dependent.iter().enumerate() {
        let rhs = y.column(*d).into_owned();
        if let Ok(x) = svd.solve(&rhs, 0.0) {
            for j in 0..kept.len() {
                beta[(i, j)] = x[j] / norms[j];
            }
        }
    }
    beta
}

/// The runtime parameters the regressor depends on (directly or through derived ones).
fn runtime_geometry(model: &Model) -> Vec<usize> {
    let mut roots: Vec<ExprId> = model.regressor.columns.iter().flatten().copied().collect();
    roots.extend(
        &model
            .closures
            .jacobian
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<_>>(),
    );
    let mut syms: BTreeSet<SymbolId> = model.arena.free_symbols(&roots).into_iter().collect();
    // Through derived parameters, until nothing new appears.
    loop {
        let mut grew = false;
        for p in &model.parameters {
            if let (true, Some(def)) = (syms.contains(&p.sym), p.definition) {
                for s in model.arena.free_symbols(&[def]) {
                    grew |= syms.insert(s);
                }
            }
        }
        if !grew {
            break;
        }
    }
    model
        .parameters
        .iter()
        .enumerate()
        .filter(|(_, p)| matches!(p.kind, ParamKind::Runtime { .. }) && syms.contains(&p.sym))
        .map(|(i, _)| i)
        .collect()
}

/// Π pᵢ^kᵢ as sorted (index, power) pairs without zero powers.
fn product(factors: &[(usize, i32)]) -> Vec<(usize, i32)> {
    let mut map: BTreeMap<usize, i32> = BTreeMap::new();
    for (i, k) in factors {
        *map.entry(*i).or_insert(0) += k;
    }
    map.into_iter().filter(|(_, k)| *k != 0).collect()
}

/// Monomials of degree ≤ [`DEGREE`] over the variables (a parameter or its reciprocal),
/// distinct (p · 1/p is 1).
fn monomials(vars: &[(usize, i32)]) -> Vec<Vec<(usize, i32)>> {
    let mut out: Vec<Vec<(usize, i32)>> = vec![Vec::new()];
    let mut frontier: Vec<(usize, Vec<(usize, i32)>)> = vec![(0, Vec::new())];
    for _ in 0..DEGREE {
        let mut next = Vec::new();
        for (start, factors) in &frontier {
            for (i, v) in vars.iter().enumerate().skip(*start) {
                let mut f = factors.clone();
                f.push(*v);
                let m = product(&f);
                if !out.contains(&m) {
                    out.push(m);
                }
                next.push((i, f));
            }
        }
        frontier = next;
    }
    out
}

fn monomial_value(m: &[(usize, i32)], values: &[f64]) -> f64 {
    m.iter().map(|(i, k)| values[*i].powi(*k)).product()
}

/// The model's parameter values under `overrides`, by parameter index.
fn parameter_vector(model: &Model, overrides: &BTreeMap<String, f64>) -> Option<Vec<f64>> {
    let values = model.linkage.parameter_values(overrides).ok()?;
    model
        .parameters
        .iter()
        .map(|p| values.get(&p.name).copied())
        .collect()
}

/// A monomial's factors: (parameter index, power), ascending.
type Factors = Vec<(usize, i32)>;

/// A small non-zero rational r with |v − r| ≤ tol·|v|, denominators up to 24.
fn small_rational(v: f64, tol: f64) -> Option<Rational> {
    for den in 1..=24i128 {
        let num = (v * den as f64).round();
        if num.abs() > 1e6 {
            continue;
        }
        if num != 0.0 && (v - num / den as f64).abs() <= tol * v.abs() {
            return Rational::new(num as i128, den);
        }
    }
    None
}

/// `c` as a recognised monomial over the fixed parameters (r, r·P, r·P·Q, r·P/Q, r·P·Q/R,
/// r a small rational), times `known` (the runtime monomial it multiplies), or the number
/// itself.
fn recognise(c: f64, known: &[(usize, i32)], fixed: &[(usize, f64)], tol: f64) -> Monomial {
    // Every candidate that fits, the simplest kept: `L1^2`, not `3/10*L1` when L1 = 0.3.
    let mut candidates: Vec<(Vec<(usize, i32)>, f64)> = vec![(Vec::new(), 1.0)];
    for (i, (a, va)) in fixed.iter().enumerate() {
        candidates.push((vec![(*a, 1)], *va));
        for (b, vb) in &fixed[i..] {
            candidates.push((vec![(*a, 1), (*b, 1)], va * vb));
        }
        for (b, vb) in fixed {
            if a != b {
                candidates.push((vec![(*a, 1), (*b, -1)], va / vb));
            }
        }
    }
    for (i, (a, va)) in fixed.iter().enumerate() {
        for (b, vb) in &fixed[i..] {
            for (d, vd) in fixed {
                if d != a && d != b {
                    candidates.push((vec![(*a, 1), (*b, 1), (*d, -1)], va * vb / vd));
                }
            }
        }
    }
    let mut best: Option<(i128, Rational, Factors)> = None;
    for (factors, value) in candidates {
        let Some(r) = small_rational(c / value, tol) else {
            continue;
        };
        // Few distinct parameters (a square before a product of two that happens to equal
        // it), few factors, and a parameter before a number equal to it (`L1`, not `1/2`,
        // when L1 = 0.5: the name then says where the term comes from).
        let distinct = factors
            .iter()
            .map(|(p, _)| *p)
            .collect::<BTreeSet<_>>()
            .len() as i128;
        let cost = 4 * (r.numer().abs() + r.denom() - 2) + 2 * distinct + factors.len() as i128;
        if best.as_ref().is_none_or(|(b, _, _)| cost < *b) {
            best = Some((cost, r, factors));
        }
    }
    match best {
        Some((_, r, factors)) => {
            let mut all = known.to_vec();
            all.extend(factors);
            Monomial {
                coefficient: Number::Rational(r),
                parameters: product(&all),
            }
        }
        None => Monomial {
            coefficient: Number::Float(c),
            parameters: known.to_vec(),
        },
    }
}

/// The rank-revealing step's outcome at the spec's defaults.
struct Selection {
    kept: Vec<usize>,
    zero: Vec<usize>,
    dependent: Vec<usize>,
    rank: usize,
    condition: f64,
}

/// The stack at the defaults, its kept, zero and dependent columns, checked against the SVD.
fn selection(
    model: &Model,
    stacker: &Stacker,
    draws: &mut Draws,
) -> Result<Selection, IdentifyError> {
    let ns = model.regressor.parameters.len();
    let y = stacker.stack(&BTreeMap::new(), states_for(ns, model.na()), draws)?;
    let (kept, zero) = select(&y);
    let nonzero: Vec<usize> = (0..ns).filter(|k| !zero.contains(k)).collect();
    let (rank, _) = scaled_rank_and_condition(&y, &nonzero);
    let (kept_rank, condition) = scaled_rank_and_condition(&y, &kept);
    if rank != kept.len() || kept_rank != kept.len() {
        return Err(IdentifyError::Numeric {
            spec: model.linkage.name.clone(),
            message: format!(
                "the rank-revealing step disagrees with the SVD: {} columns kept, rank {rank} of the standard stack, {kept_rank} of the kept",
                kept.len()
            ),
        });
    }
    let dependent = nonzero
        .iter()
        .copied()
        .filter(|k| !kept.contains(k))
        .collect();
    Ok(Selection {
        kept,
        zero,
        dependent,
        rank,
        condition,
    })
}

/// β at random values of the runtime geometry: the first `fitted` samples are fitted, the
/// others check the fit.
struct Regroupings {
    basis: Vec<Factors>,
    /// Every parameter's value at each sample (the first: the defaults).
    points: Vec<Vec<f64>>,
    /// (dependent, kept) at each sample.
    betas: Vec<DMatrix<f64>>,
    fitted: usize,
}

/// The monomial basis of the runtime geometry: each parameter, and its reciprocal where its
/// range excludes 0 (a first moment moved through a closure scales with 1 / a length).
fn geometry_basis(model: &Model, geometry: &[usize]) -> Vec<Factors> {
    let variables: Vec<(usize, i32)> = geometry
        .iter()
        .flat_map(|g| {
            let positive = matches!(
                model.linkage.parameters[*g].kind,
                ParamKind::Runtime { min, max, .. } if min > 0.0 || max < 0.0
            );
            let mut v = vec![(*g, 1)];
            if positive {
                v.push((*g, -1));
            }
            v
        })
        .collect();
    monomials(&variables)
}

/// Random values of the runtime geometry within ±[`SPREAD`] of the defaults and the ranges.
fn geometry_sample(model: &Model, geometry: &[usize], draws: &mut Draws) -> BTreeMap<String, f64> {
    geometry
        .iter()
        .filter_map(|i| {
            let p = &model.linkage.parameters[*i];
            // The runtime geometry holds runtime parameters only.
            let ParamKind::Runtime { default, min, max } = p.kind else {
                return None;
            };
            let half = if default.abs() > 1e-6 {
                SPREAD * default.abs()
            } else {
                SPREAD * (max - min).min(1.0)
            };
            let lo = (default - half).max(min);
            let hi = (default + half).min(max);
            Some((p.name.clone(), draws.between(lo, hi)))
        })
        .collect()
}

/// β at the defaults and (with runtime geometry) at enough random samples to fit and check.
fn regroupings(
    model: &Model,
    stacker: &Stacker,
    sel: &Selection,
    geometry: &[usize],
    draws: &mut Draws,
) -> Result<Regroupings, IdentifyError> {
    let basis = geometry_basis(model, geometry);
    // With no runtime geometry one sample is exact.
    let (fitted, checks) = if geometry.is_empty() {
        (1, 0)
    } else {
        (2 * basis.len() + 4, 4)
    };
    let states = states_for(sel.kept.len() + sel.dependent.len(), model.na());
    let mut points: Vec<Vec<f64>> = Vec::new();
    let mut betas: Vec<DMatrix<f64>> = Vec::new();
    let mut tries = 0;
    while points.len() < fitted + checks {
        tries += 1;
        if tries > 20 * (fitted + checks) {
            return Err(IdentifyError::Numeric {
                spec: model.linkage.name.clone(),
                message: "no parameter sample around the defaults could be assembled".into(),
            });
        }
        let overrides = if points.is_empty() {
            BTreeMap::new()
        } else {
            geometry_sample(model, geometry, draws)
        };
        let Some(values) = parameter_vector(model, &overrides) else {
            continue;
        };
        let Ok(y) = stacker.stack(&overrides, states, draws) else {
            continue;
        };
        betas.push(regrouping(&y, &sel.kept, &sel.dependent));
        points.push(values);
    }
    Ok(Regroupings {
        basis,
        points,
        betas,
        fitted,
    })
}

impl Regroupings {
    /// The coefficient whose samples are `values` (largest |value| `scale`) as monomials:
    /// the sparsest support that still fits (the monomials that matter, refitted alone, the
    /// others being the samples' noise; the threshold lowered until the refit holds at the
    /// fresh samples), each recognised; or the misfit of the best attempt.
    fn coefficient(
        &self,
        values: &[f64],
        scale: f64,
        fixed: &[(usize, f64)],
    ) -> Result<Vec<Monomial>, f64> {
        let (points, fitted) = (&self.points, self.fitted);
        let misfit_of = |fit: &[f64], support: &[Factors]| {
            (fitted..points.len())
                .map(|s| {
                    let v: f64 = fit
                        .iter()
                        .zip(support)
                        .map(|(c, m)| c * monomial_value(m, &points[s]))
                        .sum();
                    (v - values[s]).abs() / scale
                })
                .fold(0.0, f64::max)
        };
        let fit = fit_polynomial(&self.basis, points, values, fitted, &points[0]);
        let mut best: Option<(f64, Vec<f64>, Vec<Factors>)> = None;
        for prune in PRUNE {
            let support: Vec<Factors> = fit
                .iter()
                .zip(&self.basis)
                .filter(|(c, m)| (*c * monomial_value(m, &points[0])).abs() > prune * scale)
                .map(|(_, m)| m.clone())
                .collect();
            let refit = fit_polynomial(&support, points, values, fitted, &points[0]);
            let misfit = misfit_of(&refit, &support);
            let better = best.as_ref().is_none_or(|(b, _, _)| misfit < *b);
            if misfit <= FITTED || better {
                best = Some((misfit, refit, support));
            }
            if misfit <= FITTED {
                break;
            }
        }
        let (misfit, refit, support) =
            best.unwrap_or_else(|| (f64::INFINITY, fit.clone(), self.basis.clone()));
        if misfit.is_nan() || misfit > FITTED {
            return Err(misfit);
        }
        Ok(refit
            .iter()
            .zip(&support)
            .map(|(c, m)| recognise(*c, m, fixed, FITTED_RECOGNISED))
            .collect())
    }
}

/// The fixed (not runtime) parameters' values at the defaults, the candidates of recognition.
fn fixed_values(model: &Model) -> Vec<(usize, f64)> {
    let values = parameter_vector(model, &BTreeMap::new()).unwrap_or_default();
    model
        .parameters
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.runtime)
        .filter_map(|(i, _)| values.get(i).map(|v| (i, *v)))
        .filter(|(_, v)| v.abs() > 1e-9 && v.is_finite())
        .collect()
}

impl BaseParameters {
    /// Finds the base parameters of `model`: select the columns at the defaults, sample the
    /// regroupings over the runtime geometry, fit and recognise each coefficient, name.
    pub fn find(model: &Model) -> Result<BaseParameters, IdentifyError> {
        let standard = &model.regressor.parameters;
        let stacker = Stacker::new(model);
        let mut draws = Draws::new(0x5EED_0016);
        let sel = selection(model, &stacker, &mut draws)?;
        let geometry = runtime_geometry(model);
        let samples = regroupings(model, &stacker, &sel, &geometry, &mut draws)?;
        let fixed = fixed_values(model);
        let mut parameters: Vec<BaseParameter> = sel
            .kept
            .iter()
            .map(|k| BaseParameter {
                name: String::new(),
                definition: String::new(),
                column: *k,
                terms: vec![Term {
                    standard: *k,
                    coefficient: vec![Monomial {
                        coefficient: Number::int(1),
                        parameters: Vec::new(),
                    }],
                }],
            })
            .collect();
        for (i, d) in sel.dependent.iter().enumerate() {
            for (j, base) in parameters.iter_mut().enumerate() {
                let values: Vec<f64> = samples.betas.iter().map(|b| b[(i, j)]).collect();
                let scale = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if scale <= 1e-10 {
                    continue;
                }
                let coefficient = if geometry.is_empty() {
                    vec![recognise(values[0], &[], &fixed, RECOGNISED)]
                } else {
                    samples
                        .coefficient(&values, scale, &fixed)
                        .map_err(|misfit| IdentifyError::NotPolynomial {
                            spec: model.linkage.name.clone(),
                            dependent: standard[*d].name.clone(),
                            base: standard[base.column].name.clone(),
                            parameters: geometry
                                .iter()
                                .map(|g| format!("`{}`", model.parameters[*g].name))
                                .collect::<Vec<_>>()
                                .join(", "),
                            misfit,
                        })?
                };
                base.terms.push(Term {
                    standard: *d,
                    coefficient,
                });
            }
        }
        for b in &mut parameters {
            b.name = name_of(model, b);
            b.definition = definition_of(model, b);
        }
        Ok(BaseParameters {
            parameters,
            unidentifiable: sel.zero,
            rank: sel.rank,
            condition: sel.condition,
        })
    }

    /// The value of base parameter `j` over the model's parameter symbols, in `arena` (the
    /// model's arena or a copy of it).
    pub fn value(&self, model: &Model, arena: &mut Arena, j: usize) -> ExprId {
        let terms: Vec<ExprId> = self.parameters[j]
            .terms
            .iter()
            .map(|t| {
                let c = coefficient_expr(model, arena, &t.coefficient);
                arena.mul2(c, model.regressor.parameters[t.standard].value)
            })
            .collect();
        arena.add(&terms)
    }

    /// The base regressor's columns: the standard columns kept, in base order.
    pub fn columns(&self) -> Vec<usize> {
        self.parameters.iter().map(|b| b.column).collect()
    }
}

fn coefficient_expr(model: &Model, arena: &mut Arena, c: &[Monomial]) -> ExprId {
    let terms: Vec<ExprId> = c
        .iter()
        .map(|m| {
            let mut f = vec![arena.num(m.coefficient)];
            for (p, k) in &m.parameters {
                let x = arena.sym(model.parameters[*p].sym);
                f.push(arena.pow(x, *k));
            }
            arena.mul(&f)
        })
        .collect();
    arena.add(&terms)
}

/// Least squares of `values[..samples]` over the monomials at `points`, in the variables
/// scaled by their values at `unit` (so that p and 1/p are both near 1 and the fit is well
/// conditioned); the coefficients returned are those of the unscaled monomials.
fn fit_polynomial(
    basis: &[Vec<(usize, i32)>],
    points: &[Vec<f64>],
    values: &[f64],
    samples: usize,
    unit: &[f64],
) -> Vec<f64> {
    let scale = |m: &[(usize, i32)]| monomial_value(m, unit);
    let a = DMatrix::from_fn(samples, basis.len(), |s, k| {
        monomial_value(&basis[k], &points[s]) / scale(&basis[k])
    });
    let b = DVector::from_column_slice(&values[..samples]);
    match a.svd(true, true).solve(&b, 0.0) {
        Ok(x) => x.iter().zip(basis).map(|(c, m)| c / scale(m)).collect(),
        Err(_) => vec![0.0; basis.len()],
    }
}

/// How a monomial is written: in a name (`L1sq_per_L4`) or a definition (`L1^2/L4`).
struct Style {
    sep: &'static str,
    per: &'static str,
    square: &'static str,
    power: &'static str,
}

const NAME: Style = Style {
    sep: "_",
    per: "_per_",
    square: "sq",
    power: "_pow",
};
const DEFINITION: Style = Style {
    sep: "*",
    per: "/",
    square: "^2",
    power: "^",
};

/// `L1`, `L1sq`, `L1_L2_per_L4`, `2`, `1/2`, `0.425100`: a monomial's text (empty for 1).
fn monomial_text(model: &Model, m: &Monomial, style: &Style) -> String {
    let c = m.coefficient;
    let number = match c {
        Number::Rational(r) if r.is_integer() => r.numer().abs().to_string(),
        Number::Rational(r) => format!("{}/{}", r.numer().abs(), r.denom()),
        Number::Float(v) => format!("{:.6}", v.abs()),
    };
    let factor = |p: usize, k: i32| {
        let name = &model.parameters[p].name;
        match k {
            1 => name.clone(),
            2 => format!("{name}{}", style.square),
            _ => format!("{name}{}{k}", style.power),
        }
    };
    // A unit coefficient is not written: `m_link3`, not `1_m_link3`.
    let mut up: Vec<String> = Vec::new();
    if c.to_f64().abs() != 1.0 {
        up.push(number);
    }
    up.extend(
        m.parameters
            .iter()
            .filter(|(_, k)| *k > 0)
            .map(|(p, k)| factor(*p, *k)),
    );
    let down: Vec<String> = m
        .parameters
        .iter()
        .filter(|(_, k)| *k < 0)
        .map(|(p, k)| factor(*p, -k))
        .collect();
    let mut text = up.join(style.sep);
    for d in down {
        if text.is_empty() {
            text.push('1');
        }
        text.push_str(style.per);
        text.push_str(&d);
    }
    text
}

/// `(L3_plus_thigh_length)` for several monomials; the sign of a single one is returned apart.
fn coefficient_text(
    model: &Model,
    c: &[Monomial],
    style: &Style,
    plus: &str,
    minus: &str,
) -> (bool, String) {
    if c.len() == 1 {
        let negative = c[0].coefficient.is_negative();
        return (negative, monomial_text(model, &c[0], style));
    }
    let mut s = String::from("(");
    for (i, m) in c.iter().enumerate() {
        let neg = m.coefficient.is_negative();
        if i > 0 || neg {
            s.push_str(if neg { minus } else { plus });
        }
        let text = monomial_text(model, m, style);
        s.push_str(if text.is_empty() { "1" } else { &text });
    }
    s.push(')');
    (false, s)
}

fn name_of(model: &Model, b: &BaseParameter) -> String {
    join_terms(model, b, &NAME, "_plus_", "_minus_", "_")
}

fn definition_of(model: &Model, b: &BaseParameter) -> String {
    join_terms(model, b, &DEFINITION, " + ", " - ", "*")
}

fn join_terms(
    model: &Model,
    b: &BaseParameter,
    style: &Style,
    plus: &str,
    minus: &str,
    times: &str,
) -> String {
    let standard = &model.regressor.parameters;
    let mut out = String::new();
    for (i, t) in b.terms.iter().enumerate() {
        let name = &standard[t.standard].name;
        if i == 0 {
            out.push_str(name);
            continue;
        }
        let (negative, text) = coefficient_text(model, &t.coefficient, style, plus, minus);
        out.push_str(if negative { minus } else { plus });
        if text.is_empty() {
            out.push_str(name);
        } else {
            out.push_str(&text);
            out.push_str(times);
            out.push_str(name);
        }
    }
    out
}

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
//! number; each β is fitted as a polynomial of degree ≤ 2 in those runtime parameters over
//! random parameter samples and verified at fresh ones, and every coefficient is recognised,
//! where it is one within 1e-9, as a small rational times 1, a parameter, a product of two or
//! a square (so that `L1` reads `L1` and is folded by the emitter as the spec's value). A
//! coefficient that is none of these stays the number fitted. Every random draw comes from a
//! fixed seed, so the generated code is reproducible.

use crate::eval::{Evaluator, Matrix};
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
/// Largest relative misfit of the fitted polynomial at fresh parameter samples.
const FITTED: f64 = 1e-7;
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
        "spec `{spec}`: the regrouping of `{dependent}` into `{base}` is not a polynomial of degree ≤ 2 in the runtime parameters {parameters} (misfit {misfit:.1e})"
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

/// One monomial of a regrouping coefficient: c · Π parameters (indices into
/// `Model::parameters`, a repeated index a square).
#[derive(Debug, Clone, PartialEq)]
pub struct Monomial {
    pub coefficient: Number,
    pub parameters: Vec<usize>,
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

    /// Sᵀ Y at `states` random consistent states: (rows, NS) row-major.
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
        let mut param_env: HashMap<SymbolId, f64> = HashMap::new();
        for p in &m.parameters {
            if let Some(v) = ev.params().get(&p.name) {
                param_env.insert(p.sym, *v);
            }
        }
        let (n, na, nc, ns) = (m.n(), m.na(), m.nc(), m.regressor.columns.len());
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
            let s = velocity_map(&asm.jacobian, n, na);
            let Some(s) = s else {
                last_reason = "Φ_p could not be solved".into();
                continue;
            };
            let qda: Vec<f64> = (0..na).map(|_| draws.between(-2.0, 2.0)).collect();
            let qdda: Vec<f64> = (0..na).map(|_| draws.between(-5.0, 5.0)).collect();
            let qd = &s * DVector::from_column_slice(&qda);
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
                        spec: spec(),
                        message: e.to_string(),
                    })
            };
            let first = run(&env)?;
            // q̈ = S q̈_a + Ṡq̇_a, Φ_p (Ṡq̇_a)_p = −Φ̇_q q̇.
            let mut qdd = &s * DVector::from_column_slice(&qdda);
            if nc > 0 {
                let phi_p = DMatrix::from_fn(nc, n - na, |r, c| asm.jacobian[(r, na + c)]);
                let rhs = DVector::from_iterator(nc, first[..nc].iter().map(|b| -b));
                let Some(x) = phi_p.lu().solve(&rhs) else {
                    last_reason = "Φ_p could not be solved".into();
                    continue;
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
                last_reason = "a non-finite regressor".into();
                continue;
            }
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
    for k in 0..y.ncols() {
        if !(norms[k] > ZERO_COLUMN * largest) {
            zero.push(k);
            continue;
        }
        let mut r: DVector<f64> = y.column(k) / norms[k];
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
    let yk = DMatrix::from_fn(y.nrows(), kept.len(), |r, j| y[(r, kept[j])]);
    let svd = yk.svd(true, true);
    let mut beta = DMatrix::zeros(dependent.len(), kept.len());
    for (i, d) in dependent.iter().enumerate() {
        let rhs = y.column(*d).into_owned();
        if let Ok(x) = svd.solve(&rhs, 0.0) {
            for j in 0..kept.len() {
                beta[(i, j)] = x[j];
            }
        }
    }
    beta
}

/// The runtime parameters the regressor depends on (directly or through derived ones).
fn runtime_geometry(model: &Model) -> Vec<usize> {
    let mut roots: Vec<ExprId> = model.regressor.columns.iter().flatten().copied().collect();
    roots.extend(&model.closures.jacobian.iter().flatten().copied().collect::<Vec<_>>());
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

/// Monomials of degree ≤ 2 over `vars` (indices into the model's parameters).
fn monomials(vars: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for (i, a) in vars.iter().enumerate() {
        out.push(vec![*a]);
        for b in &vars[i..] {
            out.push(vec![*a, *b]);
        }
    }
    out
}

fn monomial_value(m: &[usize], values: &[f64]) -> f64 {
    m.iter().map(|i| values[*i]).product()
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

/// A small rational r with |v − r| ≤ tol·max(1, |v|), denominators up to 24.
fn small_rational(v: f64, tol: f64) -> Option<Rational> {
    for den in 1..=24i128 {
        let num = (v * den as f64).round();
        if num.abs() > 1e6 {
            continue;
        }
        if (v - num / den as f64).abs() <= tol * v.abs().max(1.0) {
            return Rational::new(num as i128, den);
        }
    }
    None
}

/// `c` as a recognised monomial over the fixed parameters (times `known`, the runtime
/// monomial it multiplies), or the number itself.
fn recognise(c: f64, known: &[usize], fixed: &[(usize, f64)]) -> Monomial {
    let exact = |coefficient: Rational, extra: &[usize]| {
        let mut parameters = known.to_vec();
        parameters.extend(extra);
        parameters.sort_unstable();
        Monomial {
            coefficient: Number::Rational(coefficient),
            parameters,
        }
    };
    if let Some(r) = small_rational(c, RECOGNISED) {
        return exact(r, &[]);
    }
    for (i, (a, va)) in fixed.iter().enumerate() {
        if let Some(r) = small_rational(c / va, RECOGNISED) {
            return exact(r, &[*a]);
        }
        for (b, vb) in &fixed[i..] {
            if let Some(r) = small_rational(c / (va * vb), RECOGNISED) {
                return exact(r, &[*a, *b]);
            }
        }
    }
    Monomial {
        coefficient: Number::Float(c),
        parameters: known.to_vec(),
    }
}

impl BaseParameters {
    /// Finds the base parameters of `model`.
    pub fn find(model: &Model) -> Result<BaseParameters, IdentifyError> {
        let spec = model.linkage.name.clone();
        let standard = &model.regressor.parameters;
        let ns = standard.len();
        let na = model.na();
        let stacker = Stacker::new(model);
        let mut draws = Draws::new(0x5EED_0016);
        let defaults = BTreeMap::new();
        let states = states_for(ns, na);
        let y = stacker.stack(&defaults, states, &mut draws)?;
        let (kept, zero) = select(&y);
        let nonzero: Vec<usize> = (0..ns).filter(|k| !zero.contains(k)).collect();
        let (rank, _) = scaled_rank_and_condition(&y, &nonzero);
        let (kept_rank, condition) = scaled_rank_and_condition(&y, &kept);
        if rank != kept.len() || kept_rank != kept.len() {
            return Err(IdentifyError::Numeric {
                spec,
                message: format!(
                    "the rank-revealing step disagrees with the SVD: {} columns kept, rank {rank} of the standard stack, {kept_rank} of the kept",
                    kept.len()
                ),
            });
        }
        let dependent: Vec<usize> = nonzero
            .iter()
            .copied()
            .filter(|k| !kept.contains(k))
            .collect();
        let geometry = runtime_geometry(model);
        let fixed: Vec<(usize, f64)> = {
            let values = parameter_vector(model, &defaults).unwrap_or_default();
            model
                .parameters
                .iter()
                .enumerate()
                .filter(|(_, p)| !p.runtime)
                .filter_map(|(i, _)| values.get(i).map(|v| (i, *v)))
                .filter(|(_, v)| v.abs() > 1e-9 && v.is_finite())
                .collect()
        };
        // β(p): one value per parameter sample; with no runtime geometry one sample is exact.
        let basis = monomials(&geometry);
        let samples = if geometry.is_empty() {
            1
        } else {
            2 * basis.len() + 4
        };
        let checks = if geometry.is_empty() { 0 } else { 4 };
        let mut points: Vec<Vec<f64>> = Vec::new();
        let mut betas: Vec<DMatrix<f64>> = Vec::new();
        let mut tries = 0;
        while points.len() < samples + checks {
            tries += 1;
            if tries > 20 * (samples + checks) {
                return Err(IdentifyError::Numeric {
                    spec,
                    message: "no parameter sample around the defaults could be assembled".into(),
                });
            }
            let overrides: BTreeMap<String, f64> = if points.is_empty() {
                BTreeMap::new()
            } else {
                geometry
                    .iter()
                    .map(|i| {
                        let p = &model.linkage.parameters[*i];
                        let ParamKind::Runtime { default, min, max } = p.kind else {
                            unreachable!("runtime geometry holds runtime parameters only")
                        };
                        let half = if default.abs() > 1e-6 {
                            SPREAD * default.abs()
                        } else {
                            SPREAD * (max - min).min(1.0)
                        };
                        let lo = (default - half).max(min);
                        let hi = (default + half).min(max);
                        (p.name.clone(), draws.between(lo, hi))
                    })
                    .collect()
            };
            let Some(values) = parameter_vector(model, &overrides) else {
                continue;
            };
            let Ok(y) = stacker.stack(&overrides, states_for(kept.len() + dependent.len(), na), &mut draws)
            else {
                continue;
            };
            betas.push(regrouping(&y, &kept, &dependent));
            points.push(values);
        }
        let mut parameters: Vec<BaseParameter> = kept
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
        for (i, d) in dependent.iter().enumerate() {
            for (j, base) in parameters.iter_mut().enumerate() {
                let values: Vec<f64> = betas.iter().map(|b| b[(i, j)]).collect();
                let scale = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if scale <= 1e-10 {
                    continue;
                }
                let coefficient = if geometry.is_empty() {
                    vec![recognise(values[0], &[], &fixed)]
                } else {
                    let fit = fit_polynomial(&basis, &points, &values, samples);
                    let misfit = (samples..points.len())
                        .map(|s| {
                            let v: f64 = fit
                                .iter()
                                .zip(&basis)
                                .map(|(c, m)| c * monomial_value(m, &points[s]))
                                .sum();
                            (v - values[s]).abs() / scale
                        })
                        .fold(0.0, f64::max);
                    if !(misfit <= FITTED) {
                        return Err(IdentifyError::NotPolynomial {
                            spec,
                            dependent: standard[*d].name.clone(),
                            base: standard[base.column].name.clone(),
                            parameters: geometry
                                .iter()
                                .map(|g| format!("`{}`", model.parameters[*g].name))
                                .collect::<Vec<_>>()
                                .join(", "),
                            misfit,
                        });
                    }
                    fit.iter()
                        .zip(&basis)
                        .filter(|(c, _)| c.abs() > 1e-9 * scale)
                        .map(|(c, m)| recognise(*c, m, &fixed))
                        .collect()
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
            unidentifiable: zero,
            rank,
            condition,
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
            f.extend(m.parameters.iter().map(|p| arena.sym(model.parameters[*p].sym)));
            arena.mul(&f)
        })
        .collect();
    arena.add(&terms)
}

/// Least squares of `values[..samples]` over the monomials at `points`.
fn fit_polynomial(
    basis: &[Vec<usize>],
    points: &[Vec<f64>],
    values: &[f64],
    samples: usize,
) -> Vec<f64> {
    let a = DMatrix::from_fn(samples, basis.len(), |s, k| {
        monomial_value(&basis[k], &points[s])
    });
    let b = DVector::from_column_slice(&values[..samples]);
    match a.svd(true, true).solve(&b, 0.0) {
        Ok(x) => x.iter().copied().collect(),
        Err(_) => vec![0.0; basis.len()],
    }
}

/// `L1`, `L1sq`, `L1_L2`, `2`, `1/2`, `0.4251`: a monomial's text (`*` in a definition).
fn monomial_text(model: &Model, m: &Monomial, sep: &str, square: &str) -> String {
    let mut parts = Vec::new();
    let c = m.coefficient;
    let number = match c {
        Number::Rational(r) if r.is_integer() => r.numer().abs().to_string(),
        Number::Rational(r) => format!("{}/{}", r.numer().abs(), r.denom()),
        Number::Float(v) => format!("{:.6}", v.abs()),
    };
    // A unit coefficient is not written: `m_link3`, not `1_m_link3`.
    if c.to_f64().abs() != 1.0 {
        parts.push(number);
    }
    let mut i = 0;
    while i < m.parameters.len() {
        let p = &model.parameters[m.parameters[i]].name;
        if i + 1 < m.parameters.len() && m.parameters[i + 1] == m.parameters[i] {
            parts.push(format!("{p}{square}"));
            i += 2;
        } else {
            parts.push(p.clone());
            i += 1;
        }
    }
    parts.join(sep)
}

/// `(L3_plus_thigh_length)` for several monomials; the sign of a single one is returned apart.
fn coefficient_text(model: &Model, c: &[Monomial], sep: &str, square: &str, plus: &str, minus: &str) -> (bool, String) {
    if c.len() == 1 {
        let negative = c[0].coefficient.is_negative();
        return (negative, monomial_text(model, &c[0], sep, square));
    }
    let mut s = String::from("(");
    for (i, m) in c.iter().enumerate() {
        let neg = m.coefficient.is_negative();
        if i > 0 || neg {
            s.push_str(if neg { minus } else { plus });
        }
        let text = monomial_text(model, m, sep, square);
        s.push_str(if text.is_empty() { "1" } else { &text });
    }
    s.push(')');
    (false, s)
}

fn name_of(model: &Model, b: &BaseParameter) -> String {
    join_terms(model, b, "_", "sq", "_plus_", "_minus_", "_")
}

fn definition_of(model: &Model, b: &BaseParameter) -> String {
    join_terms(model, b, "*", "^2", " + ", " - ", "*")
}

fn join_terms(
    model: &Model,
    b: &BaseParameter,
    sep: &str,
    square: &str,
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
        let (negative, text) = coefficient_text(model, &t.coefficient, sep, square, plus, minus);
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

//! Dependent closure equations: a mechanism that moves by its geometry (a Bennett linkage, a
//! spatial 4R whose revolute cut writes 5 equations on 2 passive coordinates) has closure
//! equations whose rank is below their count, which no count can see. When the count says
//! over-constrained (more closure rows than passive coordinates), the rank of Φ_q is found
//! numerically at assembled states and the dependent rows are chosen to be dropped.
//!
//! States: random coordinates in the sampling box (joint limits, else ±π or ±0.5 m) at the
//! spec's parameter defaults, projected onto Φ = 0 by minimum-norm Gauss–Newton steps
//! Δq = −Φ_qᵀ (Φ_q Φ_qᵀ + μI)⁻¹ Φ (μ a 10⁻¹² fraction of the diagonal: the pseudo-inverse step,
//! regularised for the rank deficiency it is there to find), [`STATES`] of them. At each state
//! the rows are taken in spec order and kept when independent of the rows kept before them
//! (Gram–Schmidt, twice): a row whose part outside the kept rows' span is below [`DEPENDENT`]
//! of its own norm is dependent, above [`INDEPENDENT`] independent; in between the state is
//! too close to a singularity to tell and another is drawn. The test is made on the passive
//! columns Φ_p (what the loop solve inverts) and the rank also on the whole Φ_q: they must
//! agree (else the actuated coordinates are themselves constrained). The rank and the kept
//! rows must be the same at every state; mobility = coordinates − rank must be the number of
//! actuated coordinates. Anything else is a [`RedundancyError`] naming the closures.

use crate::sym::{Arena, ExprId, Program, SymbolId};
use model_spec::{JointType, Linkage};
use std::collections::{BTreeMap, HashMap};

use super::symbols::{CoordinateSymbols, ParameterSymbol};

/// Assembled states the rank is found at.
pub const STATES: usize = 8;
/// Draws before giving up on finding [`STATES`] assembled, clear-cut states.
const ATTEMPTS: usize = 200;
/// Relative remainder below which a row is dependent on the rows kept before it. Assembled
/// states close Φ to about 10⁻¹⁵, so a dependent row's remainder is of that order.
pub const DEPENDENT: f64 = 1e-9;
/// Relative remainder above which a row is independent; between the two, the state is too
/// near a singularity to tell.
pub const INDEPENDENT: f64 = 1e-6;
/// Largest |Φ| entry at which a projected state counts as assembled.
const CLOSED: f64 = 1e-13;

/// What the rank analysis found: the rows kept (indices into the stacked Φ as the closures
/// write it), in order, and the rank.
#[derive(Debug, Clone, PartialEq)]
pub struct RowSelection {
    pub rank: usize,
    pub kept: Vec<usize>,
    pub states: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RedundancyError {
    #[error(
        "{closures}: the mechanism does not assemble at the spec's parameter values ({assembled} of {needed} random states closed), so the rank of its {equations} closure equations cannot be found"
    )]
    NoStates {
        closures: String,
        equations: usize,
        assembled: usize,
        needed: usize,
    },
    #[error(
        "{closures}: the rank of the closure equations is not the same at every assembled state ({ranks}): the mechanism changes its mobility, which is not supported"
    )]
    RankNotConstant { closures: String, ranks: String },
    #[error(
        "{closures}: {equations} closure equations of rank {rank} leave mobility {mobility} (coordinates {n} − rank {rank}), but {actuated} coordinate(s) are actuated{why}"
    )]
    Mobility {
        closures: String,
        equations: usize,
        rank: usize,
        n: usize,
        mobility: i64,
        actuated: usize,
        why: String,
    },
    #[error(
        "{closures}: no one set of {rank} independent closure rows holds at every assembled state, so the dependent rows cannot be dropped consistently"
    )]
    NoConsistentRows { closures: String, rank: usize },
}

/// Whether the closures write more equations than there are passive coordinates.
pub fn over_constrained_by_count(linkage: &Linkage, equations: usize) -> bool {
    equations > linkage.joints.len() - linkage.actuated_count()
}

/// The rows to keep, found from Φ and Φ_q (every row, model-order columns) at assembled states.
pub fn select_rows(
    arena: &Arena,
    linkage: &Linkage,
    parameters: &[ParameterSymbol],
    coords: &[CoordinateSymbols],
    residual: &[ExprId],
    jacobian: &[Vec<ExprId>],
) -> Result<RowSelection, RedundancyError> {
    let closures = closure_list(linkage);
    let (m, n) = (residual.len(), coords.len());
    let na = coords.iter().filter(|c| c.actuated).count();
    let values = linkage
        .parameter_values(&BTreeMap::new())
        .unwrap_or_default();
    let mut env: HashMap<SymbolId, f64> = parameters
        .iter()
        .filter_map(|p| values.get(&p.name).map(|v| (p.sym, *v)))
        .collect();
    let mut roots = residual.to_vec();
    roots.extend(jacobian.iter().flatten());
    let program = Program::new(arena, &roots);
    let mut evaluate = |q: &[f64]| -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
        for (c, v) in coords.iter().zip(q) {
            env.insert(c.q, *v);
        }
        let out = program.run(arena, &|s| env.get(&s).copied()).ok()?;
        if out.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let rows = (0..m).map(|r| out[m + r * n..m + (r + 1) * n].to_vec());
        Some((out[..m].to_vec(), rows.collect()))
    };
    let boxes: Vec<(f64, f64)> = coords
        .iter()
        .map(|c| {
            let j = &linkage.joints[c.joint];
            j.limits.unwrap_or(match j.joint_type {
                JointType::Prismatic => (-0.5, 0.5),
                _ => (-std::f64::consts::PI, std::f64::consts::PI),
            })
        })
        .collect();
    let mut rng = SplitMix(0x005e_ed0f_7a4c);
    let mut found: Vec<(Vec<usize>, usize)> = Vec::new();
    let mut jacobians: Vec<Vec<Vec<f64>>> = Vec::new();
    for _ in 0..ATTEMPTS {
        if found.len() == STATES {
            break;
        }
        let start: Vec<f64> = boxes
            .iter()
            .map(|(lo, hi)| lo + (hi - lo) * rng.uniform())
            .collect();
        let Some(j) = project(&mut evaluate, start) else {
            continue;
        };
        let passive: Vec<Vec<f64>> = j.iter().map(|row| row[na..].to_vec()).collect();
        let (Some(kept), Some(full)) = (independent_rows(&passive), independent_rows(&j)) else {
            continue;
        };
        found.push((kept, full.len()));
        jacobians.push(passive);
    }
    if found.len() < STATES {
        return Err(RedundancyError::NoStates {
            closures,
            equations: m,
            assembled: found.len(),
            needed: STATES,
        });
    }
    let ranks: Vec<(usize, usize)> = found.iter().map(|(k, f)| (k.len(), *f)).collect();
    if ranks.iter().any(|r| *r != ranks[0]) {
        let list: Vec<String> = ranks.iter().map(|(p, _)| p.to_string()).collect();
        return Err(RedundancyError::RankNotConstant {
            closures,
            ranks: list.join(", "),
        });
    }
    let (rank, full_rank) = ranks[0];
    let mobility = n as i64 - full_rank as i64;
    if rank != full_rank || mobility != na as i64 {
        let why = if rank != full_rank {
            format!(
                "; the passive columns have rank {rank} only, so the closures constrain the actuated coordinates themselves"
            )
        } else if full_rank == m {
            "; the equations are independent: the mechanism is over-constrained, not movable by its geometry".to_string()
        } else {
            String::new()
        };
        return Err(RedundancyError::Mobility {
            closures,
            equations: m,
            rank: full_rank,
            n,
            mobility,
            actuated: na,
            why,
        });
    }
    // The rows kept at the first state, unless they are dependent somewhere else: then each
    // other state's choice in turn.
    for (kept, _) in &found {
        let everywhere = jacobians.iter().all(|j| {
            let rows: Vec<Vec<f64>> = kept.iter().map(|r| j[*r].clone()).collect();
            independent_rows(&rows).is_some_and(|k| k.len() == kept.len())
        });
        if everywhere {
            return Ok(RowSelection {
                rank,
                kept: kept.clone(),
                states: found.len(),
            });
        }
    }
    Err(RedundancyError::NoConsistentRows { closures, rank })
}

/// "closure `axis3`" or "closures `a`, `b`".
fn closure_list(linkage: &Linkage) -> String {
    let names: Vec<String> = linkage
        .closures
        .iter()
        .map(|c| format!("`{}`", c.name))
        .collect();
    let plural = if names.len() == 1 { "" } else { "s" };
    format!("closure{plural} {}", names.join(", "))
}

/// Minimum-norm Gauss–Newton from `q` onto Φ = 0; the Jacobian rows there, if it closes.
fn project(
    evaluate: &mut impl FnMut(&[f64]) -> Option<(Vec<f64>, Vec<Vec<f64>>)>,
    mut q: Vec<f64>,
) -> Option<Vec<Vec<f64>>> {
    for _ in 0..60 {
        let (r, j) = evaluate(&q)?;
        if r.iter().all(|v| v.abs() < CLOSED) {
            return Some(j);
        }
        let m = r.len();
        // (J Jᵀ + μI) y = Φ, then Δq = −Jᵀ y.
        let mut a: Vec<Vec<f64>> = (0..m)
            .map(|i| (0..m).map(|k| dot(&j[i], &j[k])).collect())
            .collect();
        let scale = (0..m).map(|i| a[i][i]).fold(0.0f64, f64::max).max(1e-300);
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += 1e-12 * scale;
        }
        let y = gauss_solve(a, r)?;
        for (k, x) in q.iter_mut().enumerate() {
            *x -= (0..m).map(|i| j[i][k] * y[i]).sum::<f64>();
        }
    }
    None
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Gaussian elimination with partial pivoting; `None` on a zero pivot.
fn gauss_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let m = b.len();
    for col in 0..m {
        let pivot = (col..m).max_by(|x, y| a[*x][col].abs().total_cmp(&a[*y][col].abs()))?;
        if a[pivot][col] == 0.0 || !a[pivot][col].is_finite() {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        let (top, bottom) = a.split_at_mut(col + 1);
        let pivot_row = &top[col];
        for (r, row) in bottom.iter_mut().enumerate() {
            let f = row[col] / pivot_row[col];
            for (x, p) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[col + 1 + r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; m];
    for r in (0..m).rev() {
        let s: f64 = (r + 1..m).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The rows (in order) independent of the rows kept before them, or `None` when some row is
/// neither clearly dependent nor clearly independent.
pub fn independent_rows(rows: &[Vec<f64>]) -> Option<Vec<usize>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut kept = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let norm = dot(row, row).sqrt();
        if norm == 0.0 {
            continue;
        }
        let mut v = row.clone();
        for _ in 0..2 {
            for b in &basis {
                let d = dot(&v, b);
                for (x, y) in v.iter_mut().zip(b) {
                    *x -= d * y;
                }
            }
        }
        let rest = dot(&v, &v).sqrt();
        let relative = rest / norm;
        if relative > INDEPENDENT {
            basis.push(v.iter().map(|x| x / rest).collect());
            kept.push(i);
        } else if relative > DEPENDENT {
            return None;
        }
    }
    Some(kept)
}

/// splitmix64 (Steele, Lea & Flood 2014): the same states on every machine.
struct SplitMix(u64);

impl SplitMix {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

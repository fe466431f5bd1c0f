//! A reference state: an actuated position to evaluate or export at when none is given. The
//! midpoints of the actuated joints' limits come first; when the loops cannot close there (the
//! five-bar at Q1 = Q2 = 0 folds one chain inside the other), or close only outside the passive
//! joints' limits or near a singularity, a deterministic Halton sample of the limits' box is
//! searched for the acceptable state nearest the midpoints.
//!
//! The search visits the candidates nearest first and stops at the first acceptable one (none
//! further can be nearer), and assembles each with the Newton guesses around the midpoints only
//! ([`Seeds::Near`], a prefix of a full assembly's guesses: a state it accepts is assembled
//! the same way by [`Evaluator::assemble`] afterwards). The 7R loop of
//! model-gen/tests/cut_joints.rs, whose every state is near-singular by this measure, so that
//! all 512 candidates are scored, took 32 s of CPU in `eval` with every seed (and every Newton
//! start run to its last iteration); 2.3 s this way, with the stalled starts cut short.

use super::assembly::Seeds;
use super::{EvalError, Evaluator};

/// Halton points tried after the midpoints.
const CANDIDATES: usize = 512;
/// Below this transmission (|normalised det Φ_p|) a state is acceptable only if nothing better
/// is found.
const GOOD_TRANSMISSION: f64 = 0.2;
/// Prime bases of the Halton sequence, one per actuated coordinate.
const PRIMES: [u64; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// How good a candidate state is: (penalised, distance² from the midpoints), lower is better.
type Score = (bool, f64);

/// Scores an actuated state, assembling it with the given seeds.
type Scorer<'a> = &'a dyn Fn(&[f64], Seeds) -> Result<Score, EvalError>;

/// The radical inverse of `index` in `base`: the `index`-th Halton coordinate in [0, 1).
fn radical_inverse(mut index: u64, base: u64) -> f64 {
    let (mut out, mut f) = (0.0, 1.0 / base as f64);
    while index > 0 {
        out += f * (index % base) as f64;
        index /= base;
        f /= base as f64;
    }
    out
}

impl Evaluator<'_> {
    /// The acceptable actuated state nearest the midpoints of the actuated joint limits (the
    /// midpoints themselves when they are acceptable). Fails with the midpoints' error when no
    /// sampled state assembles.
    pub fn reference_state(&self) -> Result<Vec<f64>, EvalError> {
        let model = self.model();
        let na = model.na();
        let mid: Vec<f64> = self.limit_midpoints()[..na].to_vec();
        // The box to search: the limits, or a turn (angles) / a metre (lengths) around 0.
        let spans: Vec<(f64, f64)> = (0..na)
            .map(|i| {
                let joint = &model.linkage.joints[model.coordinates[i].joint];
                joint.limits.unwrap_or(if self.is_angle(i) {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                } else {
                    (-0.5, 0.5)
                })
            })
            .collect();
        let distance = |qa: &[f64]| -> f64 {
            qa.iter()
                .zip(&mid)
                .zip(&spans)
                .map(|((q, m), (lo, hi))| ((q - m) / (hi - lo)).powi(2))
                .sum()
        };
        // (penalised, distance²) of an assembled state, lower is better.
        let score = |qa: &[f64], seeds: Seeds| -> Result<Score, EvalError> {
            let asm = self.assemble_with(qa, seeds)?;
            let penalised = !asm.outside_limits.is_empty() || asm.transmission < GOOD_TRANSMISSION;
            Ok((penalised, distance(qa)))
        };
        let first_error = match score(&mid, Seeds::All) {
            Ok((false, _)) => return Ok(mid),
            Ok(s) => {
                let mut best = (s, mid.clone());
                self.search(&spans, &distance, &score, &mut best);
                return Ok(best.1);
            }
            Err(e) => e,
        };
        let mut best = ((true, f64::INFINITY), mid.clone());
        self.search(&spans, &distance, &score, &mut best);
        if best.0.1.is_finite() {
            Ok(best.1)
        } else {
            Err(first_error)
        }
    }

    fn search(
        &self,
        spans: &[(f64, f64)],
        distance: &dyn Fn(&[f64]) -> f64,
        score: Scorer,
        best: &mut (Score, Vec<f64>),
    ) {
        if spans.len() > PRIMES.len() {
            return;
        }
        let mut candidates: Vec<(f64, Vec<f64>)> = (1..=CANDIDATES as u64)
            .map(|index| {
                let qa: Vec<f64> = spans
                    .iter()
                    .zip(PRIMES)
                    .map(|((lo, hi), base)| lo + (hi - lo) * radical_inverse(index, base))
                    .collect();
                (distance(&qa), qa)
            })
            .collect();
        // Nearest first; the sort is stable, so equal distances keep the sequence's order.
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, qa) in candidates {
            if let Ok(s) = score(&qa, Seeds::Near)
                && (s.0, s.1) < (best.0.0, best.0.1)
            {
                *best = (s, qa);
                if !s.0 {
                    // Acceptable, and every later candidate is farther.
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::radical_inverse;

    #[test]
    fn halton_coordinates_are_the_radical_inverses() {
        assert_eq!(radical_inverse(1, 2), 0.5);
        assert_eq!(radical_inverse(2, 2), 0.25);
        assert_eq!(radical_inverse(3, 2), 0.75);
        assert!((radical_inverse(5, 3) - (2.0 / 3.0 + 1.0 / 9.0)).abs() < 1e-15);
    }
}

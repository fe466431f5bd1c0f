//! Reproducible random consistent states: a small deterministic PRNG (splitmix64), a default
//! assembled configuration found by multistart Newton in the spec's assembly modes, and random
//! states reached from it by continuation in the actuated coordinates (so every state lies on
//! the default assembly branch), rejecting states near a parallel singularity.

use crate::dynamics::check_len;
use crate::error::Error;
use crate::model::NumericModel;
use nalgebra::DVector;
use std::f64::consts::PI;

/// splitmix64 (Steele, Lea & Flood 2014): tiny, fast, and the same sequence on every machine.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// A consistent state: q closes every loop, q̇ = S q̇_a.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    pub q: DVector<f64>,
    pub qd_a: DVector<f64>,
    pub qd: DVector<f64>,
}

/// Which closed configurations count as usable states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Acceptance {
    /// Configurations with a smaller transmission index are rejected.
    pub min_transmission: f64,
    /// Whether the passive coordinates must lie within their spec limits too (the actuated
    /// ones always do: they are drawn there).
    pub passive_limits: bool,
}

impl Default for Acceptance {
    fn default() -> Acceptance {
        Acceptance {
            min_transmission: 0.2,
            passive_limits: true,
        }
    }
}

/// Largest change of an actuated coordinate per continuation step (rad, or m per length
/// scale).
const CONTINUATION_STEP: f64 = 0.05;

impl NumericModel {
    /// The range random values of coordinate `k` are drawn from: its limits, else ±π for a
    /// revolute and ± the length scale for a prismatic coordinate.
    pub fn sampling_range(&self, k: usize) -> (f64, f64) {
        match self.limits.get(k).copied().flatten() {
            Some(range) => range,
            None if self.prismatic.get(k).copied().unwrap_or(false) => {
                (-self.length_scale, self.length_scale)
            }
            None => (-PI, PI),
        }
    }

    /// Whether every coordinate lies within its spec limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.within_limits_of(q, q.len())
    }

    /// Whether the first `count` coordinates lie within their spec limits.
    fn within_limits_of(&self, q: &[f64], count: usize) -> bool {
        q.iter()
            .zip(&self.limits)
            .take(count)
            .all(|(v, l)| match l {
                Some((lo, hi)) => *v >= *lo && *v <= *hi,
                None => true,
            })
    }

    /// A configuration that closes every loop in the default assembly modes and passes
    /// `accept`: Newton from random starts, the first with the actuated coordinates at
    /// mid-range.
    pub fn assemble(
        &self,
        rng: &mut SplitMix64,
        accept: Acceptance,
    ) -> Result<DVector<f64>, Error> {
        const ATTEMPTS: usize = 400;
        let n = self.n();
        let mut last = String::from("no attempt");
        for attempt in 0..ATTEMPTS {
            let guess: Vec<f64> = (0..n)
                .map(|k| {
                    let (lo, hi) = self.sampling_range(k);
                    if attempt == 0 && k < self.na() {
                        0.5 * (lo + hi)
                    } else {
                        rng.range(lo, hi)
                    }
                })
                .collect();
            match self.passive_coordinates(&guess[..self.na()], &guess) {
                Ok(mut q) => {
                    self.wrap_passive_angles(&mut q);
                    match self.acceptable(q.as_slice(), accept) {
                        Ok(()) => return Ok(q),
                        Err(why) => last = why,
                    }
                }
                Err(e) => last = e.to_string(),
            }
        }
        Err(Error::NoState {
            attempts: ATTEMPTS,
            last,
        })
    }

    /// Shifts passive revolute angles by whole turns into their limits (into (−π, π] without
    /// limits): Newton may land on an equivalent angle a turn away.
    pub fn wrap_passive_angles(&self, q: &mut DVector<f64>) {
        let turn = 2.0 * PI;
        for k in self.na()..self.n().min(q.len()) {
            if self.prismatic[k] {
                continue;
            }
            let (lo, hi) = self.limits[k].unwrap_or((-PI, PI));
            let shifted = q[k] - turn * ((q[k] - lo) / turn).floor();
            if shifted <= hi {
                q[k] = shifted;
            }
        }
    }

    /// Why a configuration is not a usable state, if it is not.
    fn acceptable(&self, q: &[f64], accept: Acceptance) -> Result<(), String> {
        let checked = if accept.passive_limits {
            self.n()
        } else {
            self.na()
        };
        if !self.within_limits_of(q, checked) {
            return Err("outside the joint limits".into());
        }
        let min_transmission = accept.min_transmission;
        if !self.in_default_assembly(q).map_err(|e| e.to_string())? {
            return Err("not in the default assembly mode".into());
        }
        let t = self.transmission(q).map_err(|e| e.to_string())?;
        if t < min_transmission {
            return Err(format!("transmission {t:.3} below {min_transmission}"));
        }
        Ok(())
    }

    /// Follows the assembly branch from the closed configuration `from` to the actuated
    /// coordinates `qa` in small steps, refusing to pass close to a singularity.
    pub fn continue_to(
        &self,
        from: &[f64],
        qa: &[f64],
        min_transmission: f64,
    ) -> Result<DVector<f64>, Error> {
        check_len("from", from, self.n())?;
        check_len("qa", qa, self.na())?;
        let na = self.na();
        let start = DVector::from_column_slice(&from[..na]);
        let target = DVector::from_column_slice(qa);
        let scale: Vec<f64> = (0..na)
            .map(|k| {
                if self.prismatic[k] {
                    self.length_scale
                } else {
                    1.0
                }
            })
            .collect();
        let distance = (0..na)
            .map(|k| ((target[k] - start[k]) / scale[k]).abs())
            .fold(0.0, f64::max);
        let steps = ((distance / CONTINUATION_STEP).ceil() as usize).max(1);
        let mut q = DVector::from_column_slice(from);
        for s in 1..=steps {
            let t = s as f64 / steps as f64;
            let qa_s = &start + (&target - &start) * t;
            q = self.passive_coordinates(qa_s.as_slice(), q.as_slice())?;
            let measure = self.transmission(q.as_slice())?;
            if measure < 0.5 * min_transmission {
                return Err(Error::Singular { measure });
            }
        }
        Ok(q)
    }
}

/// Draws random consistent states of one model on its default assembly branch.
#[derive(Debug, Clone)]
pub struct StateSampler<'m> {
    model: &'m NumericModel,
    rng: SplitMix64,
    reference: DVector<f64>,
    accept: Acceptance,
    /// Actuated velocities are uniform in ±speed (rad/s; length scale per s for prismatic).
    pub speed: f64,
}

impl<'m> StateSampler<'m> {
    /// A sampler with its own seed and the default acceptance (transmission ≥ 0.2, every
    /// coordinate within its limits); finds the reference assembly first.
    pub fn new(model: &'m NumericModel, seed: u64) -> Result<StateSampler<'m>, Error> {
        StateSampler::with_acceptance(model, seed, Acceptance::default())
    }

    pub fn with_acceptance(
        model: &'m NumericModel,
        seed: u64,
        accept: Acceptance,
    ) -> Result<StateSampler<'m>, Error> {
        let mut rng = SplitMix64::new(seed);
        let reference = model.assemble(&mut rng, accept)?;
        Ok(StateSampler {
            model,
            rng,
            reference,
            accept,
            speed: 1.0,
        })
    }

    /// Which states this sampler accepts.
    pub fn acceptance(&self) -> Acceptance {
        self.accept
    }

    /// The assembled configuration random states are continued from.
    pub fn reference(&self) -> &DVector<f64> {
        &self.reference
    }

    /// A random configuration on the default branch (actuated coordinates uniform in their
    /// sampling ranges), within limits and away from singularities.
    pub fn configuration(&mut self) -> Result<DVector<f64>, Error> {
        const ATTEMPTS: usize = 200;
        let m = self.model;
        let mut last = String::from("no attempt");
        for _ in 0..ATTEMPTS {
            let qa: Vec<f64> = (0..m.na())
                .map(|k| {
                    let (lo, hi) = m.sampling_range(k);
                    self.rng.range(lo, hi)
                })
                .collect();
            let q = if m.nc() == 0 {
                DVector::from_vec(qa)
            } else {
                match m.continue_to(self.reference.as_slice(), &qa, self.accept.min_transmission) {
                    Ok(mut q) => {
                        m.wrap_passive_angles(&mut q);
                        q
                    }
                    Err(e) => {
                        last = e.to_string();
                        continue;
                    }
                }
            };
            match m.acceptable(q.as_slice(), self.accept) {
                Ok(()) => return Ok(q),
                Err(why) => last = why,
            }
        }
        Err(Error::NoState {
            attempts: ATTEMPTS,
            last,
        })
    }

    /// A rest configuration on the default branch (see `NumericModel::rest_configuration`):
    /// descends from the reference and then from random configurations until one reaches a
    /// point where |G_r| is below `tolerance` (a descent can end on a singularity when the
    /// branch's lowest point there is one).
    pub fn rest(&mut self, tolerance: f64) -> Result<DVector<f64>, Error> {
        const ATTEMPTS: usize = 12;
        let mut start = self.reference.clone();
        let mut last = String::from("no attempt");
        for _ in 0..ATTEMPTS {
            match self
                .model
                .rest_configuration(start.as_slice(), self.accept.min_transmission)
            {
                Ok(q) => {
                    let g = self.model.reduced_gravity(q.as_slice())?.amax();
                    if g < tolerance {
                        return Ok(q);
                    }
                    last = format!("descent stopped with |G_r| = {g:e}");
                }
                Err(e) => last = e.to_string(),
            }
            start = self.configuration()?;
        }
        Err(Error::NoState {
            attempts: ATTEMPTS,
            last,
        })
    }

    /// A random consistent state: a random configuration and random actuated velocities.
    pub fn state(&mut self) -> Result<State, Error> {
        let q = self.configuration()?;
        let m = self.model;
        let qd_a = DVector::from_fn(m.na(), |k, _| {
            let scale = if m.prismatic[k] { m.length_scale } else { 1.0 };
            self.rng.range(-self.speed, self.speed) * scale
        });
        let qd = m.velocities(q.as_slice(), qd_a.as_slice())?;
        Ok(State { q, qd_a, qd })
    }

    /// A random vector uniform in ±scale (for torques, accelerations).
    pub fn vector(&mut self, len: usize, scale: f64) -> DVector<f64> {
        DVector::from_fn(len, |_, _| self.rng.range(-scale, scale))
    }
}

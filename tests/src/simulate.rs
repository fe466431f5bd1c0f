//! Time integration of the reduced dynamics for energy and power checks: classic RK4 on the
//! state (q, q̇_a, W), q̇ = S q̇_a, q̈_a from the forward dynamics, Ẇ = τᵀ q̇_a the work done by
//! the actuators, with q projected back onto Φ = 0 (Newton on the passive coordinates) after
//! every step.

use crate::error::Error;
use crate::model::NumericModel;
use nalgebra::DVector;

/// The state after one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub q: DVector<f64>,
    pub qd_a: DVector<f64>,
    /// K + V.
    pub energy: f64,
    pub kinetic: f64,
    /// ∫ τᵀ q̇_a dt since the start.
    pub work: f64,
    /// Transmission index (distance from a parallel singularity).
    pub transmission: f64,
}

/// Actuator torques as a function of (t, q, q̇_a).
pub trait Torque {
    fn torque(&mut self, t: f64, q: &[f64], qd_a: &[f64]) -> DVector<f64>;
}

/// No actuation: free motion.
#[derive(Debug, Clone, Copy)]
pub struct Free(pub usize);

impl Torque for Free {
    fn torque(&mut self, _t: f64, _q: &[f64], _qd_a: &[f64]) -> DVector<f64> {
        DVector::zeros(self.0)
    }
}

impl<F: FnMut(f64, &[f64], &[f64]) -> DVector<f64>> Torque for F {
    fn torque(&mut self, t: f64, q: &[f64], qd_a: &[f64]) -> DVector<f64> {
        self(t, q, qd_a)
    }
}

struct Rate {
    qd: DVector<f64>,
    qdd_a: DVector<f64>,
    power: f64,
}

impl NumericModel {
    fn rate(
        &self,
        torque: &mut impl Torque,
        t: f64,
        q: &DVector<f64>,
        qd_a: &DVector<f64>,
    ) -> Result<Rate, Error> {
        let tau = torque.torque(t, q.as_slice(), qd_a.as_slice());
        Ok(Rate {
            qd: self.velocities(q.as_slice(), qd_a.as_slice())?,
            qdd_a: self.forward_dynamics(q.as_slice(), qd_a.as_slice(), tau.as_slice())?,
            power: tau.dot(qd_a),
        })
    }

    /// K + V at a closed configuration moving with q̇_a.
    pub fn energy(&self, q: &[f64], qd_a: &[f64]) -> Result<(f64, f64), Error> {
        let qd = self.velocities(q, qd_a)?;
        let kinetic = self.kinetic_energy(q, qd.as_slice())?;
        Ok((kinetic + self.potential_energy(q)?, kinetic))
    }

    fn sample(
        &self,
        t: f64,
        q: DVector<f64>,
        qd_a: DVector<f64>,
        work: f64,
    ) -> Result<Sample, Error> {
        let (energy, kinetic) = self.energy(q.as_slice(), qd_a.as_slice())?;
        Ok(Sample {
            t,
            transmission: self.transmission(q.as_slice())?,
            q,
            qd_a,
            energy,
            kinetic,
            work,
        })
    }

    /// Integrates from the closed state (q0, q̇_a0) for `duration` s in steps of `dt`; returns
    /// the initial sample followed by one per step.
    pub fn simulate(
        &self,
        q0: &[f64],
        qd_a0: &[f64],
        dt: f64,
        duration: f64,
        mut torque: impl Torque,
    ) -> Result<Vec<Sample>, Error> {
        if !(dt > 0.0 && duration >= 0.0 && dt.is_finite() && duration.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("time step {dt} s / duration {duration} s"),
            });
        }
        let steps = (duration / dt).round() as usize;
        let mut samples = Vec::with_capacity(steps + 1);
        let mut q = self.passive_coordinates(&q0[..self.na().min(q0.len())], q0)?;
        let mut qd_a = DVector::from_column_slice(qd_a0);
        let mut work = 0.0;
        samples.push(self.sample(0.0, q.clone(), qd_a.clone(), work)?);
        for step in 0..steps {
            let t = step as f64 * dt;
            let during = |source| Error::During {
                t,
                source: Box::new(source),
            };
            let k1 = self.rate(&mut torque, t, &q, &qd_a).map_err(during)?;
            let k2 = self
                .rate(
                    &mut torque,
                    t + 0.5 * dt,
                    &(&q + &k1.qd * (0.5 * dt)),
                    &(&qd_a + &k1.qdd_a * (0.5 * dt)),
                )
                .map_err(during)?;
            let k3 = self
                .rate(
                    &mut torque,
                    t + 0.5 * dt,
                    &(&q + &k2.qd * (0.5 * dt)),
                    &(&qd_a + &k2.qdd_a * (0.5 * dt)),
                )
                .map_err(during)?;
            let k4 = self
                .rate(
                    &mut torque,
                    t + dt,
                    &(&q + &k3.qd * dt),
                    &(&qd_a + &k3.qdd_a * dt),
                )
                .map_err(during)?;
            let sixth = dt / 6.0;
            let q_next = &q + (&k1.qd + &k2.qd * 2.0 + &k3.qd * 2.0 + &k4.qd) * sixth;
            qd_a += (&k1.qdd_a + &k2.qdd_a * 2.0 + &k3.qdd_a * 2.0 + &k4.qdd_a) * sixth;
            work += (k1.power + 2.0 * k2.power + 2.0 * k3.power + k4.power) * sixth;
            q = self
                .passive_coordinates(&q_next.as_slice()[..self.na()], q_next.as_slice())
                .map_err(during)?;
            samples.push(
                self.sample(t + dt, q.clone(), qd_a.clone(), work)
                    .map_err(during)?,
            );
        }
        Ok(samples)
    }
}

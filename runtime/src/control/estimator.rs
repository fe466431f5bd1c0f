//! State estimation from the sensors the control loop reads each cycle.
//!
//! - Link angles: q_a = θ − δ, the motor encoder angle θ (gearbox output) minus the spring
//!   deflection δ from the deflection encoder; the spring torque is τ̂_s = k δ.
//! - Link velocities: the difference of q_a over the cycle through a first-order low-pass
//!   (the quantisation of δ would otherwise dominate).
//! - Passive angles Q3, Q4, ρ1, ρ2: the model's loop solve from q_a (previous solution as the
//!   guess), and their rates q̇ = S q̇_a; the patient's joints φ_h = π − ρ1, κ = ρ2, their rates
//!   low-passed again for the speed check.
//! - IMUs: they measure Q3 and Q4 directly; they do not enter the state (10 ms old, 0.2° noisy)
//!   but check it: the foot closure's residual with (Q1, Q2) from the encoders and (Q3, Q4) from
//!   the IMUs should be a few millimetres of noise. It is smoothed over the IMU samples.

use serde::Serialize;

use crate::model::{LegModel, ModelError, NA, RHO1, RHO2};

/// One cycle's sensor readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readings {
    pub theta: [f64; NA],
    pub deflection: [f64; NA],
    /// New IMU angles (Q3, Q4) this cycle, if any.
    pub imu: [Option<f64>; NA],
}

/// The estimated state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// Q1 Q2 Q3 Q4 ρ1 ρ2.
    pub q: [f64; 6],
    pub qd: [f64; 6],
    pub qd_a: [f64; NA],
    pub theta: [f64; NA],
    /// Motor velocity (gearbox output), from the drive.
    pub theta_dot: [f64; NA],
    pub spring_torque: [f64; NA],
    /// Filtered φ̇_h, κ̇.
    pub patient_rate: [f64; 2],
    pub serial: [f64; 3],
    pub parallel: [f64; 2],
    /// Smoothed foot-closure residual with the IMU angles, m.
    pub imu_residual: Option<f64>,
    /// Latest IMU angles minus the kinematic Q3, Q4, rad.
    pub imu_deviation: [Option<f64>; NA],
    /// Whether the loops closed this cycle (else `q` keeps the last closed passive angles).
    pub closed: bool,
}

impl Estimate {
    /// Hip and knee flexion (rad).
    pub fn patient(&self) -> [f64; 2] {
        [std::f64::consts::PI - self.q[RHO1], self.q[RHO2]]
    }
}

/// Filter time constants, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimatorConfig {
    pub velocity_filter_s: f64,
    /// Low-pass on the drive's motor velocity (a difference of encoder counts), s.
    pub motor_velocity_filter_s: f64,
    pub patient_rate_filter_s: f64,
    pub imu_residual_filter_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            // Short: the link–spring mode (≈ 50 rad/s) needs its damping without lag.
            velocity_filter_s: 0.002,
            motor_velocity_filter_s: 0.001,
            patient_rate_filter_s: 0.050,
            imu_residual_filter_s: 0.100,
        }
    }
}

/// The estimator's memory between cycles.
#[derive(Debug, Clone)]
pub struct Estimator {
    period: f64,
    factors: Factors,
    stiffness: [f64; NA],
    q: [f64; 6],
    previous_qa: Option<[f64; NA]>,
    qd_a: [f64; NA],
    theta_dot: Option<[f64; NA]>,
    patient_rate: [f64; 2],
    imu: [Option<f64>; NA],
    residual: Option<f64>,
}

fn smoothing(dt: f64, tau: f64) -> f64 {
    if tau > 0.0 { dt / (tau + dt) } else { 1.0 }
}

/// The filters' factors for one period (fixed for a session).
#[derive(Debug, Clone, Copy)]
struct Factors {
    velocity: f64,
    motor_velocity: f64,
    patient_rate: f64,
    imu_residual: f64,
}

impl Factors {
    fn new(config: &EstimatorConfig, period: f64) -> Self {
        Self {
            velocity: smoothing(period, config.velocity_filter_s),
            motor_velocity: smoothing(period, config.motor_velocity_filter_s),
            patient_rate: smoothing(period, config.patient_rate_filter_s),
            imu_residual: smoothing(model_imu_period(period), config.imu_residual_filter_s),
        }
    }
}

impl Estimator {
    /// `initial` seeds the first loop solve (the pose the session starts in).
    pub fn new(
        config: EstimatorConfig,
        period: f64,
        stiffness: [f64; NA],
        initial: [f64; 6],
    ) -> Self {
        Self {
            period,
            factors: Factors::new(&config, period),
            stiffness,
            q: initial,
            previous_qa: None,
            qd_a: [0.0; NA],
            theta_dot: None,
            patient_rate: [0.0; 2],
            imu: [None; NA],
            residual: None,
        }
    }

    /// The last closed configuration.
    pub fn coordinates(&self) -> &[f64; 6] {
        &self.q
    }

    /// Updates from one cycle's readings; a model failure leaves the passive angles at their
    /// last closed values and reports `closed: false` with the error.
    pub fn update<M: LegModel>(
        &mut self,
        model: &M,
        r: &Readings,
        theta_dot: [f64; NA],
    ) -> (Estimate, Option<ModelError>) {
        let (estimate, error, _) = self.update_at(model, r, theta_dot);
        (estimate, error)
    }

    /// [`Self::update`], with the model's state at the estimated configuration `q` (None if it
    /// could not be made: q not finite).
    #[inline]
    pub fn update_at<M: LegModel>(
        &mut self,
        model: &M,
        r: &Readings,
        theta_dot: [f64; NA],
    ) -> (Estimate, Option<ModelError>, Option<M::Kinematics>) {
        let qa: [f64; NA] = std::array::from_fn(|i| r.theta[i] - r.deflection[i]);
        let alpha = self.factors.velocity;
        if let Some(prev) = self.previous_qa {
            for i in 0..NA {
                let raw = (qa[i] - prev[i]) / self.period;
                if raw.is_finite() {
                    self.qd_a[i] += alpha * (raw - self.qd_a[i]);
                }
            }
        }
        self.previous_qa = Some(qa);
        let gamma = self.factors.motor_velocity;
        let theta_dot = match self.theta_dot {
            None => theta_dot,
            Some(old) => std::array::from_fn(|i| {
                if theta_dot[i].is_finite() {
                    old[i] + gamma * (theta_dot[i] - old[i])
                } else {
                    old[i]
                }
            }),
        };
        self.theta_dot = Some(theta_dot);
        let mut error = None;
        let mut closed = false;
        match model.passive_coordinates(&qa, &self.q) {
            Ok(q) => {
                self.q = q;
                closed = true;
            }
            Err(e) => {
                self.q[0] = qa[0];
                self.q[1] = qa[1];
                error = Some(e);
            }
        }
        let kin = model.kinematics(&self.q);
        let qd = match kin
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|kin| model.full_velocity_at(kin, &self.qd_a))
        {
            Ok(v) => v,
            Err(e) => {
                error.get_or_insert(e);
                [self.qd_a[0], self.qd_a[1], 0.0, 0.0, 0.0, 0.0]
            }
        };
        let beta = self.factors.patient_rate;
        let rates = [-qd[RHO1], qd[RHO2]];
        for (f, raw) in self.patient_rate.iter_mut().zip(rates) {
            if raw.is_finite() {
                *f += beta * (raw - *f);
            }
        }
        let mut fresh = false;
        for i in 0..NA {
            if let Some(a) = r.imu[i].filter(|a| a.is_finite()) {
                self.imu[i] = Some(a);
                fresh = true;
            }
        }
        if let (true, [Some(q3), Some(q4)]) = (fresh, self.imu) {
            let measured = [self.q[0], self.q[1], q3, q4, self.q[RHO1], self.q[RHO2]];
            let phi = model.closure_residual(&measured);
            let residual = phi[0].hypot(phi[1]);
            if residual.is_finite() {
                let gamma = self.factors.imu_residual;
                self.residual = Some(match self.residual {
                    None => residual,
                    Some(old) => old + gamma * (residual - old),
                });
            }
        }
        let estimate = Estimate {
            q: self.q,
            qd,
            qd_a: self.qd_a,
            theta: r.theta,
            theta_dot,
            spring_torque: std::array::from_fn(|i| self.stiffness[i] * r.deflection[i]),
            patient_rate: self.patient_rate,
            // The sines and cosines of this configuration, once (the same values as at q).
            serial: match &kin {
                Ok(k) => model.serial_measures_at(k),
                Err(_) => model.serial_measures(&self.q),
            },
            parallel: match &kin {
                Ok(k) => model.parallel_measures_at(k),
                Err(_) => model.parallel_measures(&self.q),
            },
            imu_residual: self.residual,
            imu_deviation: [
                self.imu[0].map(|a| a - self.q[2]),
                self.imu[1].map(|a| a - self.q[3]),
            ],
            closed,
        };
        (estimate, error, kin.ok())
    }
}

/// The IMU residual is smoothed per IMU sample (about every 10 ms), not per control cycle.
fn model_imu_period(control_period: f64) -> f64 {
    control_period.max(0.010)
}

//! The simulated plant: the generated forward dynamics of device + leg driven through the two
//! series elastic actuators, with the patient's knee torque (see [`crate::knee_joint`]).
//!
//! State x = (q_a, q̇_a, θ, θ̇) (link angles Q1, Q2, and the motor angles on the gearbox output):
//! - link: M_r(q) q̈_a + h_r(q, q̇_a) = τ_s + Sᵀ e_ρ2 τ_k, with τ_s = k (θ − q_a) the spring
//!   torques and τ_k the knee torque (a passive-joint torque, projected by the velocity map);
//! - motor: B θ̈ + D θ̇ + τ_s = τ_m, τ_m the drive's torque held over the step (zero-order hold);
//! - the passive coordinates (Q3, Q4, ρ1, ρ2) are re-solved at every stage from the actuated
//!   ones, the previous solution as the guess, so the closure holds exactly (no drift).
//!
//! Integrated with classic RK4. Energy: E = T + V + Σ ½ B θ̇² + Σ ½ k (θ − q_a)² + ½ K (ρ2 − ρ_ref)²
//! changes at dE/dt = Σ (τ_m − D θ̇) θ̇ − C ρ̇2² ([`PlantSample::power_in`] and `dissipation`).

use serde::Serialize;

use crate::knee_joint::{KneeJoint, heel_force_at};
use crate::model::{Configuration, LegModel, ModelError, NA, RHO2};
use crate::sea::SeaParameters;

/// The plant's integrated state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PlantState {
    /// Q1, Q2, rad.
    pub qa: [f64; NA],
    pub qd_a: [f64; NA],
    /// Motor angles on the gearbox output (link side), rad.
    pub theta: [f64; NA],
    pub theta_dot: [f64; NA],
}

/// Everything observable about the plant at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlantSample {
    pub t: f64,
    /// Q1 Q2 Q3 Q4 ρ1 ρ2.
    pub q: [f64; 6],
    pub qd: [f64; 6],
    /// The forward dynamics at this state under `tau_link` and the knee torque.
    pub qdd_a: [f64; NA],
    /// Spring (link-side) torques k (θ − q_a), N·m.
    pub tau_link: [f64; NA],
    /// Motor torques applied (gearbox output), N·m.
    pub tau_motor: [f64; NA],
    pub theta: [f64; NA],
    pub theta_dot: [f64; NA],
    pub knee_torque: f64,
    /// The heel closure's force (foot on heel), N.
    pub heel_force: [f64; 2],
    pub foot: [f64; 2],
    /// E (see the module notes), J.
    pub energy: f64,
    /// Σ (τ_m − D θ̇) θ̇, W.
    pub power_in: f64,
    /// C ρ̇2², W.
    pub dissipation: f64,
}

/// Why the plant could not advance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("plant model at t = {t:.4} s: {source}")]
    Model { t: f64, source: ModelError },
    #[error("plant {what} must be finite, got {value}")]
    NonFinite { what: &'static str, value: f64 },
    #[error("plant time step {dt} s must be positive and at most 0.01 s")]
    TimeStep { dt: f64 },
}

/// The time derivative of the state and what it was computed from.
struct Rate {
    qd_a: [f64; NA],
    qdd_a: [f64; NA],
    theta_dot: [f64; NA],
    theta_ddot: [f64; NA],
    q: [f64; 6],
}

/// Device + leg + two SEAs.
#[derive(Debug, Clone)]
pub struct Plant<M: LegModel> {
    model: M,
    sea: [SeaParameters; NA],
    knee: KneeJoint,
    state: PlantState,
    /// The full coordinates at `state` (the guess for the next solve).
    q: [f64; 6],
    motor_torque: [f64; NA],
    /// An extra knee torque (a patient's spasm in fault tests), N·m.
    knee_disturbance: f64,
    /// The link angle each engaged link-side brake holds, rad.
    link_brake: [Option<f64>; NA],
    /// The link-side brakes' slip torque, N·m.
    link_brake_slip: f64,
    /// Whether a patient's leg is attached at the heel (else no knee torque, no knee stop).
    patient: bool,
    t: f64,
}

/// The knee's own extension limit (ligaments, joint capsule), modelled as a stiff, damped
/// contact from [`KNEE_STOP_RAD`] on: a knee pushed straight (an extensor spasm against a held
/// heel) stops there instead of the leg model reaching its singular straight pose, which it
/// cannot represent (the leg loop cannot be assembled at κ = 0). 1° stands in for 0°: the
/// contact's give then keeps the knee short of the singularity.
pub const KNEE_STOP_RAD: f64 = 0.0175;
/// The contact's stiffness, N·m/rad, and damping, N·m·s/rad.
pub const KNEE_STOP_STIFFNESS: f64 = 3000.0;
pub const KNEE_STOP_DAMPING: f64 = 30.0;

/// The knee extension stop's torque at (q, q̇) (0 off contact; it only pushes).
fn knee_extension_stop(q: &[f64; 6], qd: &[f64; 6]) -> f64 {
    let depth = KNEE_STOP_RAD - q[RHO2];
    if depth > 0.0 {
        (KNEE_STOP_STIFFNESS * depth - KNEE_STOP_DAMPING * qd[RHO2]).max(0.0)
    } else {
        0.0
    }
}

/// The link-side holding brake's lock stiffness on the joint output, N·m/rad: a power-off
/// (spring-applied) brake of the 200 N·m class, its give in the shaft and the hub.
pub const LINK_BRAKE_STIFFNESS: f64 = 1.0e5;
/// Its damping, N·m·s/rad (about critical for ≈ 0.5 kg·m² of reduced inertia).
pub const LINK_BRAKE_DAMPING: f64 = 400.0;
/// Its slip torque, N·m: above the link-torque limit, so it holds whatever the drives could.
pub const LINK_BRAKE_SLIP_NM: f64 = crate::drivers::sim::plant_devices::LINK_BRAKE_SLIP_NM;

impl<M: LegModel> Plant<M> {
    /// A plant at `state`, with `guess` seeding the first loop solve.
    pub fn new(
        model: M,
        sea: [SeaParameters; NA],
        knee: KneeJoint,
        state: PlantState,
        guess: [f64; 6],
    ) -> Result<Self, PlantError> {
        for s in &sea {
            s.validate().map_err(|_| PlantError::NonFinite {
                what: "SEA parameters",
                value: f64::NAN,
            })?;
        }
        let q = model
            .passive_coordinates(&state.qa, &guess)
            .map_err(|source| PlantError::Model { t: 0.0, source })?;
        Ok(Self {
            model,
            sea,
            knee,
            state,
            q,
            motor_torque: [0.0; NA],
            knee_disturbance: 0.0,
            link_brake: [None; NA],
            link_brake_slip: LINK_BRAKE_SLIP_NM,
            patient: true,
            t: 0.0,
        })
    }

    /// This plant without a patient: nothing at the heel, so no knee torque and no knee stop
    /// (for a model whose leg angles only chart the foot, [`crate::model::no_patient`]).
    pub fn without_patient(mut self) -> Self {
        self.patient = false;
        self.knee = KneeJoint::none();
        self
    }

    /// Whether a patient is attached.
    pub fn patient_attached(&self) -> bool {
        self.patient
    }

    pub fn model(&self) -> &M {
        &self.model
    }

    pub fn state(&self) -> &PlantState {
        &self.state
    }

    pub fn coordinates(&self) -> &[f64; 6] {
        &self.q
    }

    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn knee(&self) -> &KneeJoint {
        &self.knee
    }

    pub fn sea(&self) -> &[SeaParameters; NA] {
        &self.sea
    }

    /// The motor torques (gearbox output) held from now on.
    pub fn set_motor_torque(&mut self, torque: [f64; NA]) -> Result<(), PlantError> {
        for v in torque {
            if !v.is_finite() {
                return Err(PlantError::NonFinite {
                    what: "motor torque",
                    value: v,
                });
            }
        }
        self.motor_torque = torque;
        Ok(())
    }

    /// Engages (at the link angle it has now) or releases the link-side brake of `joint`.
    pub fn set_link_brake(&mut self, joint: usize, engaged: bool) {
        if joint >= NA {
            return;
        }
        if !engaged {
            self.link_brake[joint] = None;
        } else if self.link_brake[joint].is_none() {
            self.link_brake[joint] = Some(self.state.qa[joint]);
        }
    }

    /// The link-side brakes' slip torque, N·m (a non-finite or negative value: none).
    pub fn set_link_brake_slip(&mut self, slip: f64) {
        self.link_brake_slip = if slip.is_finite() { slip.max(0.0) } else { 0.0 };
    }

    /// Whether the link-side brake of `joint` is engaged.
    pub fn link_braked(&self, joint: usize) -> bool {
        self.link_brake.get(joint).is_some_and(|b| b.is_some())
    }

    /// The link-side brakes' torques at `x` (0 where released).
    fn link_brake_torque(&self, x: &PlantState) -> [f64; NA] {
        std::array::from_fn(|i| match self.link_brake[i] {
            Some(lock) => {
                let t = -LINK_BRAKE_STIFFNESS * (x.qa[i] - lock) - LINK_BRAKE_DAMPING * x.qd_a[i];
                t.clamp(-self.link_brake_slip, self.link_brake_slip)
            }
            None => 0.0,
        })
    }

    /// An additional knee torque from now on (0 to remove).
    pub fn set_knee_disturbance(&mut self, torque: f64) {
        if torque.is_finite() {
            self.knee_disturbance = torque;
        }
    }

    fn spring(&self, x: &PlantState) -> [f64; NA] {
        std::array::from_fn(|i| self.sea[i].stiffness * (x.theta[i] - x.qa[i]))
    }

    fn knee_torque(&self, q: &[f64; 6], qd: &[f64; 6]) -> f64 {
        if !self.patient {
            return 0.0;
        }
        self.knee.torque(q[RHO2], qd[RHO2]) + self.knee_disturbance + knee_extension_stop(q, qd)
    }

    /// q̈_a under spring torques `tau_s` and the knee at (q, q̇_a), `kin` the model's state at q.
    fn link_acceleration(
        &self,
        kin: &M::Kinematics,
        qd_a: &[f64; NA],
        tau_s: &[f64; NA],
    ) -> Result<([f64; NA], [f64; 6], f64), ModelError> {
        let q = kin.q();
        let s = self.model.velocity_map_at(kin)?;
        let qd: [f64; 6] = std::array::from_fn(|i| s[i][0] * qd_a[0] + s[i][1] * qd_a[1]);
        let tau_k = self.knee_torque(q, &qd);
        let generalised = [tau_s[0] + s[RHO2][0] * tau_k, tau_s[1] + s[RHO2][1] * tau_k];
        Ok((
            self.model.forward_dynamics_at(kin, qd_a, &generalised)?,
            qd,
            tau_k,
        ))
    }

    fn rate(&self, x: &PlantState, guess: &[f64; 6]) -> Result<Rate, ModelError> {
        let q = self.model.passive_coordinates(&x.qa, guess)?;
        let tau_s = self.spring(x);
        let kin = self.model.kinematics(&q)?;
        // The link-side brakes act on the joint outputs, beside the springs; evaluated at each
        // stage (they are stiff).
        let brake = self.link_brake_torque(x);
        let tau_link = [tau_s[0] + brake[0], tau_s[1] + brake[1]];
        let (qdd_a, _, _) = self.link_acceleration(&kin, &x.qd_a, &tau_link)?;
        let theta_ddot = std::array::from_fn(|i| {
            let p = &self.sea[i];
            (self.motor_torque[i] - p.damping * x.theta_dot[i] - tau_s[i]) / p.reflected_inertia()
        });
        Ok(Rate {
            qd_a: x.qd_a,
            qdd_a,
            theta_dot: x.theta_dot,
            theta_ddot,
            q,
        })
    }

    /// Advances by `dt` (s) with RK4.
    pub fn step(&mut self, dt: f64) -> Result<(), PlantError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.01) {
            return Err(PlantError::TimeStep { dt });
        }
        let t = self.t;
        let err = |source| PlantError::Model { t, source };
        let x0 = self.state;
        let shift = |x: &PlantState, r: &Rate, h: f64| PlantState {
            qa: std::array::from_fn(|i| x.qa[i] + h * r.qd_a[i]),
            qd_a: std::array::from_fn(|i| x.qd_a[i] + h * r.qdd_a[i]),
            theta: std::array::from_fn(|i| x.theta[i] + h * r.theta_dot[i]),
            theta_dot: std::array::from_fn(|i| x.theta_dot[i] + h * r.theta_ddot[i]),
        };
        let k1 = self.rate(&x0, &self.q).map_err(err)?;
        let k2 = self.rate(&shift(&x0, &k1, 0.5 * dt), &k1.q).map_err(err)?;
        let k3 = self.rate(&shift(&x0, &k2, 0.5 * dt), &k2.q).map_err(err)?;
        let k4 = self.rate(&shift(&x0, &k3, dt), &k3.q).map_err(err)?;
        let combine = |a: f64, b1: f64, b2: f64, b3: f64, b4: f64| {
            a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        };
        let next = PlantState {
            qa: std::array::from_fn(|i| {
                combine(x0.qa[i], k1.qd_a[i], k2.qd_a[i], k3.qd_a[i], k4.qd_a[i])
            }),
            qd_a: std::array::from_fn(|i| {
                combine(
                    x0.qd_a[i],
                    k1.qdd_a[i],
                    k2.qdd_a[i],
                    k3.qdd_a[i],
                    k4.qdd_a[i],
                )
            }),
            theta: std::array::from_fn(|i| {
                combine(
                    x0.theta[i],
                    k1.theta_dot[i],
                    k2.theta_dot[i],
                    k3.theta_dot[i],
                    k4.theta_dot[i],
                )
            }),
            theta_dot: std::array::from_fn(|i| {
                combine(
                    x0.theta_dot[i],
                    k1.theta_ddot[i],
                    k2.theta_ddot[i],
                    k3.theta_ddot[i],
                    k4.theta_ddot[i],
                )
            }),
        };
        let q = self
            .model
            .passive_coordinates(&next.qa, &k4.q)
            .map_err(|source| PlantError::Model { t: t + dt, source })?;
        self.state = next;
        self.q = q;
        self.t = t + dt;
        Ok(())
    }

    /// The plant's observables now.
    pub fn sample(&self) -> Result<PlantSample, PlantError> {
        let t = self.t;
        let err = |source| PlantError::Model { t, source };
        let x = &self.state;
        let q = self.q;
        let tau_s = self.spring(x);
        let kin = self.model.kinematics(&q).map_err(err)?;
        let brake = self.link_brake_torque(x);
        let tau_link = [tau_s[0] + brake[0], tau_s[1] + brake[1]];
        let (qdd_a, qd, knee_torque) = self
            .link_acceleration(&kin, &x.qd_a, &tau_link)
            .map_err(err)?;
        let heel = heel_force_at(&self.model, &kin, &x.qd_a, &qdd_a, knee_torque).map_err(err)?;
        let mut energy = self.model.kinetic_energy(&q, &qd) + self.model.potential_energy(&q);
        let mut power_in = 0.0;
        for i in 0..NA {
            let p = &self.sea[i];
            let deflection = x.theta[i] - x.qa[i];
            energy += 0.5 * p.reflected_inertia() * x.theta_dot[i] * x.theta_dot[i]
                + 0.5 * p.stiffness * deflection * deflection;
            power_in += (self.motor_torque[i] - p.damping * x.theta_dot[i]) * x.theta_dot[i];
        }
        let bend = q[RHO2] - self.knee.reference;
        energy += 0.5 * self.knee.stiffness * bend * bend;
        power_in += self.knee_disturbance * qd[RHO2];
        Ok(PlantSample {
            t,
            q,
            qd,
            qdd_a,
            tau_link: tau_s,
            tau_motor: self.motor_torque,
            theta: x.theta,
            theta_dot: x.theta_dot,
            knee_torque,
            heel_force: heel,
            foot: self.model.foot_position(&q),
            energy,
            power_in,
            dissipation: self.knee.damping * qd[RHO2] * qd[RHO2],
        })
    }
}

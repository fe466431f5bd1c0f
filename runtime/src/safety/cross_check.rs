//! Cross-checks that catch a sensor which keeps answering with a plausible but wrong value (a
//! stuck encoder whose frames still arrive, an IMU repeating its last angle): each sensor is
//! checked against what the others and the physics say it must read.
//!
//! - **Motor–spring torque balance**, per actuator: the motor side obeys B θ̈ + D θ̇ + k δ = τ_m
//!   (reflected inertia B, damping D, spring torque k δ, the drive's measured torque τ_m). With
//!   every term from a different sensor (θ̇ from the motor encoder, δ from the spring encoder,
//!   τ_m from the drive's current), the residual r = τ_m − D θ̇ − k δ − B θ̈, low-passed over
//!   [`BALANCE_FILTER_S`] (B θ̈ through the filter's own derivative, never a second difference),
//!   stays within the quantisation of the sensors (≈ 1 N·m). A motor encoder stuck while the
//!   loop moves the motor puts the whole loop torque into r within a few ms; a spring encoder
//!   stuck hides the change of spring torque since it stuck, so it is caught once that exceeds
//!   [`BALANCE_BOUND_NM`] (≈ 1° of link motion at k = 800 N·m/rad). Only while the drives act:
//!   a braked motor's torque is the brake's, which nothing measures.
//! - **IMU against the kinematics**, per IMU: the IMU's Q3 (Q4) against the loop solve's from
//!   the encoders, [`IMU_DEVIATION_BOUND_DEG`] on [`IMU_DEVIATION_SAMPLES`] new samples in a row
//!   (0.2° of noise, 10 ms of latency at ≤ 0.2 rad/s). A stuck IMU is caught once the device
//!   has moved that far; at rest a stuck value is also the right one.

use crate::model::NA;

/// Largest motor–spring torque residual, N·m.
pub const BALANCE_BOUND_NM: f64 = 10.0;
/// Low-pass of the torque balance, s.
pub const BALANCE_FILTER_S: f64 = 0.02;
/// Cycles the residual must stay above the bound.
pub const BALANCE_PERSISTENCE: u32 = 5;
/// Largest IMU deviation from the encoders' kinematics, °.
pub const IMU_DEVIATION_BOUND_DEG: f64 = 2.0;
/// New IMU samples in a row beyond the bound before it counts.
pub const IMU_DEVIATION_SAMPLES: u32 = 3;

/// The motor–spring torque balance of both actuators.
#[derive(Debug, Clone)]
pub struct TorqueBalance {
    alpha: f64,
    /// B (1 − α)/τ: the filtered B θ̈ per change of θ̇ against its low-pass (see `observe`).
    accel_gain: [f64; NA],
    damping: [f64; NA],
    stiffness: [f64; NA],
    /// Low-passed τ_m − D θ̇ − k δ and θ̇.
    drive: [f64; NA],
    speed: [f64; NA],
    started: bool,
    over: [u32; NA],
    /// The largest |residual| seen while checking, N·m.
    pub peak: [f64; NA],
}

impl TorqueBalance {
    pub fn new(
        period_s: f64,
        inertia: [f64; NA],
        damping: [f64; NA],
        stiffness: [f64; NA],
    ) -> Self {
        let alpha = period_s / (BALANCE_FILTER_S + period_s);
        Self {
            alpha,
            accel_gain: inertia.map(|b| b * (1.0 - alpha) / BALANCE_FILTER_S),
            damping,
            stiffness,
            drive: [0.0; NA],
            speed: [0.0; NA],
            started: false,
            over: [0; NA],
            peak: [0.0; NA],
        }
    }

    /// Forgets the filters (the drives stopped acting: the next check starts afresh).
    pub fn reset(&mut self) {
        self.started = false;
        self.over = [0; NA];
    }

    /// Notes one cycle's measured motor torque, motor velocity and spring deflection; for each
    /// actuator, the residual (N·m) once it has been beyond the bound for the persistence.
    pub fn observe(
        &mut self,
        motor_torque: [f64; NA],
        motor_velocity: [f64; NA],
        deflection: [f64; NA],
    ) -> [Option<f64>; NA] {
        let mut out = [None; NA];
        for i in 0..NA {
            let drive = motor_torque[i]
                - self.damping[i] * motor_velocity[i]
                - self.stiffness[i] * deflection[i];
            if !self.started {
                // Both filters start from the same state, "balanced until now" (no net torque,
                // no acceleration), so that filtering both sides of B θ̈ = τ_m − D θ̇ − k δ from
                // here on keeps them equal: starting the torque side at this cycle's value
                // would read as an imbalance of the whole spring torque.
                self.drive[i] = 0.0;
                self.speed[i] = motor_velocity[i];
            }
            self.drive[i] += self.alpha * (drive - self.drive[i]);
            let speed_before = self.speed[i];
            self.speed[i] += self.alpha * (motor_velocity[i] - self.speed[i]);
            // The filter's derivative of θ̇: (θ̇ − LP θ̇)/τ, evaluated before this update so the
            // two sides of the balance carry the same delay.
            let residual = self.drive[i] - self.accel_gain[i] * (motor_velocity[i] - speed_before);
            let magnitude = residual.abs();
            if magnitude > self.peak[i] || magnitude.is_nan() {
                self.peak[i] = magnitude;
            }
            if crate::safety::within(magnitude, BALANCE_BOUND_NM) {
                self.over[i] = 0;
            } else {
                self.over[i] += 1;
                if self.over[i] >= BALANCE_PERSISTENCE {
                    out[i] = Some(residual);
                }
            }
        }
        self.started = true;
        out
    }
}

/// The IMUs against the kinematics.
#[derive(Debug, Clone, Default)]
pub struct ImuCrossCheck {
    over: [u32; NA],
}

impl ImuCrossCheck {
    /// Notes each IMU's new deviation from the kinematic angle (rad; None without a new
    /// sample); the deviation of an IMU beyond the bound for the samples required.
    pub fn observe(&mut self, deviation: [Option<f64>; NA]) -> [Option<f64>; NA] {
        let mut out = [None; NA];
        for i in 0..NA {
            let Some(d) = deviation[i] else { continue };
            if crate::safety::within(d.abs(), IMU_DEVIATION_BOUND_DEG.to_radians()) {
                self.over[i] = 0;
            } else {
                self.over[i] += 1;
                if self.over[i] >= IMU_DEVIATION_SAMPLES {
                    out[i] = Some(d);
                }
            }
        }
        out
    }
}

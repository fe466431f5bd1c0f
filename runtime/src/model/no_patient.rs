//! The device alone behind the [`LegModel`] interface, for sessions without a patient
//! (`simulate --routine device-excitation`): the dynamics are the five-bar's only
//! (`generated::knee_5bar`, with [`DeviceParameters`] away from the spec where given), nothing
//! is attached at the heel, and the heel-closure force is zero. The routine machinery,
//! the controller and the simulator speak of the foot's path through the leg angles (ρ1, ρ2)
//! of a leg placed at the set-up's hip; here that leg is only a chart of the foot's position,
//! massless and with no knee: ρ1, ρ2 are the angles a thigh and a shank of the set-up's
//! lengths would have with their end at the foot (knee above the hip–foot line, sin ρ2 > 0),
//! so every routine, reference and record keeps its meaning as a foot path.
//!
//! Coordinates Q1 Q2 Q3 Q4 ρ1 ρ2; closures `foot` (the device's) and the chart's
//! heel = foot; chains L1–L3, L2–L4 and the chart's 2R.

// Samples are walked by index: the neighbours (central differences) and several parallel
// columns are read at once, or both joints' entries in parallel.
#![allow(clippy::needless_range_loop)]

use generated::{knee_5bar as dev, knee_5bar_leg as leg};

use super::device_params::{self, DeviceParameters};
use super::generated::GeneratedDevice;
use super::{
    Branch, LEG_N, LegModel, LegPlacement, Mechanism, ModelError, NA, RHO1, RHO2, ReducedDynamics,
};

/// The device alone, its foot charted by a massless leg at the set-up's hip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoPatient {
    device: GeneratedDevice,
    /// θ_b − θ_b,spec (None: the spec's device, computed exactly as the generated module does).
    delta: Option<[f64; dev::NB]>,
    parameters: DeviceParameters,
    /// The chart's hip and segment lengths (the set-up's leg; its masses are not used).
    chart: leg::Params,
}

fn device_q(q: &[f64; LEG_N]) -> [f64; dev::N] {
    [q[0], q[1], q[2], q[3]]
}

impl NoPatient {
    /// The device with `parameters`, its foot charted by the leg geometry of `chart`.
    pub fn new(parameters: DeviceParameters, chart: leg::Params) -> Result<Self, ModelError> {
        parameters.check()?;
        chart.check()?;
        Ok(Self {
            device: GeneratedDevice::new(),
            delta: parameters.delta(),
            parameters,
            chart,
        })
    }

    /// The device's base parameters this model computes with.
    pub fn device_parameters(&self) -> &DeviceParameters {
        &self.parameters
    }

    fn lengths(&self) -> (f64, f64) {
        (self.chart.thigh_length, self.chart.shank_length)
    }

    /// (ρ1, ρ2) of the chart with its end at `foot`.
    fn chart_angles(&self, foot: &[f64; 2]) -> Result<[f64; 2], ModelError> {
        let (t, s) = self.lengths();
        let hip = self.hip();
        let d = [foot[0] - hip[0], foot[1] - hip[1]];
        let r2 = d[0] * d[0] + d[1] * d[1];
        let c = (r2 - t * t - s * s) / (2.0 * t * s);
        if !(c.is_finite() && c.abs() < 1.0) {
            return Err(ModelError::Backend(format!(
                "the foot at ({:.4}, {:.4}) m is outside the foot-path chart's reach from the hip",
                foot[0], foot[1]
            )));
        }
        let rho2 = c.acos();
        let rho1 = d[1].atan2(d[0]) - (s * rho2.sin()).atan2(t + s * rho2.cos());
        // In [0, 2π), as the leg model's thigh angle ρ1 = π − φ_h (the foot lies beyond the
        // hip, towards −x, so atan2 would split that range at ±π).
        Ok([rho1.rem_euclid(std::f64::consts::TAU), rho2])
    }

    /// ∂heel/∂(ρ1, ρ2) of the chart.
    fn chart_jacobian(&self, q: &[f64; LEG_N]) -> [[f64; 2]; 2] {
        let (t, s) = self.lengths();
        let (s1, c1) = q[RHO1].sin_cos();
        let (s12, c12) = (q[RHO1] + q[RHO2]).sin_cos();
        [[-t * s1 - s * s12, -s * s12], [t * c1 + s * c12, s * c12]]
    }

    fn full(&self, qd: [f64; dev::N]) -> Result<[f64; LEG_N], ModelError> {
        let foot = self.device.foot_position(&qd);
        let rho = self.chart_angles(&foot)?;
        Ok([qd[0], qd[1], qd[2], qd[3], rho[0], rho[1]])
    }

    fn with_change(
        &self,
        q: &[f64; LEG_N],
        qd_a: &[f64; NA],
        mut r: ReducedDynamics,
    ) -> Result<ReducedDynamics, ModelError> {
        if let Some(delta) = &self.delta {
            let (mass, bias, gravity) =
                device_params::reduced_dynamics_change(&device_q(q), qd_a, delta)?;
            for i in 0..NA {
                for j in 0..NA {
                    r.mass[i][j] += mass[i][j];
                }
                r.bias[i] += bias[i];
                r.gravity[i] += gravity[i];
            }
        }
        Ok(r)
    }
}

impl Mechanism<LEG_N, { leg::NC }, { leg::FOOT_CHAINS }, { leg::NL }> for NoPatient {
    fn name(&self) -> &'static str {
        "knee_5bar (no patient)"
    }

    fn coordinates(&self) -> [&'static str; LEG_N] {
        let d = dev::COORDINATES;
        [d[0], d[1], d[2], d[3], "rho1_chart", "rho2_chart"]
    }

    fn parameters(&self) -> Vec<(String, f64)> {
        let mut out: Vec<(String, f64)> = self.device.parameters();
        for (name, value) in dev::BASE_PARAMETERS.iter().zip(self.parameters.base) {
            out.push((format!("base_{name}"), value));
        }
        for (name, value) in [
            ("chart_x", self.chart.x),
            ("chart_hip_y", self.chart.hip_y),
            ("chart_thigh_length", self.chart.thigh_length),
            ("chart_shank_length", self.chart.shank_length),
        ] {
            out.push((name.to_string(), value));
        }
        out
    }

    fn passive_coordinates(
        &self,
        qa: &[f64; NA],
        guess: &[f64; LEG_N],
    ) -> Result<[f64; LEG_N], ModelError> {
        let qd = self.device.passive_coordinates(qa, &device_q(guess))?;
        self.full(qd)
    }

    fn velocity_map(&self, q: &[f64; LEG_N]) -> Result<[[f64; NA]; LEG_N], ModelError> {
        let s = self.device.velocity_map(&device_q(q))?;
        let j = self.device.foot_jacobian(&device_q(q))?;
        let jl = self.chart_jacobian(q);
        let det = jl[0][0] * jl[1][1] - jl[0][1] * jl[1][0];
        if det.abs() <= 1e-12 {
            return Err(model_kernel::ModelError::Singular { measure: det }.into());
        }
        // ρ̇ = J_chart⁻¹ J_foot q̇_a.
        let rho = |col: usize| {
            let f = [j[0][col], j[1][col]];
            [
                (jl[1][1] * f[0] - jl[0][1] * f[1]) / det,
                (-jl[1][0] * f[0] + jl[0][0] * f[1]) / det,
            ]
        };
        let (r0, r1) = (rho(0), rho(1));
        Ok([s[0], s[1], s[2], s[3], [r0[0], r1[0]], [r0[1], r1[1]]])
    }

    fn reduced_dynamics(
        &self,
        q: &[f64; LEG_N],
        qd_a: &[f64; NA],
    ) -> Result<ReducedDynamics, ModelError> {
        let r = self.device.reduced_dynamics(&device_q(q), qd_a)?;
        self.with_change(q, qd_a, r)
    }

    fn inverse_dynamics(
        &self,
        q: &[f64; LEG_N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        let mut tau = self.device.inverse_dynamics(&device_q(q), qd_a, qdd_a)?;
        if let Some(delta) = &self.delta {
            let d = device_params::regressor_times(&device_q(q), qd_a, qdd_a, delta)?;
            tau = [tau[0] + d[0], tau[1] + d[1]];
        }
        Ok(tau)
    }

    fn forward_dynamics(
        &self,
        q: &[f64; LEG_N],
        qd_a: &[f64; NA],
        tau: &[f64; NA],
    ) -> Result<[f64; NA], ModelError> {
        if self.delta.is_none() {
            return self.device.forward_dynamics(&device_q(q), qd_a, tau);
        }
        let r = self.reduced_dynamics(q, qd_a)?;
        let m = super::linalg::Factored2::new(&r.mass)?;
        m.solve(&[tau[0] - r.bias[0], tau[1] - r.bias[1]])
    }

    fn constraint_forces(
        &self,
        q: &[f64; LEG_N],
        qd_a: &[f64; NA],
        qdd_a: &[f64; NA],
    ) -> Result<[f64; leg::NC], ModelError> {
        // The foot closure's force is the spec device's (only the actuated forces are
        // corrected); nothing is attached at the heel.
        let f = self.device.constraint_forces(&device_q(q), qd_a, qdd_a)?;
        Ok([f[0], f[1], 0.0, 0.0])
    }

    fn closure_residual(&self, q: &[f64; LEG_N]) -> [f64; leg::NC] {
        let r = self.device.closure_residual(&device_q(q));
        let foot = self.device.foot_position(&device_q(q));
        let (t, s) = self.lengths();
        let hip = self.hip();
        let heel = [
            hip[0] + t * q[RHO1].cos() + s * (q[RHO1] + q[RHO2]).cos(),
            hip[1] + t * q[RHO1].sin() + s * (q[RHO1] + q[RHO2]).sin(),
        ];
        [r[0], r[1], heel[0] - foot[0], heel[1] - foot[1]]
    }

    fn closure_jacobian(&self, q: &[f64; LEG_N]) -> [[f64; LEG_N]; leg::NC] {
        let d = self.device.closure_jacobian(&device_q(q));
        let (l1, l3) = (dev::L1, dev::L3);
        let (s1, c1) = q[0].sin_cos();
        let (s13, c13) = (q[0] + q[2]).sin_cos();
        // The foot is L3's tip: L1 e(Q1) + L3 e(Q1 + Q3).
        let foot_q1 = [-l1 * s1 - l3 * s13, l1 * c1 + l3 * c13];
        let foot_q3 = [-l3 * s13, l3 * c13];
        let jl = self.chart_jacobian(q);
        let mut out = [[0.0; LEG_N]; leg::NC];
        for r in 0..2 {
            out[r][..dev::N].copy_from_slice(&d[r]);
            out[2 + r] = [-foot_q1[r], 0.0, -foot_q3[r], 0.0, jl[r][0], jl[r][1]];
        }
        out
    }

    fn foot_position(&self, q: &[f64; LEG_N]) -> [f64; 2] {
        self.device.foot_position(&device_q(q))
    }

    fn foot_jacobian(&self, q: &[f64; LEG_N]) -> Result<[[f64; NA]; 2], ModelError> {
        self.device.foot_jacobian(&device_q(q))
    }

    fn foot_jdot_qd(&self, q: &[f64; LEG_N], qd_a: &[f64; NA]) -> Result<[f64; 2], ModelError> {
        self.device.foot_jdot_qd(&device_q(q), qd_a)
    }

    fn working_modes(&self) -> [Branch; leg::FOOT_CHAINS] {
        let d = self.device.working_modes();
        [d[0], d[1], Branch::Positive]
    }

    fn foot_inverse_kinematics(
        &self,
        target: &[f64; 2],
        modes: &[Branch; leg::FOOT_CHAINS],
    ) -> Result<[f64; LEG_N], ModelError> {
        let qd = self
            .device
            .foot_inverse_kinematics(target, &[modes[0], modes[1]])?;
        self.full(qd)
    }

    fn serial_measures(&self, q: &[f64; LEG_N]) -> [f64; leg::FOOT_CHAINS] {
        let d = self.device.serial_measures(&device_q(q));
        [d[0], d[1], q[RHO2].sin()]
    }

    fn parallel_measures(&self, q: &[f64; LEG_N]) -> [f64; leg::NL] {
        let d = self.device.parallel_measures(&device_q(q));
        [d[0], q[RHO2].sin()]
    }

    fn kinetic_energy(&self, q: &[f64; LEG_N], qd: &[f64; LEG_N]) -> f64 {
        let qd4 = [qd[0], qd[1], qd[2], qd[3]];
        let mut t = self.device.kinetic_energy(&device_q(q), &qd4);
        if let Some(delta) = &self.delta
            && let Ok((m, _, _)) =
                device_params::reduced_dynamics_change(&device_q(q), &[0.0; NA], delta)
        {
            let v = [qd[0], qd[1]];
            t += 0.5
                * (v[0] * (m[0][0] * v[0] + m[0][1] * v[1])
                    + v[1] * (m[1][0] * v[0] + m[1][1] * v[1]));
        }
        t
    }

    fn potential_energy(&self, q: &[f64; LEG_N]) -> f64 {
        match self.delta {
            None => self.device.potential_energy(&device_q(q)),
            Some(_) => device_params::potential_energy(&device_q(q), &self.parameters.base),
        }
    }

    type Kinematics = [f64; LEG_N];

    fn kinematics(&self, q: &[f64; LEG_N]) -> Result<[f64; LEG_N], ModelError> {
        super::check_finite(q)?;
        Ok(*q)
    }
}

impl LegModel for NoPatient {
    fn hip(&self) -> [f64; 2] {
        LegPlacement::hip(&self.chart)
    }

    fn leg_parameters(&self) -> &leg::Params {
        &self.chart
    }
}

//! The device's own dynamic parameters as the runtime can vary them: `generated::knee_5bar`
//! folds the spec's link masses and inertias into its code (it has no runtime parameters), but
//! its forces are linear in its NB base parameters, τ = Y_b(q, q̇_a, q̈_a) θ_b
//! (`knee_5bar::regressor`). So a device with other parameters θ_b is the generated device
//! plus Y_b (θ_b − θ_b,spec): inverse dynamics directly, M_r column by column as
//! Y_b(q, 0, e_j) Δθ, h_r as Y_b(q, q̇_a, 0) Δθ, and the potential energy from the first
//! moments, V = g (θ₁ s₁ + θ₂ c₁ + θ₄ s₂ + θ₅ c₂ + θ₇ s₁₃ + θ₈ c₁₃ + θ₁₀ c₂₄) (the base
//! parameters' definitions in `knee_5bar::base_parameter_values`' doc; checked against the
//! generated `potential_energy`).
//!
//! [`DeviceParameters::scaled_links`] builds θ_b for links whose masses, first moments and
//! inertias are scaled (a simulated device away from the spec) from the standard parameters
//! by the same definitions; at scale 1 it reproduces the generated values (a test).

use generated::knee_5bar as dev;
use serde::Serialize;

use super::{ModelError, NA};

/// The device's base parameters (the columns of `knee_5bar::regressor`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DeviceParameters {
    pub base: [f64; dev::NB],
}

impl Default for DeviceParameters {
    fn default() -> Self {
        Self::spec()
    }
}

impl DeviceParameters {
    /// The spec's device.
    pub fn spec() -> Self {
        Self {
            base: dev::base_parameter_values(&dev::Params {}),
        }
    }

    /// The spec's device with link i's mass, first moment and inertia scaled by `scale[i]`
    /// (the same shape, denser or lighter), refused unless every scale is finite and positive.
    pub fn scaled_links(scale: [f64; 4]) -> Result<Self, ModelError> {
        if let Some(s) = scale.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(ModelError::Backend(format!(
                "device link mass scale {s}: must be finite and above 0"
            )));
        }
        let mass = [dev::M1, dev::M2, dev::M3, dev::M4];
        let com = [dev::LC1, dev::LC2, dev::LC3, dev::LC4];
        let inertia = [dev::J1, dev::J2, dev::J3, dev::J4];
        // Standard parameters per link: m, m·c (along the link), I about the proximal joint.
        let m: [f64; 4] = std::array::from_fn(|i| scale[i] * mass[i]);
        let mx: [f64; 4] = std::array::from_fn(|i| m[i] * com[i]);
        let izz: [f64; 4] =
            std::array::from_fn(|i| scale[i] * (inertia[i] + mass[i] * com[i] * com[i]));
        let (l1, l2, l3, l4) = (dev::L1, dev::L2, dev::L3, dev::L4);
        // The definitions of `knee_5bar::base_parameter_values` (the generator writes L1 where
        // L3 appears: the spec's L1 = L3); the drives' inertia is behind the springs (0).
        let base = [
            izz[0] + l1 * l1 * m[2] + l1 * l1 / l4 * mx[3],
            mx[0] + l1 * m[2] + l1 / l4 * mx[3],
            0.0,
            izz[1] - l2 * l2 / l4 * mx[3] + l2 * l2 * m[3],
            mx[1] - l2 / l4 * mx[3] + l2 * m[3],
            0.0,
            izz[2] + l3 * l3 / l4 * mx[3],
            mx[2] + l3 / l4 * mx[3],
            0.0,
            izz[3] - l4 * mx[3],
            0.0,
        ];
        Ok(Self { base })
    }

    /// θ_b − θ_b,spec, or None for the spec's own (then nothing is added anywhere, so the
    /// spec's device computes exactly what the generated module does).
    pub fn delta(&self) -> Option<[f64; dev::NB]> {
        let spec = Self::spec();
        (self.base != spec.base).then(|| std::array::from_fn(|j| self.base[j] - spec.base[j]))
    }

    /// Every value finite, else an error naming the parameter.
    pub fn check(&self) -> Result<(), ModelError> {
        for (j, v) in self.base.iter().enumerate() {
            if !v.is_finite() {
                return Err(ModelError::ParameterOutOfRange {
                    name: dev::BASE_PARAMETERS[j],
                    value: *v,
                });
            }
        }
        Ok(())
    }
}

/// Y_b(q, q̇_a, q̈_a) · θ for the device's four coordinates.
pub fn regressor_times(
    q: &[f64; dev::N],
    qd_a: &[f64; NA],
    qdd_a: &[f64; NA],
    theta: &[f64; dev::NB],
) -> Result<[f64; NA], ModelError> {
    let y = dev::regressor(&dev::Params {}, q, qd_a, qdd_a)?;
    Ok(std::array::from_fn(|i| {
        y[i].iter().zip(theta).map(|(a, b)| a * b).sum()
    }))
}

/// (ΔM_r, Δh_r, ΔG_r).
pub type DynamicsChange = ([[f64; NA]; NA], [f64; NA], [f64; NA]);

/// ΔM_r, Δh_r and ΔG_r of a parameter change `delta` at (q, q̇_a).
pub fn reduced_dynamics_change(
    q: &[f64; dev::N],
    qd_a: &[f64; NA],
    delta: &[f64; dev::NB],
) -> Result<DynamicsChange, ModelError> {
    let zero = [0.0; NA];
    let c0 = regressor_times(q, &zero, &[1.0, 0.0], delta)?;
    let c1 = regressor_times(q, &zero, &[0.0, 1.0], delta)?;
    let gravity = regressor_times(q, &zero, &zero, delta)?;
    let bias = regressor_times(q, qd_a, &zero, delta)?;
    // Y(q, 0, e_j) includes gravity: the column is what the acceleration adds to it.
    let mass = [
        [c0[0] - gravity[0], c1[0] - gravity[0]],
        [c0[1] - gravity[1], c1[1] - gravity[1]],
    ];
    Ok((mass, bias, gravity))
}

/// V(q) of the device with base parameters `theta` (see the module notes).
pub fn potential_energy(q: &[f64; dev::N], theta: &[f64; dev::NB]) -> f64 {
    let (s1, c1) = q[0].sin_cos();
    let (s2, c2) = q[1].sin_cos();
    let (s13, c13) = (q[0] + q[2]).sin_cos();
    let c24 = (q[1] + q[3]).cos();
    dev::G
        * (theta[1] * s1
            + theta[2] * c1
            + theta[4] * s2
            + theta[5] * c2
            + theta[7] * s13
            + theta[8] * c13
            + theta[10] * c24)
}

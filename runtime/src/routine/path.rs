//! The two exercises as paths in joint space: which joint is driven (the *path coordinate* s) and
//! how the other follows, with first and second derivatives so that velocities and
//! accelerations follow by the chain rule.
//!
//! Heel slide: the heel stays on the table, i.e. at the hip's height. Hip, knee and heel form a
//! triangle with sides T (thigh), S (shank) and d (hip–heel); the interior angle at the knee is
//! π − κ, so d² = T² + S² + 2TS cos κ. The hip flexion φ_h is the angle at the hip between the
//! thigh and the hip → heel line (the table): by the law of sines sin φ_h = S sin κ / d and by the
//! law of cosines cos φ_h = (T + S cos κ) / d, hence φ_h = atan2(S sin κ, T + S cos κ). In the
//! device's frame (thigh at ρ1 = π − φ_h, shank at ρ1 + ρ2) the heel's height above the hip is
//! T sin φ_h + S sin(φ_h − κ), which that φ_h makes zero. Derivatives:
//! dφ_h/dκ = S (S + T cos κ) / d², d²φ_h/dκ² = S T (S² − T²) sin κ / d⁴.

use serde::{Deserialize, Serialize};

use crate::patient::LegGeometry;

/// The exercise a session runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exercise {
    /// Hip flexion with the knee held extended (within 5° by default: never straight, where
    /// the leg loop is singular).
    StraightLegRaise,
    /// Coupled hip and knee flexion with the heel kept on the table.
    HeelSlide,
}

/// Position, velocity and acceleration of a joint pair (rad, rad/s, rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct JointMotion {
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub acceleration: [f64; 2],
}

impl JointMotion {
    /// From patient joints (φ_h, κ) to the device's leg angles (ρ1, ρ2) = (π − φ_h, κ).
    pub fn to_leg_angles(&self) -> JointMotion {
        JointMotion {
            position: [std::f64::consts::PI - self.position[0], self.position[1]],
            velocity: [-self.velocity[0], self.velocity[1]],
            acceleration: [-self.acceleration[0], self.acceleration[1]],
        }
    }
}

/// The joints (φ_h, κ) at one value of the path coordinate and their derivatives along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub joints: [f64; 2],
    pub d_ds: [f64; 2],
    pub d2_ds2: [f64; 2],
}

/// An exercise bound to a patient: maps the path coordinate s (rad) to (φ_h, κ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "exercise")]
pub enum JointPath {
    /// s = φ_h; the knee is held at `knee_flexion`.
    StraightLegRaise { knee_flexion: f64 },
    /// s = κ; φ_h = [`heel_slide_hip_flexion`].
    HeelSlide { leg: LegGeometry },
}

impl JointPath {
    pub fn exercise(&self) -> Exercise {
        match self {
            JointPath::StraightLegRaise { .. } => Exercise::StraightLegRaise,
            JointPath::HeelSlide { .. } => Exercise::HeelSlide,
        }
    }

    /// Index of the driven joint in (φ_h, κ).
    pub fn driven_joint(&self) -> usize {
        match self {
            JointPath::StraightLegRaise { .. } => 0,
            JointPath::HeelSlide { .. } => 1,
        }
    }

    pub fn at(&self, s: f64) -> PathPoint {
        match *self {
            JointPath::StraightLegRaise { knee_flexion } => PathPoint {
                joints: [s, knee_flexion],
                d_ds: [1.0, 0.0],
                d2_ds2: [0.0, 0.0],
            },
            JointPath::HeelSlide { leg } => {
                let (hip, d_hip, d2_hip) = heel_slide_hip_with_derivatives(&leg, s);
                PathPoint {
                    joints: [hip, s],
                    d_ds: [d_hip, 1.0],
                    d2_ds2: [d2_hip, 0.0],
                }
            }
        }
    }

    /// Joint motion for path coordinate s moving at ṡ, s̈ (chain rule).
    pub fn joint_motion(&self, s: f64, s_dot: f64, s_ddot: f64) -> JointMotion {
        let p = self.at(s);
        let mut m = JointMotion {
            position: p.joints,
            ..JointMotion::default()
        };
        for j in 0..2 {
            m.velocity[j] = p.d_ds[j] * s_dot;
            m.acceleration[j] = p.d2_ds2[j] * s_dot * s_dot + p.d_ds[j] * s_ddot;
        }
        m
    }
}

/// Hip flexion (rad) that keeps the heel at the hip's height for knee flexion κ (rad).
pub fn heel_slide_hip_flexion(leg: &LegGeometry, knee_flexion: f64) -> f64 {
    heel_slide_hip_with_derivatives(leg, knee_flexion).0
}

fn heel_slide_hip_with_derivatives(leg: &LegGeometry, kappa: f64) -> (f64, f64, f64) {
    let (t, s) = (leg.thigh, leg.shank);
    let (sin_k, cos_k) = kappa.sin_cos();
    let d2 = t * t + s * s + 2.0 * t * s * cos_k;
    let hip = (s * sin_k).atan2(t + s * cos_k);
    let d_hip = s * (s + t * cos_k) / d2;
    let d2_hip = s * t * (s * s - t * t) * sin_k / (d2 * d2);
    (hip, d_hip, d2_hip)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_segments_at_right_angle_give_45_degrees() {
        let leg = LegGeometry::new(0.4, 0.4).unwrap();
        let hip = heel_slide_hip_flexion(&leg, std::f64::consts::FRAC_PI_2);
        assert!((hip - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let leg = LegGeometry::new(0.42, 0.386).unwrap();
        let h = 1e-5;
        for k in 1..14 {
            let kappa = f64::from(k) * 0.17;
            let (_, d1, d2) = heel_slide_hip_with_derivatives(&leg, kappa);
            let f = |x| heel_slide_hip_flexion(&leg, x);
            let fd1 = (f(kappa + h) - f(kappa - h)) / (2.0 * h);
            let fd2 = (f(kappa + h) - 2.0 * f(kappa) + f(kappa - h)) / (h * h);
            assert!((d1 - fd1).abs() < 1e-8, "κ {kappa}: {d1} vs {fd1}");
            assert!((d2 - fd2).abs() < 1e-4, "κ {kappa}: {d2} vs {fd2}");
        }
    }
}

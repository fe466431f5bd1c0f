//! The angle of one link relative to another (or to the ground) from the orientations of two
//! IMUs, one on each, about the normal of the mechanism's plane, with zero calibration at a
//! known pose. Two methods, each right where the other is weak:
//!
//! - **Relative quaternion**: r = q_ref* ⊗ q_link; after calibration at a pose of known angle
//!   θ₀ (orientation r₀), r ⊗ r₀* is a rotation about the plane normal as seen by the reference
//!   IMU, and θ = θ₀ + twist(r ⊗ r₀*, n_ref). Mounting misalignments cancel exactly and it works
//!   in any plane orientation. It needs the two IMUs' heading references (yaw about gravity,
//!   integrated gyro in IMU mode 0x08) to agree *at calibration*: a mismatch that appears later
//!   only swings the rotation axis in a vertical plane and leaves the twist exact, but a mismatch
//!   present at calibration errs once the reference link moves (0.014 rad for 10° of mismatch
//!   and 0.7 rad of motion, see the tests).
//! - **Gravity inclination**: each IMU's up vector in its own frame, u = q* ⊗ ẑ ⊗ q, has an
//!   angle φ in the plane ⟂ n (measured from the IMU's own in-plane axis); θ = θ₀ + wrap((φ_ref
//!   − φ_link) − (φ_ref,0 − φ_link,0)). Immune to heading drift (tilt from gravity is absolute),
//!   but needs gravity in the mechanism's plane (a vertical plane, as the sagittal plane of the
//!   leg is); it fails when gravity is nearly along the normal.
//!
//! The plane normal is given in each IMU's frame (its mounting); the default is the IMU's z.

use super::quaternion::{Quaternion, Vector3, cross, dot, normalize, wrap_angle};

/// How the relative angle is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleMethod {
    RelativeQuaternion,
    GravityInclination,
}

/// Why an angle cannot be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkAngleError {
    #[error("plane normal {0:?} is not a usable direction")]
    InvalidNormal(Vector3),
    #[error("calibration angle {0} is not finite")]
    InvalidCalibrationAngle(f64),
    #[error("link angle not calibrated: calibrate at a known pose first")]
    NotCalibrated,
    #[error("{which} orientation is not a unit quaternion (norm {norm})")]
    NotUnit { which: &'static str, norm: f64 },
    #[error(
        "gravity is {deg:.1}° from the plane normal in the {which} IMU: too close to measure an \
         in-plane inclination (at least {min_deg:.0}° needed)"
    )]
    GravityAlongNormal {
        which: &'static str,
        deg: f64,
        min_deg: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Zero {
    Quaternion(Quaternion),
    Inclination(f64),
}

/// Computes a calibrated link angle from two orientations.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkAngleEstimator {
    method: AngleMethod,
    normal_ref: Vector3,
    normal_link: Vector3,
    zero: Option<(Zero, f64)>,
    /// Smallest angle (rad) between gravity and the normal for the inclination method.
    min_gravity_angle: f64,
}

/// Least angle between gravity and the plane normal for the inclination method: below it the
/// in-plane component of gravity is under sin 20° ≈ 34 % and noise dominates.
const MIN_GRAVITY_ANGLE_DEG: f64 = 20.0;

impl LinkAngleEstimator {
    /// `normal_ref` / `normal_link`: the plane normal in the reference / link IMU's frame.
    pub fn new(
        method: AngleMethod,
        normal_ref: Vector3,
        normal_link: Vector3,
    ) -> Result<Self, LinkAngleError> {
        let normal_ref = normalize(normal_ref).ok_or(LinkAngleError::InvalidNormal(normal_ref))?;
        let normal_link =
            normalize(normal_link).ok_or(LinkAngleError::InvalidNormal(normal_link))?;
        Ok(LinkAngleEstimator {
            method,
            normal_ref,
            normal_link,
            zero: None,
            min_gravity_angle: MIN_GRAVITY_ANGLE_DEG.to_radians(),
        })
    }

    /// Both IMUs mounted with their z axis along the plane normal.
    pub fn with_z_normal(method: AngleMethod) -> Self {
        LinkAngleEstimator {
            method,
            normal_ref: [0.0, 0.0, 1.0],
            normal_link: [0.0, 0.0, 1.0],
            zero: None,
            min_gravity_angle: MIN_GRAVITY_ANGLE_DEG.to_radians(),
        }
    }

    pub fn method(&self) -> AngleMethod {
        self.method
    }

    pub fn is_calibrated(&self) -> bool {
        self.zero.is_some()
    }

    fn unit(q: Quaternion, which: &'static str) -> Result<Quaternion, LinkAngleError> {
        let norm = q.norm();
        if !(0.9..=1.1).contains(&norm) {
            return Err(LinkAngleError::NotUnit { which, norm });
        }
        q.normalized()
            .ok_or(LinkAngleError::NotUnit { which, norm })
    }

    /// In-plane inclination of gravity in one IMU's frame (rad).
    fn inclination(
        &self,
        q: Quaternion,
        normal: Vector3,
        which: &'static str,
    ) -> Result<f64, LinkAngleError> {
        let up = q.rotate_inverse([0.0, 0.0, 1.0]);
        let along = dot(up, normal).clamp(-1.0, 1.0);
        let from_normal = libm::acos(along.abs());
        if from_normal < self.min_gravity_angle {
            return Err(LinkAngleError::GravityAlongNormal {
                which,
                deg: from_normal.to_degrees(),
                min_deg: self.min_gravity_angle.to_degrees(),
            });
        }
        // In-plane axes fixed to the IMU: its x (or y if x is the normal) projected.
        let seed = if dot([1.0, 0.0, 0.0], normal).abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let d = dot(seed, normal);
        let e1 = normalize([
            seed[0] - d * normal[0],
            seed[1] - d * normal[1],
            seed[2] - d * normal[2],
        ])
        .ok_or(LinkAngleError::InvalidNormal(normal))?;
        let e2 = cross(normal, e1);
        Ok(libm::atan2(dot(up, e2), dot(up, e1)))
    }

    fn measure(&self, q_ref: Quaternion, q_link: Quaternion) -> Result<Zero, LinkAngleError> {
        let q_ref = Self::unit(q_ref, "reference")?;
        let q_link = Self::unit(q_link, "link")?;
        Ok(match self.method {
            AngleMethod::RelativeQuaternion => Zero::Quaternion(q_ref.conjugate() * q_link),
            AngleMethod::GravityInclination => Zero::Inclination(
                self.inclination(q_ref, self.normal_ref, "reference")?
                    - self.inclination(q_link, self.normal_link, "link")?,
            ),
        })
    }

    /// Declares the present pose to be at `known_angle` (rad).
    pub fn calibrate(
        &mut self,
        q_ref: Quaternion,
        q_link: Quaternion,
        known_angle: f64,
    ) -> Result<(), LinkAngleError> {
        if !known_angle.is_finite() {
            return Err(LinkAngleError::InvalidCalibrationAngle(known_angle));
        }
        self.zero = Some((self.measure(q_ref, q_link)?, known_angle));
        Ok(())
    }

    /// The calibrated link angle (rad), wrapped to (−π, π] around the calibration angle.
    pub fn angle(&self, q_ref: Quaternion, q_link: Quaternion) -> Result<f64, LinkAngleError> {
        let (zero, known) = self.zero.ok_or(LinkAngleError::NotCalibrated)?;
        let delta = match (self.measure(q_ref, q_link)?, zero) {
            (Zero::Quaternion(r), Zero::Quaternion(r0)) => {
                (r * r0.conjugate()).twist_angle(self.normal_ref)
            }
            (Zero::Inclination(phi), Zero::Inclination(phi0)) => wrap_angle(phi - phi0),
            _ => return Err(LinkAngleError::NotCalibrated),
        };
        Ok(known + delta)
    }
}

//! Unit quaternions for IMU orientations: Hamilton product, conjugate, rotation of vectors,
//! axis–angle construction, and the *twist* angle about an axis (the rotation about that axis
//! left after removing any swing of the axis itself), which is what a revolute joint's angle is.
//!
//! Hand-written rather than nalgebra's `UnitQuaternion`: this module is part of the `no_std`
//! driver stack (nalgebra would bring its whole build into the production binary for a few
//! dozen lines), and the twist angle about an axis, which the link angle needs, is not one of
//! nalgebra's operations. Float functions come from `libm`, so host and target compute alike.
//!
//! Convention: a quaternion q maps sensor-frame vectors to the reference (world) frame,
//! v_world = q ⊗ v_sensor ⊗ q*, as the BNO055 reports its orientation.

use core::f64::consts::PI;
use core::ops::Mul;

/// A quaternion w + x i + y j + z k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A 3-vector.
pub type Vector3 = [f64; 3];

pub fn dot(a: Vector3, b: Vector3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: Vector3, b: Vector3) -> Vector3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(a: Vector3) -> f64 {
    libm::sqrt(dot(a, a))
}

/// `a / |a|`, or `None` for a (nearly) zero or non-finite vector.
pub fn normalize(a: Vector3) -> Option<Vector3> {
    let n = norm(a);
    (n.is_finite() && n > 1e-12).then(|| [a[0] / n, a[1] / n, a[2] / n])
}

/// An angle wrapped to (−π, π].
pub fn wrap_angle(angle: f64) -> f64 {
    let turn = 2.0 * PI;
    let rem = (angle + PI) % turn; // Euclidean remainder: `%` keeps the dividend's sign
    let wrapped = if rem < 0.0 { rem + turn } else { rem } - PI;
    if wrapped <= -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Quaternion { w, x, y, z }
    }

    /// The rotation by `angle` (rad, right-handed) about `axis`; `None` for a zero axis.
    pub fn from_axis_angle(axis: Vector3, angle: f64) -> Option<Self> {
        let [x, y, z] = normalize(axis)?;
        let (s, c) = libm::sincos(angle / 2.0);
        Some(Quaternion::new(c, s * x, s * y, s * z))
    }

    pub fn norm(&self) -> f64 {
        libm::sqrt(self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z)
    }

    /// The unit quaternion in the same direction, or `None` for a (nearly) zero or non-finite one.
    pub fn normalized(&self) -> Option<Self> {
        let n = self.norm();
        (n.is_finite() && n > 1e-9)
            .then(|| Quaternion::new(self.w / n, self.x / n, self.y / n, self.z / n))
    }

    pub fn conjugate(&self) -> Self {
        Quaternion::new(self.w, -self.x, -self.y, -self.z)
    }

    pub fn vector(&self) -> Vector3 {
        [self.x, self.y, self.z]
    }

    /// `q ⊗ v ⊗ q*` for a unit quaternion: `v` from the sensor frame to the reference frame.
    pub fn rotate(&self, v: Vector3) -> Vector3 {
        let u = self.vector();
        let t = cross(u, v).map(|c| 2.0 * c);
        let ut = cross(u, t);
        [
            v[0] + self.w * t[0] + ut[0],
            v[1] + self.w * t[1] + ut[1],
            v[2] + self.w * t[2] + ut[2],
        ]
    }

    /// `q* ⊗ v ⊗ q`: `v` from the reference frame into the sensor frame.
    pub fn rotate_inverse(&self, v: Vector3) -> Vector3 {
        self.conjugate().rotate(v)
    }

    /// The angle (rad, in (−π, π]) of this rotation's twist about the unit `axis`:
    /// 2 atan2(v·n, w). For a rotation purely about `axis` it is the rotation angle.
    pub fn twist_angle(&self, axis: Vector3) -> f64 {
        wrap_angle(2.0 * libm::atan2(dot(self.vector(), axis), self.w))
    }

    /// The angle between two orientations (rad, 0..=π).
    pub fn angle_to(&self, other: &Quaternion) -> f64 {
        let d = (self.w * other.w + self.x * other.x + self.y * other.y + self.z * other.z).abs();
        2.0 * libm::acos(d.min(1.0))
    }
}

impl Mul for Quaternion {
    type Output = Quaternion;
    /// Hamilton product: `(a * b)` rotates by `b` first, then by `a`.
    fn mul(self, b: Quaternion) -> Quaternion {
        let a = self;
        Quaternion::new(
            a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        )
    }
}

impl From<bno055::mint::Quaternion<f32>> for Quaternion {
    fn from(q: bno055::mint::Quaternion<f32>) -> Self {
        Quaternion::new(
            f64::from(q.s),
            f64::from(q.v.x),
            f64::from(q.v.y),
            f64::from(q.v.z),
        )
    }
}

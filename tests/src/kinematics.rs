//! Forward kinematics of the joint tree, generic over the number type: the world pose of every
//! body, and world positions of points on bodies. Child frame =
//! parent ∘ Trans(origin) ∘ Rot(fixed rpy) ∘ Motion(axis, q); planar specs are the special case
//! of z axes and zero z components, so everything here is 3-D.

use crate::model::{NumericModel, PointOnBody};
use crate::number::{Real, constant};
use nalgebra::{Matrix3, Vector3};

/// A body's world pose: `x_world = translation + rotation · x_body`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose<T: Real> {
    pub rotation: Matrix3<T>,
    pub translation: Vector3<T>,
}

impl<T: Real> Pose<T> {
    /// World position of a point given in the body frame.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<T> {
        self.translation + self.rotation * p.map(constant::<T>)
    }
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
pub fn axis_rotation<T: Real>(axis: &Vector3<f64>, angle: T) -> Matrix3<T> {
    let (s, c) = (angle.sin(), angle.cos());
    let v = T::one() - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Matrix3::new(
        c + v * (x * x),
        v * (x * y) - s * z,
        v * (x * z) + s * y,
        v * (x * y) + s * z,
        c + v * (y * y),
        v * (y * z) - s * x,
        v * (x * z) - s * y,
        v * (y * z) + s * x,
        c + v * (z * z),
    )
}

impl NumericModel {
    /// World pose of every body (index = body index) at coordinates `q` (model order).
    pub fn body_poses<T: Real>(&self, q: &[T]) -> Vec<Pose<T>> {
        let identity = Pose {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        };
        let mut poses = vec![identity; self.bodies.len()];
        for j in &self.joints {
            let parent = j.parent.map_or(identity, |p| poses[p]);
            let joint_rotation = parent.rotation * j.rotation.map(constant::<T>);
            let at = parent.transform_point(&j.origin);
            let qj = q[j.coordinate];
            poses[j.child] = if j.prismatic {
                Pose {
                    rotation: joint_rotation,
                    translation: at + joint_rotation * j.axis.map(|a| qj * a),
                }
            } else {
                Pose {
                    rotation: joint_rotation * axis_rotation(&j.axis, qj),
                    translation: at,
                }
            };
        }
        poses
    }

    /// World position of a point on a body, from precomputed poses.
    pub fn point_in_world<T: Real>(&self, poses: &[Pose<T>], point: &PointOnBody) -> Vector3<T> {
        poses[point.body].transform_point(&point.position)
    }

    /// World positions of every body's centre of mass.
    pub fn com_positions<T: Real>(&self, q: &[T]) -> Vec<Vector3<T>> {
        let poses = self.body_poses(q);
        poses
            .iter()
            .zip(&self.bodies)
            .map(|(pose, b)| pose.transform_point(&b.com))
            .collect()
    }
}

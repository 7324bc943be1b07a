//! The only place that converts between nalgebra (the cell's types) and parry3d's glam types.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};

pub fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

pub fn point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

pub fn from_vector(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

pub fn rotation(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

pub fn from_rotation(r: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z))
}

pub fn pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vector(&iso.translation.vector), rotation(&iso.rotation))
}

pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(from_vector(p.translation)), from_rotation(p.rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_agrees_on_transforming_a_point() {
        let iso = Isometry3::new(Vector3::new(0.3, -0.2, 0.1), Vector3::new(0.4, -1.1, 2.0));
        let back = from_pose(&pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        let p = Point3::new(0.05, 0.7, -0.3);
        let ours = iso * p;
        let theirs = pose(&iso) * point(&p);
        assert!((from_vector(theirs) - ours.coords).norm() < 1e-14);
    }
}

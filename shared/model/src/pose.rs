//! Rigid poses in the world frame, and their `{"position", "quat_xyzw"}` file form.
//!
//! The world frame is the robot base (DH frame 0, URDF `base`). `position` is the centre of
//! an object's bounding box. Rotations read from files are validated here, once, for every
//! format: quaternions must be unit length within 1e-3, rotation matrices proper
//! (orthonormal within 1e-3, determinant +1), and nothing may be NaN or infinite.

use nalgebra::{Isometry3, IsometryMatrix3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::input_error::InputError;

/// How far from unit length a quaternion, or from orthonormal a rotation matrix, may be.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// A rigid transform: where an object's box centre is, and how it is turned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose(pub Isometry3<f64>);

impl Pose {
    pub fn new(position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Self {
        Pose(Isometry3::from_parts(Translation3::from(position), rotation))
    }

    pub fn identity() -> Self {
        Pose(Isometry3::identity())
    }

    pub fn position(&self) -> Vector3<f64> {
        self.0.translation.vector
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.0.rotation
    }

    pub fn isometry(&self) -> &Isometry3<f64> {
        &self.0
    }

    /// The file form, with the quaternion as stored (no sign change).
    pub fn to_json(&self) -> PoseJson {
        let p = self.position();
        let q = self.rotation();
        PoseJson { position: [p.x, p.y, p.z], quat_xyzw: [q.i, q.j, q.k, q.w] }
    }

    /// Validates and normalises the file form.
    pub fn from_json(json: &PoseJson) -> Result<Pose, InputError> {
        for (i, v) in json.position.iter().enumerate() {
            if !v.is_finite() {
                return Err(InputError::field(format!("position[{i}]"), format!("{v} is not finite")));
            }
        }
        let [x, y, z, w] = json.quat_xyzw;
        let rotation = unit_quaternion(x, y, z, w).map_err(|r| InputError::field("quat_xyzw", r))?;
        Ok(Pose::new(Vector3::from(json.position), rotation))
    }
}

/// A pose as written in files: `{"position": [x, y, z], "quat_xyzw": [qx, qy, qz, qw]}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseJson {
    pub position: [f64; 3],
    pub quat_xyzw: [f64; 4],
}

/// A unit quaternion from its components, rejecting NaN/inf and norms off by more than 1e-3.
pub fn unit_quaternion(x: f64, y: f64, z: f64, w: f64) -> Result<UnitQuaternion<f64>, String> {
    if ![x, y, z, w].iter().all(|v| v.is_finite()) {
        return Err(format!("[{x}, {y}, {z}, {w}] has a value that is not finite"));
    }
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if (norm - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(format!("quaternion norm is {norm:.6}, not 1 (tolerance {ROTATION_TOLERANCE})"));
    }
    // Normalise only what is not unit already, so that reading a written pose again gives
    // the same bits (content ids hash the values).
    if (norm - 1.0).abs() <= 8.0 * f64::EPSILON {
        Ok(UnitQuaternion::new_unchecked(q))
    } else {
        Ok(UnitQuaternion::from_quaternion(q))
    }
}

/// A rotation matrix from a 3×3 matrix that must be proper: orthonormal within 1e-3,
/// determinant +1. It is re-orthonormalised only if it is not orthonormal to rounding
/// already, so that reading a written matrix again gives the same bits.
pub fn proper_rotation(m: &Matrix3<f64>) -> Result<Rotation3<f64>, String> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err("the rotation has a value that is not finite".into());
    }
    let off = (m.transpose() * m - Matrix3::identity()).abs().max();
    if off > ROTATION_TOLERANCE {
        return Err(format!(
            "the rotation is not orthonormal (RᵀR differs from I by {off:.2e}, tolerance {ROTATION_TOLERANCE})"
        ));
    }
    let det = m.determinant();
    if det < 0.0 {
        return Err(format!("the rotation is a reflection (determinant {det:.4}), not a proper rotation"));
    }
    if off <= 1e-12 {
        return Ok(Rotation3::from_matrix_unchecked(*m));
    }
    // Gram-Schmidt: closed form, no iteration that could fail to converge, and within the
    // matrix's own deviation (≤ 1e-3) of it.
    let x = m.column(0).normalize();
    let y = (m.column(1) - x * x.dot(&m.column(1))).normalize();
    let z = x.cross(&y);
    Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])))
}

/// A rotation from a 3×3 matrix that must be proper (see [`proper_rotation`]).
pub fn rotation_from_matrix(m: &Matrix3<f64>) -> Result<UnitQuaternion<f64>, String> {
    Ok(UnitQuaternion::from_rotation_matrix(&proper_rotation(m)?))
}

/// A rigid transform from a row-major 4×4 homogeneous matrix (`[[R | t], [0 0 0 1]]`),
/// kept in matrix form (camera calibrations are written back as matrices).
pub fn isometry_from_rows(rows: &[[f64; 4]; 4]) -> Result<IsometryMatrix3<f64>, String> {
    if !rows.iter().flatten().all(|v| v.is_finite()) {
        return Err("the matrix has a value that is not finite".into());
    }
    let last = rows[3];
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(format!("the last row is {last:?}, expected [0, 0, 0, 1]"));
    }
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    let rotation = proper_rotation(&r)?;
    let t = Vector3::new(rows[0][3], rows[1][3], rows[2][3]);
    Ok(IsometryMatrix3::from_parts(Translation3::from(t), rotation))
}

/// The row-major 4×4 form of a rigid transform.
pub fn isometry_to_rows(iso: &IsometryMatrix3<f64>) -> [[f64; 4]; 4] {
    let r = iso.rotation.matrix();
    let t = iso.translation.vector;
    std::array::from_fn(|i| if i < 3 { [r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]] } else { [0.0, 0.0, 0.0, 1.0] })
}

/// The quaternion form of a matrix-form transform.
pub fn to_quaternion_form(iso: &IsometryMatrix3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(iso.translation, UnitQuaternion::from_rotation_matrix(&iso.rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    #[allow(clippy::approx_constant)] // the 7-digit value a file would carry
    fn reads_and_normalises() {
        let p = Pose::from_json(&PoseJson { position: [0.5, 0.2, 0.015], quat_xyzw: [0.0, 0.0, 0.7071068, 0.7071068] })
            .unwrap();
        assert!((p.rotation().angle() - FRAC_PI_2).abs() < 1e-6);
        assert!((p.rotation().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reading_a_written_pose_gives_the_same_bits() {
        for i in 0..1000 {
            let a = i as f64 * 0.0137;
            let q = UnitQuaternion::from_euler_angles(a.sin(), 0.3 * a.cos(), a);
            let once = Pose::from_json(&Pose::new(Vector3::new(a, -a, 0.5), q).to_json()).unwrap();
            let twice = Pose::from_json(&once.to_json()).unwrap();
            assert_eq!(once.to_json(), twice.to_json());
        }
    }

    #[test]
    fn rejects_bad_quaternions() {
        let bad = |q: [f64; 4]| Pose::from_json(&PoseJson { position: [0.0; 3], quat_xyzw: q });
        assert!(bad([0.0, 0.0, 0.0, 1.01]).unwrap_err().reason.contains("norm"));
        assert!(bad([f64::NAN, 0.0, 0.0, 1.0]).is_err());
        let e = Pose::from_json(&PoseJson { position: [0.0, f64::INFINITY, 0.0], quat_xyzw: [0.0, 0.0, 0.0, 1.0] })
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("position[1]"));
    }

    #[test]
    fn rejects_improper_rotations() {
        let reflection = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        assert!(rotation_from_matrix(&reflection).unwrap_err().contains("reflection"));
        let sheared = Matrix3::new(1.0, 0.01, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(rotation_from_matrix(&sheared).unwrap_err().contains("orthonormal"));
        let r = Rotation3::from_euler_angles(0.1, 0.2, 0.3);
        let q = rotation_from_matrix(r.matrix()).unwrap();
        assert!(q.angle_to(&UnitQuaternion::from_rotation_matrix(&r)) < 1e-12);
    }

    #[test]
    fn homogeneous_round_trip_is_exact_after_the_first_read() {
        let iso = IsometryMatrix3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.1, -0.2, 0.3));
        let mut rows = isometry_to_rows(&iso);
        // Files carry rounded values: the first read re-orthonormalises, later reads keep bits.
        for r in rows.iter_mut().take(3) {
            for v in r.iter_mut().take(3) {
                *v = (*v * 1e9).round() / 1e9;
            }
        }
        let once = isometry_from_rows(&rows).unwrap();
        assert!(once.rotation.angle_to(&iso.rotation) < 1e-8);
        let twice = isometry_from_rows(&isometry_to_rows(&once)).unwrap();
        assert_eq!(once, twice);
        let mut rows = isometry_to_rows(&iso);
        rows[3][0] = 0.5;
        assert!(isometry_from_rows(&rows).unwrap_err().contains("last row"));
    }
}

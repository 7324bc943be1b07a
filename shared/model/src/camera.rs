//! Camera calibration (`camera/1`): where a camera is in the world, and its intrinsics.
//!
//! `T_world_camera` maps points of the camera frame (OpenCV: x right, y down, z forward)
//! into the world frame. Pose estimates come in the camera frame; perception composes them
//! with this transform.

use nalgebra::{Isometry3, IsometryMatrix3, Matrix3};
use serde::{Deserialize, Serialize};

use crate::input_error::InputError;
use crate::pose::{isometry_from_rows, isometry_to_rows, to_quaternion_form};

pub const CAMERA_FORMAT: &str = "camera/1";

/// A calibrated pinhole camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Kept as a matrix, as calibrations are written, so that files round-trip exactly.
    pub t_world_camera: IsometryMatrix3<f64>,
    /// Intrinsics `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]` (pixels).
    pub k: Matrix3<f64>,
    pub width: u32,
    pub height: u32,
}

/// The file form of `camera/1`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    pub format: String,
    #[serde(rename = "T_world_camera")]
    pub t_world_camera: [[f64; 4]; 4],
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// Parses and validates a `camera/1` document.
    pub fn from_json_str(text: &str) -> Result<Camera, InputError> {
        let json: CameraJson = InputError::from_json(text)?;
        Camera::from_json(&json)
    }

    pub fn from_json(json: &CameraJson) -> Result<Camera, InputError> {
        if json.format != CAMERA_FORMAT {
            return Err(InputError::field("format", format!("is `{}`, expected `{CAMERA_FORMAT}`", json.format)));
        }
        let t_world_camera =
            isometry_from_rows(&json.t_world_camera).map_err(|r| InputError::field("T_world_camera", r))?;
        let k = Matrix3::from_fn(|i, j| json.k[i][j]);
        Camera::check_intrinsics(&k, json.width, json.height)?;
        Ok(Camera { t_world_camera, k, width: json.width, height: json.height })
    }

    /// Checks K and the image size: finite, positive focal lengths, the pinhole form.
    pub fn check_intrinsics(k: &Matrix3<f64>, width: u32, height: u32) -> Result<(), InputError> {
        if !k.iter().all(|v| v.is_finite()) {
            return Err(InputError::field("K", "has a value that is not finite"));
        }
        if k[(0, 0)] <= 0.0 || k[(1, 1)] <= 0.0 {
            return Err(InputError::field(
                "K",
                format!("focal lengths fx={} fy={} must be positive", k[(0, 0)], k[(1, 1)]),
            ));
        }
        if k[(1, 0)] != 0.0 || k[(2, 0)] != 0.0 || k[(2, 1)] != 0.0 || k[(2, 2)] != 1.0 {
            return Err(InputError::field("K", "must have the pinhole form [[fx, s, cx], [0, fy, cy], [0, 0, 1]]"));
        }
        if width == 0 || height == 0 {
            return Err(InputError::field("width", format!("image size {width}×{height} must be positive")));
        }
        Ok(())
    }

    /// Moves a camera-frame pose into the world frame.
    pub fn to_world(&self, in_camera: &Isometry3<f64>) -> Isometry3<f64> {
        to_quaternion_form(&self.t_world_camera) * in_camera
    }

    pub fn to_json(&self) -> CameraJson {
        CameraJson {
            format: CAMERA_FORMAT.into(),
            t_world_camera: isometry_to_rows(&self.t_world_camera),
            k: std::array::from_fn(|i| std::array::from_fn(|j| self.k[(i, j)])),
            width: self.width,
            height: self.height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: &str = r#"{"format": "camera/1",
        "T_world_camera": [[0, 0, 1, -0.2], [-1, 0, 0, 0.1], [0, -1, 0, 0.4], [0, 0, 0, 1]],
        "K": [[600, 0, 360], [0, 600, 270], [0, 0, 1]], "width": 720, "height": 540}"#;

    #[test]
    fn reads_a_camera() {
        let cam = Camera::from_json_str(CAM).unwrap();
        // The optical axis (camera z) looks along world +x.
        let z = cam.t_world_camera.rotation * nalgebra::Vector3::z();
        assert!((z - nalgebra::Vector3::x()).norm() < 1e-12);
        assert_eq!(cam.width, 720);
        let again = Camera::from_json(&cam.to_json()).unwrap();
        assert_eq!(again, cam, "a written camera reads back bit for bit");
    }

    #[test]
    fn rejects_bad_cameras() {
        let e = Camera::from_json_str(&CAM.replace("[0, 0, 1, -0.2]", "[0, 0, -1, -0.2]")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("T_world_camera"));
        let e = Camera::from_json_str(&CAM.replace("[[600", "[[-600")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("K"));
        let e = Camera::from_json_str(&CAM.replace("camera/1", "camera/2")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("format"));
        assert!(Camera::from_json_str(&CAM[..40]).is_err());
    }
}

//! `motion ik` and `motion fk`: the arm's kinematics from the command line, for checking a
//! pose or a configuration by hand. Both use the flange pose in the world frame (DH frame 0,
//! URDF `base`, no tool offset).
//!
//! - `ik --robot ur5 --pose "x y z qx qy qz qw"` prints every solution, before joint limits,
//!   as a JSON array of six-angle arrays, angles in (−π, π], sorted lexicographically.
//! - `fk --robot ur5 --q "q1 … q6"` prints the pose as a formats.md Pose, with qw ≥ 0.

use copycell_config::RobotModel;
use copycell_kinematics::{Arm, Joints, inverse};
use copycell_model::Pose;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Why an argument is refused (the CLI exits 2 with this message).
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ArgError {
    #[error("--robot: `{0}` is not a robot model (ur5 or ur5e)")]
    Robot(String),
    #[error("--{flag}: expected {expected} numbers separated by spaces, got {got}")]
    Count { flag: &'static str, expected: usize, got: usize },
    #[error("--{flag}: value {index} (`{text}`) is not a finite number")]
    Number { flag: &'static str, index: usize, text: String },
    #[error("--pose: the quaternion [{0}] is not a unit quaternion (norm off by more than 1e-3)")]
    Quaternion(String),
}

pub fn robot(name: &str) -> Result<RobotModel, ArgError> {
    match name {
        "ur5" => Ok(RobotModel::Ur5),
        "ur5e" => Ok(RobotModel::Ur5e),
        other => Err(ArgError::Robot(other.to_string())),
    }
}

fn numbers<const N: usize>(flag: &'static str, text: &str) -> Result<[f64; N], ArgError> {
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.len() != N {
        return Err(ArgError::Count { flag, expected: N, got: words.len() });
    }
    let mut out = [0.0; N];
    for (i, w) in words.iter().enumerate() {
        out[i] = w.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| ArgError::Number {
            flag,
            index: i,
            text: (*w).to_string(),
        })?;
    }
    Ok(out)
}

/// Parses `--pose "x y z qx qy qz qw"`.
pub fn parse_pose(text: &str) -> Result<Isometry3<f64>, ArgError> {
    let [x, y, z, qx, qy, qz, qw] = numbers::<7>("pose", text)?;
    let q = Quaternion::new(qw, qx, qy, qz);
    if (q.norm() - 1.0).abs() > 1e-3 {
        return Err(ArgError::Quaternion(format!("{qx}, {qy}, {qz}, {qw}")));
    }
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q)))
}

/// Parses `--q "q1 … q6"`.
pub fn parse_joints(text: &str) -> Result<Joints, ArgError> {
    Ok(Joints::from(numbers::<6>("q", text)?))
}

/// The `ik` answer: every solution as a JSON array of six-angle arrays.
pub fn ik_json(model: RobotModel, pose: &Isometry3<f64>) -> String {
    let solutions: Vec<[f64; 6]> =
        inverse(&Arm::of(model), pose).iter().map(|q| [q[0], q[1], q[2], q[3], q[4], q[5]]).collect();
    serde_json::to_string(&solutions).unwrap_or_else(|e| unreachable!("six finite numbers serialise: {e}"))
}

/// The `fk` answer: the flange pose as a formats.md Pose, its quaternion with qw ≥ 0.
pub fn fk_json(model: RobotModel, q: &Joints) -> String {
    let at = Arm::of(model).forward(q);
    let mut rotation = at.rotation;
    if rotation.w < 0.0 {
        rotation = UnitQuaternion::new_unchecked(-rotation.into_inner());
    }
    let pose = Pose::new(Vector3::from(at.translation.vector), rotation);
    serde_json::to_string(&pose.to_json()).unwrap_or_else(|e| unreachable!("a pose serialises: {e}"))
}

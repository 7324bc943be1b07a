//! The `motion ik` / `motion fk` answers and their argument errors.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_config::RobotModel;
use copycell_motion::kinematics_cli::{ArgError, fk_json, ik_json, parse_joints, parse_pose, robot};

#[test]
fn fk_then_ik_on_the_published_vector() {
    let q = parse_joints("0.3 -1.2 1.5 -1.9 -1.57 0.4").unwrap();
    let fk: serde_json::Value = serde_json::from_str(&fk_json(RobotModel::Ur5, &q)).unwrap();
    let p: Vec<f64> = fk["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((p[0] + 0.565522).abs() < 1e-5 && (p[1] + 0.289258).abs() < 1e-5 && (p[2] - 0.289857).abs() < 1e-5, "{fk}");
    let quat: Vec<f64> = fk["quat_xyzw"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(quat[3] >= 0.0, "qw ≥ 0: {fk}");
    let text = format!("{} {} {} {} {} {} {}", p[0], p[1], p[2], quat[0], quat[1], quat[2], quat[3]);
    let solutions: Vec<[f64; 6]> =
        serde_json::from_str(&ik_json(RobotModel::Ur5, &parse_pose(&text).unwrap())).unwrap();
    assert_eq!(solutions.len(), 8);
    assert!(
        solutions.iter().any(|s| s.iter().zip([0.3, -1.2, 1.5, -1.9, -1.57, 0.4]).all(|(a, b)| (a - b).abs() < 1e-6))
    );
    assert!(solutions.windows(2).all(|w| w[0] < w[1]), "sorted: {solutions:?}");
}

#[test]
fn the_ur5e_is_a_different_arm() {
    let q = parse_joints("0 0 0 0 0 0").unwrap();
    assert_ne!(fk_json(RobotModel::Ur5, &q), fk_json(RobotModel::Ur5e, &q));
    assert_eq!(robot("ur5e"), Ok(RobotModel::Ur5e));
}

#[test]
fn bad_arguments_say_which_and_why() {
    assert_eq!(robot("ur10").unwrap_err().to_string(), "--robot: `ur10` is not a robot model (ur5 or ur5e)");
    assert_eq!(parse_joints("1 2 3").unwrap_err(), ArgError::Count { flag: "q", expected: 6, got: 3 });
    let e = parse_joints("0 0 nan 0 0 0").unwrap_err().to_string();
    assert!(e.contains("--q") && e.contains("value 2") && e.contains("nan"), "{e}");
    let e = parse_pose("0.5 0 0.3 0 0 0 2").unwrap_err().to_string();
    assert!(e.contains("--pose") && e.contains("unit quaternion"), "{e}");
    assert!(parse_pose("0.5 0 0.3 0 0 0 1").is_ok());
}

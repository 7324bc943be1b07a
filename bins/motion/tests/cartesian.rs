//! Straight flange lines: exact along the way, continuous in the joints, refused where the
//! arm cannot follow.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::f64::consts::FRAC_PI_2;

use copycell_config::JointLimits;
use copycell_kinematics::{Arm, Joints};
use copycell_motion::cartesian::{LineError, LineSettings, line};
use copycell_motion::limits::Limits;
use nalgebra::Translation3;

fn start() -> Joints {
    Joints::from([0.2, -1.2, 1.6, -1.97, -FRAC_PI_2, 0.0])
}

#[test]
fn a_vertical_descent_stays_on_the_line_and_moves_the_joints_smoothly() {
    let arm = Arm::UR5;
    let limits = Limits::new(&JointLimits::default(), 1.0);
    let from = arm.forward(&start());
    let goal = Translation3::new(0.0, 0.0, -0.12) * from;
    let settings = LineSettings::default();
    let path = line(&arm, &start(), &goal, &limits, &settings, &mut |_| Ok(())).unwrap();
    assert_eq!(path[0], start());
    assert!(path.len() >= 25, "12 cm in steps of at most 5 mm: {}", path.len());
    let end = arm.forward(path.last().unwrap());
    assert!((end.translation.vector - goal.translation.vector).norm() < 1e-9);
    for (i, q) in path.iter().enumerate() {
        let p = arm.forward(q).translation.vector;
        assert!(
            (p.x - from.translation.x).abs() < 1e-9 && (p.y - from.translation.y).abs() < 1e-9,
            "step {i} leaves the line"
        );
        assert!(arm.forward(q).rotation.angle_to(&from.rotation) < 1e-9);
        if i > 0 {
            assert!((q - path[i - 1]).amax() <= settings.max_joint_step);
        }
    }
}

#[test]
fn out_of_reach_blocked_and_singular_lines_are_refused() {
    let arm = Arm::UR5;
    let limits = Limits::new(&JointLimits::default(), 1.0);
    let from = arm.forward(&start());
    let far = Translation3::new(1.5, 0.0, 0.0) * from;
    // Stretching out to full reach the elbow straightens: the line fails there, either as
    // out of reach or as a jump at the elbow singularity just before.
    match line(&arm, &start(), &far, &limits, &LineSettings::default(), &mut |_| Ok(())) {
        Err(LineError::Unreachable { percent }) | Err(LineError::Discontinuous { percent, .. }) => {
            assert!(percent < 100.0)
        }
        other => panic!("{other:?}"),
    }
    let down = Translation3::new(0.0, 0.0, -0.1) * from;
    let e = line(&arm, &start(), &down, &limits, &LineSettings::default(), &mut |q| {
        if arm.forward(q).translation.z < from.translation.z - 0.05 {
            Err("the gripper touches the table".into())
        } else {
            Ok(())
        }
    })
    .unwrap_err();
    assert!(matches!(&e, LineError::Blocked { percent, .. } if *percent > 45.0 && *percent < 60.0), "{e}");
    assert!(e.to_string().contains("table"), "{e}");
    // Through the wrist singularity (q5 = 0) at a coarse step, joints 4 and 6 swing.
    let near = Joints::from([0.3, -1.4, 1.4, -0.6, 0.08, 0.0]);
    let across = arm.forward(&Joints::from([0.3, -1.4, 1.4, -0.6, -0.08, 0.0]));
    let coarse = LineSettings { max_joint_step: 0.05, ..LineSettings::default() };
    // Half-way, at q5 = 0, joints 4 and 6 would swing round: refused there.
    match line(&arm, &near, &across, &limits, &coarse, &mut |_| Ok(())) {
        Err(LineError::Discontinuous { percent, joint, jump }) => {
            assert!((45.0..=55.0).contains(&percent), "{percent}");
            assert!(joint == 3 || joint == 5, "{joint}");
            assert!(jump > 0.05);
        }
        other => panic!("{other:?}"),
    }
}

//! The arm models against the published UR5 figures, each other, and themselves: DH forward
//! kinematics on the test vectors of `notes/ur5-rtde.md`, the URDF chain against DH on random
//! configurations, and inverse kinematics round trips.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};

use copycell_kinematics::urdf_chain::Shape;
use copycell_kinematics::{Arm, Joints, UrdfArm, closest_within_limits, inverse, wrap_angle};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config").join(name)
}

fn q(v: [f64; 6]) -> Joints {
    Joints::from(v)
}

fn random_q(rng: &mut SmallRng) -> Joints {
    Joints::from_fn(|_, _| rng.random_range(-PI..PI))
}

#[test]
fn dh_forward_kinematics_matches_the_published_vectors() {
    let arm = Arm::UR5;
    let zero = arm.forward(&Joints::zeros());
    assert!((zero.translation.vector - Vector3::new(-0.81725, -0.19145, -0.00549)).norm() < 1e-5);
    let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    assert!((zero.rotation.to_rotation_matrix().matrix() - r).amax() < 1e-9);
    let up = arm.forward(&q([0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0]));
    assert!((up.translation.vector - Vector3::new(0.0, -0.19145, 1.00106)).norm() < 1e-5);
    let r = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, -1.0, 0.0);
    assert!((up.rotation.to_rotation_matrix().matrix() - r).amax() < 1e-9);
    let p = arm.forward(&q([0.3, -1.2, 1.5, -1.9, -1.57, 0.4])).translation.vector;
    assert!((p - Vector3::new(-0.565522, -0.289258, 0.289857)).norm() < 1e-5, "{p}");
}

#[test]
fn inverse_kinematics_finds_the_eight_published_solutions() {
    let arm = Arm::UR5;
    let pose = arm.forward(&q([0.3, -1.2, 1.5, -1.9, -1.57, 0.4]));
    let published = [
        [0.3, -0.69686, 0.66382, 1.57463, 1.57, -2.74159],
        [0.3, -0.06066, -0.66382, 2.26607, 1.57, -2.74159],
        [0.3, -1.2, 1.5, -1.9, -1.57, 0.4],
        [0.3, 0.22537, -1.5, -0.32537, -1.57, 0.4],
        [-2.4949, 2.91653, 1.49978, -2.81778, 1.56162, 0.74656],
        [-2.4949, -1.94149, -1.49978, -1.24339, 1.56162, 0.74656],
        [-2.4949, -3.08127, 0.66418, 0.87403, -1.56162, -2.39504],
        [-2.4949, -2.44473, -0.66418, 1.56585, -1.56162, -2.39504],
    ];
    let solutions = inverse(&arm, &pose);
    assert_eq!(solutions.len(), 8, "{solutions:?}");
    for p in published {
        let p = Joints::from(p.map(wrap_angle));
        assert!(solutions.iter().any(|s| (s - p).amax() < 2e-5), "{p} not among {solutions:?}");
    }
    for s in &solutions {
        assert!((arm.forward(s).translation.vector - pose.translation.vector).norm() < 1e-9);
        assert!(s.iter().all(|a| *a > -PI && *a <= PI));
    }
    let sorted =
        solutions.windows(2).all(|w| w[0].iter().zip(w[1].iter()).find(|(a, b)| a != b).is_none_or(|(a, b)| a < b));
    assert!(sorted, "solutions are sorted lexicographically: {solutions:?}");
}

#[test]
fn a_hundred_thousand_random_round_trips() {
    let mut rng = SmallRng::seed_from_u64(7);
    for arm in [Arm::UR5, Arm::UR5E] {
        let (mut counted, mut eight) = (0, 0);
        for _ in 0..50_000 {
            let original = random_q(&mut rng);
            let pose = arm.forward(&original);
            let solutions = inverse(&arm, &pose);
            // Away from the wrist, elbow and shoulder singularities every solution is exact and
            // the original is among them.
            let wrist = original[4].sin().abs() > 1e-2;
            let elbow = original[2].sin().abs() > 1e-2;
            let w = pose.translation.vector - (pose.rotation * Vector3::z()) * arm.d6;
            let shoulder = w.xy().norm() > arm.d4 + 1e-3;
            if wrist && elbow && shoulder {
                counted += 1;
                eight += usize::from(solutions.len() == 8);
                let wrapped = original.map(wrap_angle);
                assert!(solutions.iter().any(|s| (s - wrapped).amax() < 1e-6), "{original} not among {solutions:?}");
                for s in &solutions {
                    let at = arm.forward(s);
                    assert!((at.translation.vector - pose.translation.vector).norm() < 1e-9, "{s}");
                    assert!(at.rotation.angle_to(&pose.rotation) < 1e-9, "{s}");
                }
            }
        }
        assert!(counted > 40_000, "{counted}");
        // The notes: about three poses in four have eight solutions.
        assert!(eight * 100 > counted * 60, "{eight} of {counted} with eight solutions");
    }
}

#[test]
fn at_the_wrist_singularity_q6_is_zero_and_every_solution_still_reaches() {
    let arm = Arm::UR5;
    let pose = arm.forward(&q([0.4, -1.0, 1.2, -0.7, 0.0, 0.9]));
    let solutions = inverse(&arm, &pose);
    assert!(!solutions.is_empty());
    for s in &solutions {
        let at = arm.forward(s);
        assert!((at.translation.vector - pose.translation.vector).norm() < 1e-9, "{s}");
        assert!(at.rotation.angle_to(&pose.rotation) < 1e-9);
        if s[4].sin().abs() < 1e-9 {
            assert_eq!(s[5], 0.0, "{s}");
        }
    }
    assert!(solutions.iter().any(|s| s[4].abs() < 1e-9 && s[5] == 0.0), "{solutions:?}");
}

#[test]
fn a_pose_out_of_reach_has_no_solution() {
    let far = Isometry3::translation(2.0, 0.0, 0.3);
    assert!(inverse(&Arm::UR5, &far).is_empty());
    // On the shoulder axis the wrist cannot be offset by d4.
    let above = Isometry3::translation(0.0, 0.0, 0.5);
    assert!(
        inverse(&Arm::UR5, &above)
            .iter()
            .all(|s| (Arm::UR5.forward(s).translation.vector - above.translation.vector).norm() < 1e-9)
    );
}

#[test]
fn the_chosen_solution_is_the_nearest_within_the_limits() {
    let arm = Arm::UR5;
    let target = q([0.3, -1.2, 1.5, -1.9, -1.57, 0.4]);
    let solutions = inverse(&arm, &arm.forward(&target));
    let wide = (Joints::repeat(-2.0 * PI), Joints::repeat(2.0 * PI));
    let near = closest_within_limits(&solutions, &(target + Joints::repeat(0.01)), &wide.0, &wide.1).unwrap();
    assert!((near - target).amax() < 1e-6, "{near}");
    // From q1 = −5.7 rad, the same solution is taken a turn down rather than unwinding the
    // shoulder by a whole turn.
    let mut current = target;
    current[0] += 0.3 - 2.0 * PI;
    let turned = closest_within_limits(&solutions, &current, &wide.0, &wide.1).unwrap();
    assert!((turned[0] - (target[0] - 2.0 * PI)).abs() < 1e-9, "{turned}");
    // An elbow limit of ±1 rad leaves only the solutions with a small elbow angle.
    let mut max = wide.1;
    let mut min = wide.0;
    max[2] = 1.0;
    min[2] = -1.0;
    let limited = closest_within_limits(&solutions, &target, &min, &max).unwrap();
    assert!(limited[2].abs() <= 1.0, "{limited}");
    // Limits nothing fits give no answer.
    max[4] = -3.0;
    min[4] = -3.1;
    assert!(closest_within_limits(&solutions, &target, &min, &max).is_none());
}

#[test]
fn the_urdf_chain_equals_dh_forward_kinematics() {
    let mut rng = SmallRng::seed_from_u64(11);
    for (file, arm) in [("ur5.urdf", Arm::UR5), ("ur5e.urdf", Arm::UR5E)] {
        let urdf = UrdfArm::load(&config(file)).unwrap();
        for _ in 0..10_000 {
            let q = random_q(&mut rng);
            let (a, b) = (urdf.forward(&q), arm.forward(&q));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-8, "{file} at {q}");
            assert!(a.rotation.angle_to(&b.rotation) < 1e-8, "{file} at {q}");
        }
        for v in [[0.0; 6], [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0], [0.3, -1.2, 1.5, -1.9, -1.57, 0.4]] {
            let (a, b) = (urdf.forward(&q(v)), arm.forward(&q(v)));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-8);
        }
        // Primitive collision shapes on every moving link and on the gripper.
        for frame in 1..=6 {
            assert!(urdf.shapes.iter().any(|s| s.frame == frame), "{file}: frame {frame} has no shape");
        }
        assert!(urdf.shapes.iter().any(|s| s.link == "gripper" && matches!(s.shape, Shape::Box { .. })));
        assert!(urdf.shapes.iter().any(|s| matches!(s.shape, Shape::Capsule { .. })));
    }
}

#[test]
fn the_shapes_sit_on_the_arm() {
    // At q = 0 the arm lies along −x: the upper-arm capsule's centre is half-way to the elbow,
    // the gripper box just past the flange.
    let urdf = UrdfArm::load(&config("ur5.urdf")).unwrap();
    let frames = urdf.frames(&Joints::zeros());
    let centre = |link: &str| {
        let s = urdf.shapes.iter().find(|s| s.link == link).unwrap();
        (frames[s.frame] * s.origin).translation.vector
    };
    let upper = centre("upper_arm_link");
    assert!((upper.x + 0.2125).abs() < 0.01 && (upper.z - 0.089159).abs() < 1e-6, "{upper}");
    let flange = Arm::UR5.forward(&Joints::zeros());
    let gripper = centre("gripper");
    assert!((gripper - (flange * nalgebra::Point3::new(0.0, 0.0, 0.055)).coords).norm() < 1e-9, "{gripper}");
}

#[test]
fn bad_urdf_files_are_refused_with_the_file_and_the_link() {
    let path = Path::new("bad.urdf");
    let text = std::fs::read_to_string(config("ur5.urdf")).unwrap();
    let no_base = text.replace("name=\"base\"", "name=\"root\"");
    let e = UrdfArm::parse(&no_base, path).unwrap_err().to_string();
    assert!(e.contains("bad.urdf") && e.contains("`base`"), "{e}");
    let mesh = text.replace("<sphere radius=\"0.092\"/>", "<mesh filename=\"shoulder.stl\"/>");
    let e = UrdfArm::parse(&mesh, path).unwrap_err().to_string();
    assert!(e.contains("shoulder_link") && e.contains("mesh"), "{e}");
    let fixed = text.replacen("name=\"elbow_joint\" type=\"revolute\"", "name=\"elbow_joint\" type=\"fixed\"", 1);
    let e = UrdfArm::parse(&fixed, path).unwrap_err().to_string();
    assert!(e.contains("5 moving joints"), "{e}");
    let e = UrdfArm::parse("<robot", path).unwrap_err().to_string();
    assert!(e.contains("bad.urdf"), "{e}");
    // Many crossing joints (every link a child of every earlier one) and a cycle are refused
    // at once, not searched path by path.
    let mut tangle = String::from("<robot name=\"t\"><link name=\"base\"/>");
    for i in 0..40 {
        tangle += &format!("<link name=\"l{i}\"/>");
        for p in (0..i).map(|p| format!("l{p}")).chain(["base".to_string()]) {
            tangle +=
                &format!("<joint name=\"{p}-{i}\" type=\"fixed\"><parent link=\"{p}\"/><child link=\"l{i}\"/></joint>");
        }
    }
    tangle += "<joint name=\"back\" type=\"fixed\"><parent link=\"l39\"/><child link=\"base\"/></joint></robot>";
    assert!(UrdfArm::parse(&tangle, path).is_err());
    let e = UrdfArm::load(Path::new("/nonexistent/ur5.urdf")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/ur5.urdf"), "{e}");
}

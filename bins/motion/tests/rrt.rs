//! RRT-Connect finds free, reproducible joint paths around obstacles, and says when it cannot.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use copycell_config::JointLimits;
use copycell_kinematics::{Arm, Joints, UrdfArm};
use copycell_motion::collision::{CollisionModel, Obstacle};
use copycell_motion::limits::Limits;
use copycell_motion::rrt::{RrtError, RrtSettings, edge_free, plan};
use nalgebra::{Isometry3, Vector3};

fn limits() -> Limits {
    Limits::new(&JointLimits::default(), 1.0)
}

/// A wall in the (q0, q1) plane between the start and the goal, with a gap only at q1 > 1.
fn wall(q: &Joints) -> bool {
    !(q[0] > -0.2 && q[0] < 0.2 && q[1] < 1.0)
}

fn length(path: &[Joints]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

#[test]
fn open_space_is_one_straight_edge() {
    let (a, b) = (Joints::zeros(), Joints::repeat(0.5));
    let path = plan(&a, &b, &limits(), &RrtSettings::default(), 1, &mut |_| true).unwrap();
    assert_eq!(path, vec![a, b]);
}

#[test]
fn a_wall_is_walked_around_on_free_edges_and_the_same_seed_gives_the_same_path() {
    let start = Joints::from([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let goal = Joints::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let settings = RrtSettings::default();
    let path = plan(&start, &goal, &limits(), &settings, 7, &mut wall).unwrap();
    assert_eq!(path.first(), Some(&start));
    assert_eq!(path.last(), Some(&goal));
    for w in path.windows(2) {
        assert!(edge_free(&w[0], &w[1], settings.resolution, &mut wall), "{} → {}", w[0], w[1]);
    }
    assert!(path.iter().any(|q| q[1] >= 1.0), "through the gap");
    assert_eq!(plan(&start, &goal, &limits(), &settings, 7, &mut wall).unwrap(), path);
    // Shortcutting makes it shorter than the raw tree path.
    let raw = plan(&start, &goal, &limits(), &RrtSettings { shortcut_rounds: 0, ..settings }, 7, &mut wall).unwrap();
    assert!(length(&path) <= length(&raw), "{} vs {}", length(&path), length(&raw));
}

#[test]
fn blocked_ends_and_enclosed_goals_are_reported() {
    let (a, b) = (Joints::zeros(), Joints::repeat(0.5));
    let settings = RrtSettings { max_iterations: 300, ..RrtSettings::default() };
    assert_eq!(plan(&a, &b, &limits(), &settings, 1, &mut |q| q != &b), Err(RrtError::GoalBlocked));
    assert_eq!(plan(&a, &b, &limits(), &settings, 1, &mut |q| q != &a), Err(RrtError::StartBlocked));
    // The goal sits in a pocket: free within 0.05 rad of it, blocked around that.
    let mut pocket = |q: &Joints| (q - b).norm() < 0.05 || (q - b).norm() > 0.3;
    assert_eq!(plan(&a, &b, &limits(), &settings, 1, &mut pocket), Err(RrtError::NoPath(300)));
    // Beyond the joint limits is refused too.
    assert_eq!(plan(&a, &Joints::repeat(7.0), &limits(), &settings, 1, &mut |_| true), Err(RrtError::GoalBlocked));
}

#[test]
fn the_arm_goes_around_a_post_between_two_poses() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ur5.urdf");
    let model = CollisionModel::new(UrdfArm::load(&path).unwrap());
    let start = Joints::from([-0.6, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]);
    let goal = Joints::from([0.6, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]);
    // A post 40 cm tall standing where the gripper would sweep through.
    let mid = Arm::UR5.forward(&Joints::from([0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]));
    let at = mid.translation.vector;
    let obstacles = [
        Obstacle::table(0.0),
        Obstacle::cuboid("post", Isometry3::translation(at.x, at.y, 0.2), Vector3::new(0.03, 0.03, 0.2)),
    ];
    let mut free = |q: &Joints| model.check(q, &obstacles, None).is_ok();
    assert!(!edge_free(&start, &goal, 0.02, &mut free), "the straight sweep hits the post");
    let settings = RrtSettings::default();
    let found = plan(&start, &goal, &limits(), &settings, 3, &mut free).unwrap();
    for w in found.windows(2) {
        assert!(edge_free(&w[0], &w[1], settings.resolution, &mut free));
    }
}

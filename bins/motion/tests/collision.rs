//! The arm's shapes against themselves, the table, an obstacle and a held primitive.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use copycell_kinematics::{Arm, Joints, UrdfArm};
use copycell_motion::collision::{Collision, CollisionModel, Held, Obstacle};
use nalgebra::{Isometry3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn model() -> CollisionModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ur5.urdf");
    CollisionModel::new(UrdfArm::load(&path).unwrap())
}

/// Upper arm up, forearm forward, the gripper pointing down over +x… a usual working pose.
fn over_the_table() -> Joints {
    Joints::from([0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0])
}

#[test]
fn a_working_pose_is_free_and_lying_on_the_table_is_not() {
    let m = model();
    let table = [Obstacle::table(0.0)];
    assert_eq!(m.check(&over_the_table(), &table, None), Ok(()));
    // At q = 0 the arm lies flat at shoulder height, its upper arm down on the table.
    match m.check(&Joints::zeros(), &table, None) {
        Err(Collision::Obstacle { obstacle, .. }) => assert_eq!(obstacle, "table"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_box_where_the_gripper_is_is_hit_and_a_box_away_from_it_is_not() {
    let m = model();
    let q = over_the_table();
    let flange = Arm::UR5.forward(&q);
    let at_gripper = flange * Isometry3::translation(0.0, 0.0, 0.05);
    let hit = [Obstacle::cuboid("fixture", at_gripper, Vector3::repeat(0.02))];
    assert_eq!(
        m.check(&q, &hit, None),
        Err(Collision::Obstacle { link: "gripper".into(), obstacle: "fixture".into() })
    );
    let away = [Obstacle::cuboid("fixture", at_gripper * Isometry3::translation(0.3, 0.3, 0.0), Vector3::repeat(0.02))];
    assert_eq!(m.check(&q, &away, None), Ok(()));
}

#[test]
fn a_held_primitive_is_tested_and_may_rest_on_its_support() {
    let m = model();
    let q = over_the_table();
    let flange = Arm::UR5.forward(&q);
    // A 40 mm cube held 0.13 m below the flange (the gripper body is 0.11 m long).
    let held = Held { name: "cube".into(), grasp: Isometry3::translation(0.0, 0.0, 0.13), half: Vector3::repeat(0.02) };
    let cube = flange * held.grasp;
    assert_eq!(m.check(&q, &[], Some(&held)), Ok(()));
    // A support right under it, touching: still free (it is being placed there).
    let bottom = cube * nalgebra::Point3::new(0.0, 0.0, 0.02);
    let support = Obstacle::cuboid(
        "support",
        Isometry3::translation(bottom.x, bottom.y, bottom.z - 0.05),
        Vector3::new(0.05, 0.05, 0.05),
    );
    // The flange points down, so the cube's +z face (in the flange frame) is its bottom.
    assert!((flange.rotation * Vector3::z()).z < -0.99);
    assert_eq!(m.check(&q, std::slice::from_ref(&support), Some(&held)), Ok(()));
    // Pushed 5 mm into it, it touches.
    let pushed = Obstacle::cuboid(
        "support",
        support.pose * Isometry3::translation(0.0, 0.0, 0.005),
        Vector3::new(0.05, 0.05, 0.05),
    );
    assert_eq!(
        m.check(&q, &[pushed], Some(&held)),
        Err(Collision::Held { held: "cube".into(), other: "support".into() })
    );
}

#[test]
fn self_contact_is_found_between_links_that_can_meet() {
    let m = model();
    let pairs = m.tested_pairs();
    // The gripper can reach back to the base and the upper arm; those pairs are tested.
    assert!(pairs.contains(&("base", "gripper")), "{pairs:?}");
    assert!(pairs.contains(&("upper_arm_link", "gripper")), "{pairs:?}");
    // And somewhere in joint space the arm meets itself.
    let mut rng = SmallRng::seed_from_u64(1);
    let found = (0..2000).any(|_| {
        let q = Joints::from_fn(|_, _| rng.random_range(-PI..PI));
        matches!(m.check(&q, &[], None), Err(Collision::SelfContact { .. }))
    });
    assert!(found);
}

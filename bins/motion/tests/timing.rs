//! Timed joint paths keep every joint within its velocity and acceleration limits, at the
//! knots and in the cubic Hermite motion the robot side interpolates between them.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_config::JointLimits;
use copycell_kinematics::Joints;
use copycell_model::{JointPath, MAX_KNOT_GAP_S};
use copycell_motion::limits::Limits;
use copycell_motion::timing::time_path;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn limits(scale: f64) -> Limits {
    Limits::new(&JointLimits::default(), scale)
}

/// The largest |acceleration| of joint `j` in the Hermite piece between two knots (it is
/// linear in between, so at an end).
fn hermite_acceleration(path: &JointPath, i: usize, j: usize) -> f64 {
    let (k0, k1) = (&path.knots()[i], &path.knots()[i + 1]);
    let h = k1.t - k0.t;
    let dp = k1.q[j] - k0.q[j];
    let start = (6.0 * dp - h * (4.0 * k0.qd[j] + 2.0 * k1.qd[j])) / (h * h);
    let end = (-6.0 * dp + h * (2.0 * k0.qd[j] + 4.0 * k1.qd[j])) / (h * h);
    start.abs().max(end.abs())
}

fn check(path: &JointPath, waypoints: &[Joints], l: &Limits) {
    let knots = path.knots();
    assert_eq!(knots[0].q, waypoints[0]);
    assert_eq!(knots.last().unwrap().q, *waypoints.last().unwrap(), "the path ends at the last waypoint");
    assert_eq!(knots.last().unwrap().qd, Joints::zeros(), "and at rest");
    for (i, k) in knots.iter().enumerate() {
        for j in 0..6 {
            assert!(k.qd[j].abs() <= l.velocity[j] * (1.0 + 1e-9), "knot {i} joint {j}: {} rad/s", k.qd[j]);
        }
        if i + 1 < knots.len() {
            assert!(knots[i + 1].t - k.t <= MAX_KNOT_GAP_S + 1e-12);
            for j in 0..6 {
                let a = hermite_acceleration(path, i, j);
                assert!(a <= l.acceleration[j] * (1.0 + 1e-6) + 1e-9, "piece {i} joint {j}: {a} rad/s²");
            }
        }
    }
    // Every waypoint is passed through, at rest.
    for w in waypoints {
        assert!(knots.iter().any(|k| (k.q - w).amax() < 1e-12 && k.qd == Joints::zeros()), "{w}");
    }
}

#[test]
fn random_paths_keep_every_limit_at_every_knot_and_between() {
    let mut rng = SmallRng::seed_from_u64(5);
    for scale in [1.0, 0.5, 0.1] {
        let l = limits(scale);
        for _ in 0..200 {
            let n = rng.random_range(1..6);
            let mut waypoints = vec![Joints::from_fn(|_, _| rng.random_range(-3.0..3.0))];
            for _ in 0..n {
                let last = *waypoints.last().unwrap();
                // Long moves, short ones (triangular profiles) and a joint that does not move.
                let step = if rng.random_bool(0.3) { 1e-3 } else { 1.5 };
                let mut next = last + Joints::from_fn(|_, _| rng.random_range(-step..step));
                let still = rng.random_range(0..6);
                next[still] = last[still];
                waypoints.push(next);
            }
            let path = time_path(&waypoints, &l).unwrap();
            check(&path, &waypoints, &l);
        }
    }
}

#[test]
fn a_slower_speed_scale_takes_proportionally_longer() {
    let waypoints = [Joints::zeros(), Joints::from([1.0, -0.5, 0.3, 0.0, 0.2, -1.0])];
    let full = time_path(&waypoints, &limits(1.0)).unwrap().duration();
    let half = time_path(&waypoints, &limits(0.5)).unwrap().duration();
    assert!((half / full - 2.0).abs() < 1e-9, "{full} s at full speed, {half} s at half");
}

#[test]
fn the_slowest_joint_sets_the_pace_and_reaches_its_limit() {
    // Joint 0 moves 2 rad at 1 rad/s and 2 rad/s²: 0.5 s up, 1.5 s cruising, 0.5 s down.
    let waypoints = [Joints::zeros(), Joints::from([2.0, 0.1, 0.0, 0.0, 0.0, 0.0])];
    let path = time_path(&waypoints, &limits(1.0)).unwrap();
    assert!((path.duration() - 2.5).abs() < 1e-9, "{}", path.duration());
    let peak = path.knots().iter().map(|k| k.qd[0]).fold(0.0, f64::max);
    assert!((peak - 1.0).abs() < 1e-9, "{peak}");
}

#[test]
fn repeated_waypoints_and_a_single_one_are_fine() {
    let q = Joints::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let hold = time_path(&[q], &limits(1.0)).unwrap();
    assert_eq!(hold.knots().len(), 1);
    let path = time_path(&[q, q, q + Joints::repeat(0.1), q + Joints::repeat(0.1)], &limits(1.0)).unwrap();
    check(&path, &[q, q + Joints::repeat(0.1)], &limits(1.0));
}

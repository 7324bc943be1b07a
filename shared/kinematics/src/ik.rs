//! Closed-form inverse kinematics of the UR family (after Hawkins, "Analytic Inverse
//! Kinematics for the Universal Robots UR-5/UR-10 Arms", 2013): up to eight solutions, two
//! shoulders × two wrists × two elbows.
//!
//! Every `acos` argument is guarded: slightly outside [−1, 1] by rounding it is clamped,
//! clearly outside it that branch has no solution. At the wrist singularity (sin q5 ≈ 0)
//! joints 4 and 6 turn about the same axis; q6 = 0 is chosen and q4 takes the whole turn.
//! Each candidate is checked by forward kinematics and dropped if it misses the pose, so a
//! solution returned is a solution.

use std::f64::consts::{FRAC_PI_2, TAU};

use arrayvec::ArrayVec;
use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::dh::{Arm, Frame};
use crate::joints::{Joints, wrap_angle};

/// Up to eight solutions.
pub type IkSolutions = ArrayVec<Joints, 8>;

/// How far outside [−1, 1] an `acos` argument may stray by rounding (beyond: no solution).
const ACOS_SLACK: f64 = 1e-9;
/// |sin q5| below this is the wrist singularity.
const WRIST_SINGULAR: f64 = 1e-9;
/// A candidate whose flange lands farther than this from the pose is dropped (m, rad).
const CHECK_POSITION: f64 = 1e-6;
const CHECK_ROTATION: f64 = 1e-6;
/// Solutions closer than this in every joint are one (rad).
const SAME: f64 = 1e-9;

fn guarded_acos(x: f64) -> Option<f64> {
    if x.is_nan() || x.abs() > 1.0 + ACOS_SLACK { None } else { Some(x.clamp(-1.0, 1.0).acos()) }
}

/// Every joint configuration that puts the flange at `pose` (base frame), each angle in
/// (−π, π], sorted lexicographically. Joint limits are not applied here.
pub fn inverse(arm: &Arm, pose: &Isometry3<f64>) -> IkSolutions {
    let target = Frame::of(pose);
    let r = &target.rotation;
    let p = target.translation;
    let z6 = r.column(2);
    let wrist = p - arm.d6 * z6;
    let mut out = IkSolutions::new();
    let reach = wrist.x.hypot(wrist.y);
    let Some(phi) = guarded_acos(arm.d4 / reach) else { return out };
    let psi = wrist.y.atan2(wrist.x);
    for q1 in [psi + phi + FRAC_PI_2, psi - phi + FRAC_PI_2] {
        let (s1, c1) = q1.sin_cos();
        let t01 = Frame::link_turned(s1, c1, arm.d1, 0.0, 0);
        let c5 = (p.x * s1 - p.y * c1 - arm.d4) / arm.d6;
        let Some(q5a) = guarded_acos(c5) else { continue };
        let c5 = c5.clamp(-1.0, 1.0);
        for (q5, s5) in [(q5a, (1.0 - c5 * c5).sqrt()), (-q5a, -(1.0 - c5 * c5).sqrt())] {
            let (q6, s6, c6) = if s5.abs() < WRIST_SINGULAR {
                (0.0, 0.0, 1.0)
            } else {
                let (y6, x6) = ((-r[(0, 1)] * s1 + r[(1, 1)] * c1) / s5, (r[(0, 0)] * s1 - r[(1, 0)] * c1) / s5);
                let n = y6.hypot(x6);
                (y6.atan2(x6), y6 / n, x6 / n)
            };
            // The planar chain of joints 2, 3, 4, seen from frame 1.
            let t46 = Frame::link_turned(s5, c5, arm.d5, 0.0, 4).then(&Frame::link_turned(s6, c6, arm.d6, 0.0, 5));
            let t14 = t01.inverse().then(&target).then(&t46.inverse());
            let (x, y) = (t14.translation.x, t14.translation.y);
            let c3 = (x * x + y * y - arm.a2 * arm.a2 - arm.a3 * arm.a3) / (2.0 * arm.a2 * arm.a3);
            let Some(q3a) = guarded_acos(c3) else { continue };
            let c3 = c3.clamp(-1.0, 1.0);
            let (cp, sp) = (t14.rotation[(0, 0)], t14.rotation[(1, 0)]);
            let turn = sp.atan2(cp);
            let toward = y.atan2(x);
            for (q3, s3) in [(q3a, (1.0 - c3 * c3).sqrt()), (-q3a, -(1.0 - c3 * c3).sqrt())] {
                let q2 = toward - (arm.a3 * s3).atan2(arm.a2 + arm.a3 * c3);
                let q4 = turn - q2 - q3;
                // The check by forward kinematics reuses the links of joints 1, 5 and 6; joints
                // 2 to 4 turn about parallel axes, so their links compose in closed form:
                // Rz(q2 + q3 + q4) · Rx(π/2), and the planar reach of the two arms.
                let (s2, c2) = q2.sin_cos();
                let (s23, c23) = (s2 * c3 + c2 * s3, c2 * c3 - s2 * s3);
                let planar = Frame {
                    rotation: Matrix3::new(cp, 0.0, sp, sp, 0.0, -cp, 0.0, 1.0, 0.0),
                    translation: Vector3::new(arm.a2 * c2 + arm.a3 * c23, arm.a2 * s2 + arm.a3 * s23, arm.d4),
                };
                let q = Joints::from_iterator([q1, q2, q3, q4, q5, q6].map(wrap_angle));
                if reaches(&t01.then(&planar).then(&t46), &target) && !out.iter().any(|s| (s - q).amax() < SAME) {
                    out.push(q);
                }
            }
        }
    }
    out.sort_by(|a, b| {
        a.iter().zip(b.iter()).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// Whether the flange frame `at`, from forward kinematics, lands on `target`.
fn reaches(at: &Frame, target: &Frame) -> bool {
    (at.translation - target.translation).norm() < CHECK_POSITION
        && (at.rotation - target.rotation).amax() < CHECK_ROTATION
}

/// The solution nearest `current` (least sum of squared joint moves) that lies within
/// `[min, max]` on every joint, each joint taken in whichever turn (±2π) is nearest
/// `current` inside its limits. `None` when no solution fits the limits.
pub fn closest_within_limits(solutions: &[Joints], current: &Joints, min: &Joints, max: &Joints) -> Option<Joints> {
    by_distance_within_limits(solutions, current, min, max).into_iter().next()
}

/// Every solution that fits `[min, max]` (each joint in the turn nearest `current`), nearest
/// `current` first; ties keep the solutions' order.
pub fn by_distance_within_limits(solutions: &[Joints], current: &Joints, min: &Joints, max: &Joints) -> Vec<Joints> {
    let mut fitting: Vec<(f64, Joints)> = solutions
        .iter()
        .filter_map(|s| {
            let mut q = *s;
            for j in 0..6 {
                q[j] = [-TAU, 0.0, TAU]
                    .iter()
                    .map(|k| s[j] + k)
                    .filter(|v| (min[j]..=max[j]).contains(v))
                    .min_by(|a, b| (a - current[j]).abs().total_cmp(&(b - current[j]).abs()))?;
            }
            Some(((q - current).norm_squared(), q))
        })
        .collect();
    fitting.sort_by(|a, b| a.0.total_cmp(&b.0));
    fitting.into_iter().map(|(_, q)| q).collect()
}

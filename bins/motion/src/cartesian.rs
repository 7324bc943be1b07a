//! Straight lines of the flange in Cartesian space: the vertical moves of every step
//! (descending to a pick or a place, lifting, retreating). The line is cut into short steps;
//! each is solved by closed-form IK, taking the solution nearest the previous configuration
//! within the joint limits, and the joints must move continuously: a jump (a branch switch
//! near a singularity) fails the move instead of being sent to the arm.

use copycell_kinematics::{Arm, Joints, closest_within_limits, inverse};
use nalgebra::Isometry3;

use crate::limits::Limits;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSettings {
    /// The longest step along the line (m) and of its rotation (rad).
    pub step_m: f64,
    pub step_rad: f64,
    /// The most any joint may move between two steps (rad).
    pub max_joint_step: f64,
}

impl Default for LineSettings {
    fn default() -> Self {
        LineSettings { step_m: 0.005, step_rad: 0.03, max_joint_step: 0.1 }
    }
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LineError {
    #[error("the line leaves the arm's reach (or its joint limits) {percent:.0} % of the way")]
    Unreachable { percent: f64 },
    #[error("joint {joint} would jump {jump:.3} rad {percent:.0} % of the way (a singularity)")]
    Discontinuous { percent: f64, joint: usize, jump: f64 },
    #[error("{reason}, {percent:.0} % of the way")]
    Blocked { percent: f64, reason: String },
}

/// The joint configurations that move the flange from where `start` puts it to `goal` in a
/// straight line (position linear, rotation by slerp), `start` first. `check` says why a
/// configuration is not free, if it is not.
pub fn line(
    arm: &Arm,
    start: &Joints,
    goal: &Isometry3<f64>,
    limits: &Limits,
    settings: &LineSettings,
    check: &mut dyn FnMut(&Joints) -> Result<(), String>,
) -> Result<Vec<Joints>, LineError> {
    let from = arm.forward(start);
    let distance = (goal.translation.vector - from.translation.vector).norm();
    let turn = from.rotation.angle_to(&goal.rotation);
    let steps = ((distance / settings.step_m).max(turn / settings.step_rad)).ceil().max(1.0) as usize;
    let mut path = vec![*start];
    for i in 1..=steps {
        let f = i as f64 / steps as f64;
        let percent = 100.0 * f;
        let pose = from.lerp_slerp(goal, f);
        let previous = path[path.len() - 1];
        let solutions = inverse(arm, &pose);
        let q = closest_within_limits(&solutions, &previous, &limits.position_min, &limits.position_max)
            .ok_or(LineError::Unreachable { percent })?;
        let (joint, jump) =
            (0..6).map(|j| (j, (q[j] - previous[j]).abs())).fold((0, 0.0), |m, c| if c.1 > m.1 { c } else { m });
        if jump > settings.max_joint_step {
            return Err(LineError::Discontinuous { percent, joint, jump });
        }
        check(&q).map_err(|reason| LineError::Blocked { percent, reason })?;
        path.push(q);
    }
    Ok(path)
}

//! The joint limits the cell never exceeds (`[robot.joint_limits]` of cell.toml), and the
//! operator's speed scale, as the vectors the path code works with.

use copycell_config::JointLimits;
use copycell_kinematics::Joints;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub position_min: Joints,
    pub position_max: Joints,
    /// Per joint (rad/s, rad/s²), already multiplied by the speed scale.
    pub velocity: Joints,
    pub acceleration: Joints,
}

impl Limits {
    /// The configured limits, slowed by `speed_scale` (0 < s ≤ 1): velocities scale by s,
    /// accelerations by s², so a path keeps its shape and takes 1/s as long.
    pub fn new(config: &JointLimits, speed_scale: f64) -> Limits {
        let s = speed_scale.clamp(f64::MIN_POSITIVE, 1.0);
        Limits {
            position_min: Joints::from(config.position_min_rad),
            position_max: Joints::from(config.position_max_rad),
            velocity: Joints::from(config.velocity_rad_s) * s,
            acceleration: Joints::from(config.acceleration_rad_s2) * (s * s),
        }
    }

    pub fn contains(&self, q: &Joints) -> bool {
        (0..6).all(|j| q[j] >= self.position_min[j] && q[j] <= self.position_max[j])
    }
}

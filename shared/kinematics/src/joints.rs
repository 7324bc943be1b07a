//! A configuration of the arm's six joints, in radians, and angle helpers.

use nalgebra::Vector6;

/// The six joint angles, shoulder pan first (rad).
pub type Joints = Vector6<f64>;

/// `a` wrapped into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // Kinematics produce angles within a turn or two of the interval: a subtraction is
    // enough, and cheaper than a remainder.
    if a > -PI && a <= PI {
        a
    } else if a > PI && a <= 3.0 * PI {
        a - TAU
    } else if a > -3.0 * PI && a <= -PI {
        a + TAU
    } else {
        let w = a.rem_euclid(TAU);
        if w > PI { w - TAU } else { w }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wraps_into_the_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.25) - 0.25).abs() < 1e-15);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }
}

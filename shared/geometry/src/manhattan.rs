//! The Manhattan world of the paper: a primitive stands upright with yaw 0° or 90°.
//!
//! An estimated orientation is snapped onto that set. A box is symmetric under half turns
//! about its own axes, and a box with two equal sides under quarter turns too, so an estimate
//! is compared with the orientations that describe the same physical box.

use nalgebra::{UnitQuaternion, Vector3};

/// Yaw 0° (`rotated == false`: the primitive's own x along world x) or 90° (own x along world y).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Orientation {
    pub rotated: bool,
}

impl Orientation {
    pub fn quaternion(self) -> UnitQuaternion<f64> {
        if self.rotated {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
        } else {
            UnitQuaternion::identity()
        }
    }
}

/// An estimate snapped onto the Manhattan set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Upright {
    pub orientation: Orientation,
    /// How far the estimate's vertical axis leans from world z (rad): its roll and pitch.
    pub tilt_rad: f64,
    /// How far its yaw was from the snapped one (rad).
    pub yaw_error_rad: f64,
}

const SAME_SIDE: f64 = 1e-6;

/// Snaps `rotation` of a box of `size` (own x, y, z) onto the Manhattan set.
///
/// The local axis closest to world z must be one as long as the box's own z (otherwise the
/// box lies on its side, and the tilt is reported as at least 45°). Yaw is read from the local
/// axis as long as own x, and snapped modulo the box's symmetry.
pub fn snap(rotation: &UnitQuaternion<f64>, size: &Vector3<f64>) -> Upright {
    let m = rotation.to_rotation_matrix();
    let axis = |k: usize| m.matrix().column(k).into_owned();
    let vertical = (0..3).max_by(|&a, &b| axis(a).z.abs().total_cmp(&axis(b).z.abs())).unwrap_or(2);
    let lean = axis(vertical).z.abs().clamp(0.0, 1.0).acos();
    let lying_on_side = (size[vertical] - size.z).abs() > SAME_SIDE;
    let tilt_rad = if lying_on_side { lean.max(std::f64::consts::FRAC_PI_4) } else { lean };
    // The horizontal local axis that plays the role of own x.
    let horizontal: Vec<usize> = (0..3).filter(|&k| k != vertical).collect();
    let own_x = horizontal.iter().copied().find(|&k| (size[k] - size.x).abs() <= SAME_SIDE).unwrap_or(horizontal[0]);
    let a: Vector3<f64> = axis(own_x);
    let yaw = a.y.atan2(a.x);
    let square = (size.x - size.y).abs() <= SAME_SIDE;
    let period = if square { std::f64::consts::FRAC_PI_2 } else { std::f64::consts::PI };
    let folded = yaw.rem_euclid(period);
    let quarter = std::f64::consts::FRAC_PI_2;
    let (rotated, yaw_error_rad) = if square {
        (false, folded.min(period - folded))
    } else {
        // Distance to 0 (or π), and to π/2.
        let to_zero = folded.min(period - folded);
        let to_quarter = (folded - quarter).abs();
        if to_quarter < to_zero { (true, to_quarter) } else { (false, to_zero) }
    };
    Upright { orientation: Orientation { rotated }, tilt_rad, yaw_error_rad }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn yaw(a: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
    }

    #[test]
    fn yaw_snaps_to_zero_or_a_quarter_turn() {
        let brick = Vector3::new(0.08, 0.04, 0.03);
        for (angle, rotated) in [(0.02, false), (PI - 0.02, false), (FRAC_PI_2 + 0.03, true), (-FRAC_PI_2, true)] {
            let u = snap(&yaw(angle), &brick);
            assert_eq!(u.orientation.rotated, rotated, "yaw {angle}");
            assert!(u.tilt_rad < 1e-9);
            assert!(u.yaw_error_rad < 0.031);
        }
        // A square footprint is never rotated.
        let cube = Vector3::new(0.04, 0.04, 0.04);
        assert!(!snap(&yaw(FRAC_PI_2 + 0.01), &cube).orientation.rotated);
    }

    #[test]
    fn tilt_is_measured_and_a_box_on_its_side_is_tilted() {
        let brick = Vector3::new(0.08, 0.04, 0.03);
        let rolled = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.25) * yaw(0.0);
        assert!((snap(&rolled, &brick).tilt_rad - 0.25).abs() < 1e-9);
        let on_side = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
        assert!(snap(&on_side, &brick).tilt_rad >= std::f64::consts::FRAC_PI_4);
        // Upside down is the same box.
        let flipped = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        assert!(snap(&flipped, &brick).tilt_rad < 1e-9);
        // A cube on any face is upright.
        let cube = Vector3::new(0.04, 0.04, 0.04);
        assert!(snap(&on_side, &cube).tilt_rad < 1e-9);
    }
}

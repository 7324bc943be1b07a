//! The one definition of how the gripper holds a primitive, used by the planner (to keep the
//! fingers clear of what is already built) and by motion (to pick and place).
//!
//! A primitive is grasped from the top. The fingers close across its shorter horizontal side,
//! pressing on its two long faces (the paper grasps along the longest side; this is the same
//! thing said from the fingers' point of view). A box with a square footprint is closed across
//! its own y.

use nalgebra::Vector3;
use serde::Deserialize;

use crate::world_box::{Axis, WorldBox};

/// A parallel gripper's fingers (`[gripper]` in `cell.toml`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gripper {
    /// Widest opening between the fingers (m).
    pub stroke_m: f64,
    /// Each finger's extent along the primitive's long side (m).
    pub finger_width_m: f64,
    /// Each finger's thickness along the closing direction (m).
    pub finger_thickness_m: f64,
    /// How far the fingertips reach below the primitive's top face (m); at most half its height.
    pub finger_depth_m: f64,
    /// The fingers' vertical length above the fingertips (m).
    pub finger_length_m: f64,
    /// How far each finger opens beyond the primitive's faces before closing and after release (m).
    pub clearance_m: f64,
    /// The gripper's body (palm) above the fingers: its size along the closing direction, across
    /// it, and its height (m). It starts `finger_length_m` above the fingertips. The URDF's
    /// `gripper` box is the same body.
    pub palm_m: [f64; 3],
}

impl Default for Gripper {
    /// A Robotiq 2F-85-like gripper.
    fn default() -> Self {
        Gripper {
            stroke_m: 0.085,
            finger_width_m: 0.022,
            finger_thickness_m: 0.008,
            finger_depth_m: 0.015,
            finger_length_m: 0.04,
            clearance_m: 0.008,
            palm_m: [0.075, 0.085, 0.11],
        }
    }
}

impl Gripper {
    /// Checks every value; the error names the key (under `[gripper]`) and the reason.
    pub fn check(&self) -> Result<(), (String, String)> {
        for (key, v) in [
            ("stroke_m", self.stroke_m),
            ("finger_width_m", self.finger_width_m),
            ("finger_thickness_m", self.finger_thickness_m),
            ("finger_depth_m", self.finger_depth_m),
            ("finger_length_m", self.finger_length_m),
            ("palm_m[0]", self.palm_m[0]),
            ("palm_m[1]", self.palm_m[1]),
            ("palm_m[2]", self.palm_m[2]),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key.to_string(), format!("{v} must be a positive length")));
            }
        }
        if !(self.clearance_m.is_finite() && self.clearance_m >= 0.0) {
            return Err(("clearance_m".into(), format!("{} must be zero or a positive length", self.clearance_m)));
        }
        if 2.0 * self.clearance_m >= self.stroke_m {
            return Err(("clearance_m".into(), format!("twice {} leaves no stroke", self.clearance_m)));
        }
        Ok(())
    }
}

/// Why a primitive cannot be grasped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "its shorter side is {:.1} mm wide; with the clearance the fingers must open {:.1} mm, beyond the gripper's {:.1} mm stroke",
    .width_m * 1e3, .opening_m * 1e3, .stroke_m * 1e3
)]
pub struct GraspError {
    pub width_m: f64,
    pub opening_m: f64,
    pub stroke_m: f64,
}

/// How the gripper holds one placed primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    /// The world axis the fingers close along.
    pub closing: Axis,
    /// The primitive's width between the fingers (m).
    pub width_m: f64,
    /// The fingers' opening before closing and after release (m).
    pub opening_m: f64,
    /// The fingertips' height below the primitive's top face (m).
    pub depth_m: f64,
}

impl Grasp {
    /// The grasp of a primitive of `size` (own x, y, z), own x along world y when `rotated`.
    pub fn of(gripper: &Gripper, size: &Vector3<f64>, rotated: bool) -> Result<Grasp, GraspError> {
        // Close across the shorter own side; a square footprint closes across own y.
        let across_own_x = size.x < size.y;
        let width_m = if across_own_x { size.x } else { size.y };
        let closing = match (across_own_x, rotated) {
            (true, false) | (false, true) => Axis::X,
            (false, false) | (true, true) => Axis::Y,
        };
        let opening_m = width_m + 2.0 * gripper.clearance_m;
        if opening_m > gripper.stroke_m {
            return Err(GraspError { width_m, opening_m, stroke_m: gripper.stroke_m });
        }
        Ok(Grasp { closing, width_m, opening_m, depth_m: gripper.finger_depth_m.min(size.z / 2.0) })
    }

    /// The volumes the open hand occupies around `held` (the primitive at its pose): the two
    /// fingers beside its long faces, from the fingertips up, and the palm above them.
    pub fn hand_boxes(&self, gripper: &Gripper, held: &WorldBox) -> [WorldBox; 3] {
        let k = self.closing.index();
        let along = self.closing.other().index();
        let offset = self.opening_m / 2.0 + gripper.finger_thickness_m / 2.0;
        let mut half = Vector3::zeros();
        half[k] = gripper.finger_thickness_m / 2.0;
        half[along] = gripper.finger_width_m / 2.0;
        half.z = gripper.finger_length_m / 2.0;
        let tip = held.top() - self.depth_m;
        let finger = |sign: f64| {
            let mut c = held.center;
            c[k] += sign * offset;
            c.z = tip + half.z;
            WorldBox::new(c, half)
        };
        let mut palm_half = Vector3::zeros();
        palm_half[k] = gripper.palm_m[0] / 2.0;
        palm_half[along] = gripper.palm_m[1] / 2.0;
        palm_half.z = gripper.palm_m[2] / 2.0;
        let mut palm = held.center;
        palm.z = tip + gripper.finger_length_m + palm_half.z;
        [finger(-1.0), finger(1.0), WorldBox::new(palm, palm_half)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingers_close_across_the_shorter_side() {
        let g = Gripper::default();
        let brick = Vector3::new(0.08, 0.04, 0.03);
        let grasp = Grasp::of(&g, &brick, false).unwrap();
        assert_eq!(grasp.closing, Axis::Y);
        assert_eq!(grasp.width_m, 0.04);
        assert_eq!(Grasp::of(&g, &brick, true).unwrap().closing, Axis::X);
        assert!((grasp.depth_m - 0.015).abs() < 1e-12);
        let held = WorldBox::primitive(&brick, false, Vector3::new(0.0, 0.0, 0.015));
        let [a, b, palm] = grasp.hand_boxes(&g, &held);
        assert!(a.max(1) < held.min(1) && b.min(1) > held.max(1));
        assert!((a.bottom() - (0.03 - 0.015)).abs() < 1e-12);
        assert!(!a.intersects(&held, 1e-9));
        // The palm sits a finger's length above the fingertips, wider than the brick.
        assert!((palm.bottom() - (0.015 + 0.04)).abs() < 1e-12);
        assert!(palm.min(1) < held.min(1) && !palm.intersects(&held, 1e-9));
    }

    #[test]
    fn a_primitive_wider_than_the_stroke_is_refused_with_its_sizes() {
        let g = Gripper::default();
        let plate = Vector3::new(0.16, 0.09, 0.01);
        let e = Grasp::of(&g, &plate, false).unwrap_err();
        assert!(e.to_string().contains("90.0 mm wide"), "{e}");
        assert!(g.check().is_ok());
        assert!(Gripper { clearance_m: 0.05, ..g }.check().is_err());
    }
}

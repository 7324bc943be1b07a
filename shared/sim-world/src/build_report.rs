//! The built structure against the plan: for each step, where its primitive ended up in the
//! simulated world, how often it was picked, and how far it is from its planned place pose
//! (shifted into the build area, as motion places it). The cell's build summary prints this,
//! and the whole-cell tests hold every build to it.

use std::fmt;

use copycell_model::{Name, Plan, Pose};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::world::{Where, World};

/// One step of the plan, as built.
#[derive(Clone, Debug, PartialEq)]
pub struct BuiltStep {
    pub object: Name,
    /// Where the world has it (`None`: the world does not know it).
    pub at: Option<Where>,
    pub picks: u32,
    /// Its pose in the world, if the world knows it.
    pub pose: Option<Isometry3<f64>>,
    /// From its planned place (m).
    pub error_m: Option<f64>,
    /// From its planned orientation, over the box's symmetries (rad).
    pub angle_rad: Option<f64>,
}

/// Every step of a plan, as built.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildReport {
    pub steps: Vec<BuiltStep>,
    /// From the plan's frame to the world (`[build_area]`'s offset).
    pub offset: Vector3<f64>,
    /// The world was laid out for this plan's build.
    pub same_build: bool,
}

impl BuildReport {
    pub fn compare(plan: &Plan, world: &World, offset: Vector3<f64>) -> BuildReport {
        let steps = plan
            .steps
            .iter()
            .map(|step| {
                let prim = world.get(&step.object);
                let want = Translation3::from(offset) * step.place.isometry();
                let pose = prim.map(|p| p.pose);
                BuiltStep {
                    object: step.object,
                    at: prim.map(|p| p.at),
                    picks: prim.map_or(0, |p| p.picks),
                    pose,
                    error_m: pose.map(|p| (p.translation.vector - want.translation.vector).norm()),
                    angle_rad: pose.map(|p| symmetric_angle(&p.rotation, &want.rotation)),
                }
            })
            .collect();
        BuildReport { steps, offset, same_build: world.build == Some(plan.id()) }
    }

    /// The largest distance of a primitive from its planned place (m); `None` if some
    /// primitive is unknown to the world.
    pub fn max_error_m(&self) -> Option<f64> {
        self.steps.iter().try_fold(0.0f64, |m, s| s.error_m.map(|e| m.max(e)))
    }

    pub fn mean_error_m(&self) -> Option<f64> {
        let sum = self.steps.iter().try_fold(0.0, |m, s| s.error_m.map(|e| m + e))?;
        Some(sum / self.steps.len().max(1) as f64)
    }

    pub fn max_angle_rad(&self) -> Option<f64> {
        self.steps.iter().try_fold(0.0f64, |m, s| s.angle_rad.map(|e| m.max(e)))
    }

    /// What keeps this from being the plan built exactly once: primitives not placed,
    /// picked other than once, or a world laid out for another build. Empty when none.
    pub fn faults(&self) -> Vec<String> {
        let mut faults = Vec::new();
        if !self.same_build {
            faults.push("the simulated world was laid out for another build".to_string());
        }
        for s in &self.steps {
            match s.at {
                Some(Where::Placed) => {}
                Some(other) => faults.push(format!("`{}` is {}, not placed", s.object, other.name())),
                None => faults.push(format!("`{}` is not in the simulated world", s.object)),
            }
            if s.at.is_some() && s.picks != 1 {
                faults.push(format!("`{}` was picked {} times", s.object, s.picks));
            }
        }
        faults
    }

    /// The plan with each place pose replaced by the built one (in the plan's frame), to run
    /// the planner's checks on what was built; `None` if the world misses a primitive.
    pub fn built_plan(&self, plan: &Plan) -> Option<Plan> {
        let mut built = plan.clone();
        for (step, b) in built.steps.iter_mut().zip(&self.steps) {
            step.place = Pose(Translation3::from(-self.offset) * b.pose?);
        }
        Some(built)
    }
}

impl fmt::Display for BuildReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.max_error_m(), self.mean_error_m(), self.max_angle_rad()) {
            (Some(max), Some(mean), Some(angle)) => write!(
                f,
                "final error against the plan: max {:.3} mm, mean {:.3} mm, max {:.3}° of orientation",
                max * 1e3,
                mean * 1e3,
                angle.to_degrees()
            )?,
            _ => write!(f, "final error against the plan: unknown, the simulated world misses primitives")?,
        }
        for fault in self.faults() {
            write!(f, "; {fault}")?;
        }
        Ok(())
    }
}

/// The angle between two orientations of a box, whichever of its half-turn symmetries
/// about its own axes makes it least.
fn symmetric_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let flips = [
        UnitQuaternion::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
    ];
    flips.iter().map(|flip| a.angle_to(&(b * flip))).fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;

    #[test]
    fn a_half_turn_of_a_box_is_no_error_and_a_quarter_turn_is() {
        let a = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
        let half = a * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!(symmetric_angle(&a, &half) < 1e-9);
        let quarter = a * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        assert!((symmetric_angle(&a, &quarter) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }
}

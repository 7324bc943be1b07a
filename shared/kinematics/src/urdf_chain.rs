//! The arm as its URDF describes it (`config/ur5.urdf`), loaded with urdf-rs: the serial
//! chain from `base` to `tool0`, and the primitive collision shapes (spheres, capsules,
//! boxes, cylinders) of every link on it and of the fixed links below `tool0` (the gripper).
//!
//! Forward kinematics here follows the file alone, joint origins and axes, so a test can
//! hold it against the DH model: the two must agree to rounding.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::joints::Joints;

/// Where the chain starts (DH frame 0, the world frame) and the flange it ends at.
pub const BASE: &str = "base";
pub const FLANGE: &str = "tool0";

#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    #[error("{path}: cannot read it: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}: link `{link}`: {reason}")]
    Chain { path: PathBuf, link: String, reason: String },
    #[error("{path}: the chain from `{BASE}` to `{FLANGE}` has {found} moving joints, not 6")]
    JointCount { path: PathBuf, found: usize },
    #[error("{path}: link `{link}`: collision geometry {reason}")]
    Geometry { path: PathBuf, link: String, reason: String },
}

/// A primitive collision shape, in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Sphere {
        radius: f64,
    },
    /// Along its frame's z axis, `length` between the centres of its end caps.
    Capsule {
        radius: f64,
        length: f64,
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Box {
        half: Vector3<f64>,
    },
}

/// A collision shape attached to one frame of the chain.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkShape {
    pub link: String,
    /// The index of the frame it moves with: 0 is `base`, `i` the frame after joint `i`,
    /// 6 the last joint's (the flange and everything fixed to it).
    pub frame: usize,
    /// Its pose in that frame.
    pub origin: Isometry3<f64>,
    pub shape: Shape,
}

/// One step of the chain: a fixed transform, then (for a moving joint) a turn about `axis`.
#[derive(Clone, Debug)]
struct Step {
    origin: Isometry3<f64>,
    axis: Option<Unit<Vector3<f64>>>,
}

/// The arm of a URDF file.
#[derive(Clone, Debug)]
pub struct UrdfArm {
    steps: Vec<Step>,
    pub shapes: Vec<LinkShape>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

impl UrdfArm {
    pub fn load(path: &Path) -> Result<UrdfArm, UrdfError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| UrdfError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
        UrdfArm::parse(&text, path)
    }

    /// Parses URDF `text`; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<UrdfArm, UrdfError> {
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| UrdfError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
        let chain_err =
            |link: &str, reason: String| UrdfError::Chain { path: path.to_path_buf(), link: link.into(), reason };
        if !robot.links.iter().any(|l| l.name == BASE) {
            return Err(chain_err(BASE, "is missing".into()));
        }
        // Walk from base to tool0. Each link on the way is placed by the frame of the last
        // moving joint before it (0: base) and the fixed steps since.
        let mut steps = Vec::new();
        let mut placed: Vec<(String, usize, Isometry3<f64>)> = vec![(BASE.to_string(), 0, Isometry3::identity())];
        let mut at = BASE.to_string();
        let (mut frame, mut offset) = (0usize, Isometry3::identity());
        while at != FLANGE {
            if steps.len() > robot.joints.len() {
                return Err(chain_err(&at, "the joints form a cycle".into()));
            }
            let next = robot
                .joints
                .iter()
                .filter(|j| j.parent.link == at)
                .find(|j| leads_to(&robot, &j.child.link, FLANGE))
                .ok_or_else(|| chain_err(&at, format!("no joint leads on to `{FLANGE}`")))?;
            let origin = pose(&next.origin);
            let axis = match &next.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let a = Vector3::from(next.axis.xyz.0);
                    Some(
                        Unit::try_new(a, 1e-9)
                            .ok_or_else(|| chain_err(&next.child.link, "has a zero joint axis".into()))?,
                    )
                }
                urdf_rs::JointType::Fixed => None,
                other => return Err(chain_err(&next.child.link, format!("hangs on a {other:?} joint"))),
            };
            if axis.is_some() {
                frame += 1;
                offset = Isometry3::identity();
            } else {
                offset *= origin;
            }
            steps.push(Step { origin, axis });
            at = next.child.link.clone();
            placed.push((at.clone(), frame, offset));
        }
        if frame != 6 {
            return Err(UrdfError::JointCount { path: path.to_path_buf(), found: frame });
        }
        // Fixed links below the flange (the gripper) move with the last frame.
        let mut i = placed.len() - 1;
        while i < placed.len() {
            let (name, _, offset) = placed[i].clone();
            for j in robot.joints.iter().filter(|j| j.parent.link == name) {
                if !matches!(j.joint_type, urdf_rs::JointType::Fixed) {
                    return Err(chain_err(
                        &j.child.link,
                        "moves below the flange; only fixed links may hang there".into(),
                    ));
                }
                placed.push((j.child.link.clone(), 6, offset * pose(&j.origin)));
            }
            i += 1;
        }
        let mut shapes = Vec::new();
        for link in &robot.links {
            let Some((_, frame, offset)) = placed.iter().find(|(n, _, _)| *n == link.name).cloned() else { continue };
            for c in &link.collision {
                let geometry_err = |reason: &str| UrdfError::Geometry {
                    path: path.to_path_buf(),
                    link: link.name.clone(),
                    reason: reason.into(),
                };
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                    urdf_rs::Geometry::Capsule { radius, length } => {
                        Shape::Capsule { radius: *radius, length: *length }
                    }
                    urdf_rs::Geometry::Cylinder { radius, length } => {
                        Shape::Cylinder { radius: *radius, length: *length }
                    }
                    urdf_rs::Geometry::Box { size } => Shape::Box { half: Vector3::from(size.0) / 2.0 },
                    urdf_rs::Geometry::Mesh { .. } => {
                        return Err(geometry_err("is a mesh; only primitive shapes are supported"));
                    }
                };
                let positive = match shape {
                    Shape::Sphere { radius } => radius > 0.0,
                    Shape::Capsule { radius, length } | Shape::Cylinder { radius, length } => {
                        radius > 0.0 && length >= 0.0
                    }
                    Shape::Box { half } => half.iter().all(|h| *h > 0.0),
                };
                if !positive || !shape_is_finite(&shape) {
                    return Err(geometry_err("has a size that is not positive and finite"));
                }
                shapes.push(LinkShape { link: link.name.clone(), frame, origin: offset * pose(&c.origin), shape });
            }
        }
        Ok(UrdfArm { steps, shapes })
    }

    /// `base` (index 0) and the frame after each moving joint (1 to 6), in the base frame.
    pub fn frames(&self, q: &Joints) -> [Isometry3<f64>; 7] {
        let mut frames = [Isometry3::identity(); 7];
        self.walk(q, |k, t| frames[k] = *t);
        frames
    }

    /// The flange pose in the base frame.
    pub fn forward(&self, q: &Joints) -> Isometry3<f64> {
        self.walk(q, |_, _| {})
    }

    /// Composes the chain at `q`, calling `after_joint(k, frame)` after moving joint `k`
    /// (1 to 6); returns the flange pose.
    fn walk(&self, q: &Joints, mut after_joint: impl FnMut(usize, &Isometry3<f64>)) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        let mut k = 0;
        for step in &self.steps {
            t *= step.origin;
            if let Some(axis) = step.axis {
                t *= UnitQuaternion::from_axis_angle(&axis, q[k]);
                k += 1;
                after_joint(k, &t);
            }
        }
        t
    }
}

fn shape_is_finite(shape: &Shape) -> bool {
    match *shape {
        Shape::Sphere { radius } => radius.is_finite(),
        Shape::Capsule { radius, length } | Shape::Cylinder { radius, length } => {
            radius.is_finite() && length.is_finite()
        }
        Shape::Box { half } => half.iter().all(|h| h.is_finite()),
    }
}

/// Whether `to` lies below `from`, searched breadth first with each link visited once (a
/// malformed file may have cycles or many paths).
fn leads_to(robot: &urdf_rs::Robot, from: &str, to: &str) -> bool {
    let mut seen = vec![from.to_string()];
    let mut i = 0;
    while i < seen.len() {
        if seen[i] == to {
            return true;
        }
        let at = seen[i].clone();
        for j in robot.joints.iter().filter(|j| j.parent.link == at) {
            if !seen.contains(&j.child.link) {
                seen.push(j.child.link.clone());
            }
        }
        i += 1;
    }
    false
}

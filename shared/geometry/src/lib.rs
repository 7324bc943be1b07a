//! Geometry shared by the planner and motion (`spec/cell.md`: code two processes need lives
//! in `shared/`).
//!
//! The cell builds in a Manhattan world: every primitive is an upright box whose yaw is 0° or
//! 90°, so a placed primitive is an axis-aligned box in the world frame ([`WorldBox`]).
//! [`manhattan`] snaps an estimated orientation onto that set, [`grasp`] is the one definition
//! of how the gripper holds a primitive, [`visibility`] casts camera rays with parry3d, and
//! [`silhouette`] says which cells of a foreground mask a set of boxes covers.
//! parry3d is built on glam; [`parry_convert`] is the only place that converts.

pub mod grasp;
pub mod manhattan;
pub mod parry_convert;
pub mod silhouette;
pub mod visibility;
pub mod world_box;

pub use grasp::{Grasp, GraspError, Gripper};
pub use manhattan::{Orientation, Upright};
pub use world_box::{Axis, WorldBox};

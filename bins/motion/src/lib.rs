//! The `motion` process of the cell (see `spec/cell.md`): turns a plan into arm motion.
//!
//! What is here so far:
//! - [`kinematics_cli`]: the `motion ik` and `motion fk` commands as library functions, on the
//!   shared UR5/UR5e models of `copycell-kinematics`;
//! - [`limits`] and [`timing`]: joint paths timed within the configured velocity and
//!   acceleration limits;
//! - [`collision`]: the arm's primitive shapes against itself, the obstacles of the cell and a
//!   held primitive, with parry3d;
//! - [`rrt`]: RRT-Connect in joint space with shortcutting, seeded, for the transfers;
//! - [`cartesian`]: straight flange lines by IK at small steps, continuity checked, for the
//!   vertical moves;
//! - [`build`]: every motion of a plan (grasps, the eight phases of each step, the way home),
//!   planned and checked before anything moves.
//!
//! The executive (commands, robot state, the journal, faults) arrives with
//! the rest of issue 4, and with it the `motion` binary. Until then there is no binary, so
//! the supervisor reports the process as not built instead of starting something that
//! pretends to work.

pub mod build;
pub mod cartesian;
pub mod collision;
pub mod kinematics_cli;
pub mod limits;
pub mod rrt;
pub mod timing;

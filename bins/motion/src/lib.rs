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
//!   planned and checked before anything moves, or the rest of a build from where the arm is;
//! - [`journal`]: each completed phase, on disk before the arm goes on;
//! - [`executive`]: one build at a time, one command at a time, through faults, pauses,
//!   cancels and restarts.
//!
//! `main.rs` wires the executive to `cell/plan`, `cell/scene` (the library the plan's types
//! come from), `cell/robot/state`, `cell/control`, `cell/robot/command` and
//! `cell/execution`, and adds the `ik`, `fk` and `check` commands.

pub mod build;
pub mod cartesian;
pub mod collision;
pub mod executive;
pub mod journal;
pub mod kinematics_cli;
pub mod limits;
pub mod rrt;
pub mod timing;

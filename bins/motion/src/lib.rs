//! The `motion` process of the cell (see `spec/cell.md`): turns a plan into arm motion.
//!
//! What is here so far is the checking side of the kinematics, [`kinematics_cli`]: the
//! `motion ik` and `motion fk` commands as library functions, on the shared UR5/UR5e models
//! of `copycell-kinematics`. The executive (grasps, paths, timing, the journal) arrives with
//! the rest of issue 4, and with it the `motion` binary; until then there is no binary, so
//! the supervisor reports the process as not built instead of starting something that
//! pretends to work.

pub mod kinematics_cli;

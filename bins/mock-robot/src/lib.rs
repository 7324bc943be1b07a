//! The `mock-robot` process of the cell (see `spec/cell.md`): a drop-in for `ur-bridge` on
//! the same channels, with no TCP. It follows joint paths within the configured limits,
//! opens and closes the gripper, and simulates the primitives themselves.
//!
//! - [`sim`]: the arm, the gripper, commands accepted or refused, injected faults;
//! - the primitives are `copycell-sim-world`'s (shared with `mock-ur`): attached under a
//!   closed gripper, placed or dropped on release, laid out afresh for each build, written to
//!   `var/<prefix>/state/mock-world.json` after every change;
//! - [`state_faults`]: state messages dropped or delayed, for tests.
//!
//! `main.rs` wires them to `cell/robot/command`, `cell/control` (`recover`, `stop`) and
//! `cell/robot/state`.

pub mod sim;
pub mod state_faults;

//! The primitives a simulated robot handles, shared by both simulated robot sides
//! (`mock-robot`, and `mock-ur` for `--robot ur-sim`) and by whoever checks what they built:
//!
//! - [`world`]: the primitives and where each one is, kept in `var/<prefix>/state/mock-world.json`;
//! - [`hand`]: the gripper's hold on a primitive, taken on closing and given up on opening;
//! - [`build_layout`]: the operator between builds, who clears the cell and lays out the
//!   primitives of the build motion has stored;
//! - [`build_report`]: the built structure against the plan, primitive by primitive.

pub mod build_layout;
pub mod build_report;
pub mod hand;
pub mod world;

pub use build_layout::BuildLayout;
pub use build_layout::LaidOut;
pub use build_report::{BuildReport, BuiltStep};
pub use hand::{Hand, HandEvent};
pub use world::{ArmState, Released, SimPrimitive, Where, World, WorldError};

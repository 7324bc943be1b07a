//! `cell.toml`: the configuration every process of a cell instance reads.
//!
//! Read with serde + toml, then validated value by value. Unknown keys are errors, and every
//! error names the file, the key and what is wrong. Relative paths are relative to the
//! folder holding `cell.toml`. The iceoryx2 prefix comes from `[cell] prefix`, overridden by
//! the `COPYCELL_PREFIX` environment variable; it also names the instance's state folder
//! `var/<prefix>/`. [`BuildStore`] is the build in progress kept there, which several processes
//! read.

mod build_store;
mod cell_config;
pub mod durable;
mod prefix;
mod toml_input;

pub use build_store::{BuildStore, BuildStoreError};
pub use cell_config::{
    BACKEND_ENV, Backend, BuildAreaSection, CellConfig, CellSection, GripperIo, HOST_ENV, JointLimits, LogSection,
    MotionSection, Overrides, PerceptionSection, PlannerSection, RestartSection, Reward, RobotModel, RobotSection,
    Search, TableSection, state_files,
};
pub use copycell_geometry::Gripper;
pub use prefix::{PREFIX_ENV, Prefix};
pub use toml_input::from_toml;

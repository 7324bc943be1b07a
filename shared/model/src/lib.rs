//! The cell's domain model, shared by every process.
//!
//! Data flows one way through the cell: scene → plan → commands → state. This crate holds
//! the types of each stage, built on nalgebra, and the JSON interchange formats of
//! `spec/formats.md` (`assembly-scene/1`, `assembly-plan/1`, `camera/1`, poses and the
//! object library). Shared-memory messages live in `copycell-messages` and convert to and
//! from these types; nothing here knows about transport.
//!
//! Every reader validates what it reads and reports an [`InputError`] that names the field
//! and the reason; callers that know the file wrap it in a [`FileError`].

pub mod camera;
pub mod content_id;
pub mod control;
pub mod execution;
pub mod foreground;
pub mod input_error;
pub mod library;
pub mod name;
pub mod plan;
pub mod pose;
pub mod process_table;
pub mod robot;
pub mod samples;
pub mod scene;

pub use camera::Camera;
pub use content_id::ContentId;
pub use control::{ControlCommand, ControlOutcome, ControlReply};
pub use execution::{Execution, Outcome, Phase};
pub use foreground::Foreground;
pub use input_error::{FileError, InputError};
pub use library::{Library, PrimitiveType};
pub use name::Name;
pub use plan::{Operator, Plan, PlanStatus, Step, Supports};
pub use pose::Pose;
pub use process_table::{ExitInfo, ProcessStatus, ProcessTable};
pub use robot::{
    CommandId, CommandKind, CommandState, GripperState, JointPath, JointPathError, JointVector, Knot, MAX_KNOT_GAP_S,
    PATH_START_TOLERANCE_RAD, PathLimits, PathRefusal, RobotCommand, RobotMode, RobotState, SafetyMode,
};
pub use scene::{Detection, LayoutPrimitive, Scene};

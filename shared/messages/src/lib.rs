//! The shared-memory messages of the cell: one `#[repr(C)]` fixed-capacity struct per
//! channel of `spec/cell.md`, each with a `#[type_name]` so every process agrees on it.
//!
//! Messages are plain data (arrays and numbers), never nalgebra types; each converts to and
//! from its domain type in `copycell-model` with [`Message`]-specific `fill`/`to_domain`
//! functions, and the round trip is exact. A message is always written into zeroed memory
//! (see [`Message`]), so unused slots are zero and nothing uninitialised crosses processes.
//! Every message also has a JSON form with a JSON schema ([`json`]), for recordings and tools.

/// Implements [`Message`] for a struct whose first field is `header: Header`.
macro_rules! message {
    ($type:ty, version $version:literal, $kind:literal) => {
        impl $crate::Message for $type {
            const SCHEMA_VERSION: u32 = $version;
            const KIND: &'static str = $kind;
            fn header(&self) -> &$crate::Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut $crate::Header {
                &mut self.header
            }
        }
    };
}

mod command_msg;
mod control_msg;
mod execution_msg;
mod fixed_str;
mod header;
pub mod json;
mod plan_msg;
mod pose_msg;
mod scene_msg;
mod state_msg;
mod supervisor_msg;

pub use command_msg::{KnotMsg, MAX_KNOTS, RobotCommandMsg};
pub use control_msg::{ControlReplyMsg, ControlRequestMsg};
pub use execution_msg::ExecutionMsg;
pub use fixed_str::FixedStr;
pub use header::{Header, monotonic_ns, process_epoch_ns};
pub use plan_msg::{MAX_STEPS, PlanMsg, StepMsg};
pub use pose_msg::PoseMsg;
pub use scene_msg::{
    CameraMsg, DetectionMsg, ForegroundMsg, LayoutMsg, LibraryEntryMsg, MASK_WORDS, MAX_DETECTIONS, MAX_LAYOUT,
    MAX_LIBRARY, SceneMsg,
};
pub use state_msg::{CommandDelivery, RobotStateMsg};
pub use supervisor_msg::{MAX_PROCESSES, ProcessMsg, SupervisorMsg};

use iceoryx2::prelude::ZeroCopySend;

/// A message of one channel.
///
/// # Zeroed memory
/// `bytemuck::Zeroable` guarantees that all-zero bytes are a valid message; transports
/// zero a loaned sample before filling it, which keeps large messages off the stack.
pub trait Message: ZeroCopySend + bytemuck::Zeroable + json::Json + core::fmt::Debug + 'static {
    /// The layout and meaning version of this message; readers ignore other versions.
    const SCHEMA_VERSION: u32;
    /// A short name for logs (`scene`, `plan`, …).
    const KIND: &'static str;

    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

/// Why a domain value does not fit a message, or a message is not a valid domain value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    #[error("{what}: {count} entries, more than the {max} a message carries")]
    TooMany { what: &'static str, count: usize, max: usize },
    #[error("{what}: `{value}` is {len} bytes, more than the {max} a message carries")]
    TooLong { what: String, value: String, len: usize, max: usize },
    #[error("{what}: {reason}")]
    Invalid { what: String, reason: String },
}

impl MessageError {
    pub(crate) fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        MessageError::Invalid { what: what.into(), reason: reason.into() }
    }
}

/// Checks that `count` entries fit in a message array of `max`.
pub(crate) fn check_count(what: &'static str, count: usize, max: usize) -> Result<(), MessageError> {
    if count > max { Err(MessageError::TooMany { what, count, max }) } else { Ok(()) }
}

/// Reads a stored count, rejecting one beyond the array's capacity.
pub(crate) fn stored_count(what: &'static str, count: u32, max: usize) -> Result<usize, MessageError> {
    let count = count as usize;
    check_count(what, count, max).map(|_| count)
}

/// A zeroed message on the heap (large messages never touch the stack).
pub fn zeroed_box<M: Message>() -> Box<M> {
    bytemuck::zeroed_box()
}

#[cfg(test)]
pub(crate) mod testing {
    /// A zeroed message on the heap, as a transport would hand it out.
    pub fn zeroed<M: bytemuck::Zeroable>() -> Box<M> {
        bytemuck::zeroed_box()
    }
}

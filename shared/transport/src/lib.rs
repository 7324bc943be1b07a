//! The cell's transport: iceoryx2 shared memory, opened one way by every process.
//!
//! - [`channels`] is the one table of channel names and QoS; every opener goes through it,
//!   so openers never disagree.
//! - [`CellNode`] is a process's iceoryx2 node under the instance's prefix (from
//!   `cell.toml`, overridden by `COPYCELL_PREFIX`), with port creation that retries after a
//!   crashed predecessor's node has been cleaned up.
//! - [`Publisher`] and [`Subscriber`] pair each pub/sub service with an event service of the
//!   same name: readers sleep on a WaitSet and are woken by `notify()` after each send.
//!   Subscribers drop messages of another schema version with one clear error.
//! - [`control`] is the request/response of operator commands.
//! - [`cleanup`] finds and removes an instance's shared-memory files.
//! - [`tap`] is a tool's reader: it takes no slot or sample the cell needs.

pub mod channels;
pub mod cleanup;
pub mod control;
mod error;
mod node;
mod publisher;
mod subscriber;
pub mod tap;

pub use channels::Channel;
pub use error::TransportError;
pub use node::{CellNode, SignalHandling, iceoryx2_config};
pub use publisher::{PublishError, Publisher};
pub use subscriber::{Received, Subscriber};
pub use tap::{Tap, TapError, Tapped};

/// The iceoryx2 service flavour the cell uses (inter-process, single-threaded ports).
pub type Ipc = iceoryx2::service::ipc::Service;

/// iceoryx2's configuration (from `iceoryx2.toml`, with the instance prefix applied).
pub use iceoryx2::config::Config as IceoryxConfig;

/// Re-exported so processes can build their WaitSet loops without naming iceoryx2 paths.
pub mod waitset {
    pub use iceoryx2::prelude::{CallbackProgression, WaitSet, WaitSetAttachmentId, WaitSetBuilder, WaitSetGuard};
    pub use iceoryx2::waitset::WaitSetRunResult;

    /// The end of a process's WaitSet loop: `failure` (what made its callback stop) is the
    /// error, otherwise the reason is logged and the process ends normally.
    pub fn finish(
        result: WaitSetRunResult,
        failure: Option<crate::TransportError>,
    ) -> Result<(), crate::TransportError> {
        if let Some(e) = failure {
            return Err(e);
        }
        match result {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => tracing::info!("stopping on request"),
            other => tracing::info!("stopping: {other:?}"),
        }
        Ok(())
    }
}
pub mod testing;

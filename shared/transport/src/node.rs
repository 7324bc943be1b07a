//! A process's iceoryx2 node, under the cell instance's prefix.
//!
//! Every port is created through [`CellNode`], which retries when a crashed predecessor
//! still holds a port slot or a node slot: it cleans up dead nodes and tries again, as
//! `notes/iceoryx2-0.10.md` advises (`ExceedsMaxSupported*` right after a crash).

use std::fmt::Debug;
use std::time::Duration;

use copycell_config::CellConfig;
use copycell_model::FileError;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use copycell_messages::Message;

use crate::Ipc;
use crate::channels::Channel;
use crate::error::TransportError;

pub(crate) type PubSubService<M> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, M, ()>;
pub(crate) type EventService = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// How many times port creation is tried before giving up, and the pause between tries.
const ATTEMPTS: usize = 40;
const PAUSE: Duration = Duration::from_millis(25);

/// Whether iceoryx2 handles SIGINT/SIGTERM for this process (WaitSets then return on them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignalHandling {
    /// The process stops on SIGINT/SIGTERM when its WaitSet returns (every cell process).
    Iceoryx2,
    /// The process handles signals itself (the supervisor, with ctrlc).
    Own,
}

impl SignalHandling {
    pub(crate) fn mode(self) -> SignalHandlingMode {
        match self {
            SignalHandling::Iceoryx2 => SignalHandlingMode::HandleTerminationRequests,
            SignalHandling::Own => SignalHandlingMode::Disabled,
        }
    }
}

/// Installs iceoryx2's SIGINT/SIGTERM handlers now, so that a stop request that comes
/// while the process still starts up (opening ports, restoring its journal) stops it in
/// order at its first wait, instead of killing it by the signal's default action.
///
/// iceoryx2 installs them lazily, the first time it checks for a termination request: a
/// node's or WaitSet's first wait. A zero-length wait makes that check; a request it
/// consumes (one that came between the handlers' installation and the check) is raised
/// again, so the first real wait still sees it.
fn install_stop_handlers(node: &Node<Ipc>) {
    if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) = node.wait(Duration::ZERO) {
        // SAFETY: `raise` only sends this process a signal, whose handler is now iceoryx2's.
        unsafe {
            libc::raise(libc::SIGTERM);
        }
    }
}

/// The iceoryx2 configuration of a cell instance: `cell.iceoryx2_config` with the
/// instance's prefix (cell.toml's, or `COPYCELL_PREFIX`'s) in place of the file's.
pub fn iceoryx2_config(cell: &CellConfig) -> Result<Config, FileError> {
    let path = &cell.cell.iceoryx2_config;
    let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
    let mut config: Config = copycell_config::from_toml(&text).map_err(|e| e.in_file(path))?;
    config.global.prefix = FileName::new(cell.prefix.as_str().as_bytes())
        .map_err(|e| copycell_model::InputError::field("global.prefix", format!("{e:?}")).in_file(path))?;
    Ok(config)
}

/// A process's node. Ports opened through it use the instance's prefix.
pub struct CellNode {
    node: Node<Ipc>,
    name: String,
    signals: SignalHandling,
}

impl CellNode {
    /// Creates the node `name` (the process name) under `config`. Creating a node also
    /// cleans up nodes of crashed processes.
    pub fn new(name: &str, config: &Config, signals: SignalHandling) -> Result<CellNode, TransportError> {
        let node_name =
            NodeName::new(name).map_err(|e| TransportError::Node { node: name.into(), reason: format!("{e:?}") })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(config)
            .signal_handling_mode(signals.mode())
            .create::<Ipc>()
            .map_err(|e| TransportError::Node { node: name.into(), reason: format!("{e:?}") })?;
        if signals == SignalHandling::Iceoryx2 {
            install_stop_handlers(&node);
        }
        Ok(CellNode { node, name: name.into(), signals })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// A WaitSet with this node's signal handling.
    pub fn waitset(&self) -> Result<WaitSet<Ipc>, TransportError> {
        WaitSetBuilder::new()
            .signal_handling_mode(self.signals.mode())
            .create::<Ipc>()
            .map_err(|e| TransportError::WaitSet(format!("{e:?}")))
    }

    /// Opens (or creates) a channel's pub/sub service with the channel's QoS.
    pub(crate) fn open_pubsub<M: Message>(&self, channel: &Channel<M>) -> Result<PubSubService<M>, TransportError> {
        let name = Self::service_name(channel.name)?;
        self.retrying(
            || self.pubsub_builder(&name, channel).open_or_create(),
            |reason| TransportError::Service { channel: channel.name, reason },
        )
    }

    /// The service builder of a channel, with the channel's QoS.
    pub(crate) fn pubsub_builder<M: Message>(
        &self,
        name: &ServiceName,
        channel: &Channel<M>,
    ) -> iceoryx2::service::builder::publish_subscribe::Builder<M, (), Ipc> {
        let q = channel.qos;
        self.node
            .service_builder(name)
            .publish_subscribe::<M>()
            .history_size(q.history)
            .subscriber_max_buffer_size(q.tap_buffer)
            .enable_safe_overflow(q.safe_overflow)
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
    }

    /// Opens (or creates) the event service paired with a channel (same name).
    pub(crate) fn open_event(
        &self,
        channel: &'static str,
        max_ports: usize,
        max_nodes: usize,
    ) -> Result<EventService, TransportError> {
        let name = Self::service_name(channel)?;
        self.retrying(
            || {
                self.node
                    .service_builder(&name)
                    .event()
                    .max_notifiers(max_ports)
                    .max_listeners(max_ports)
                    .max_nodes(max_nodes)
                    .open_or_create()
            },
            |reason| TransportError::Service { channel, reason },
        )
    }

    pub(crate) fn service_name(channel: &'static str) -> Result<ServiceName, TransportError> {
        ServiceName::new(channel).map_err(|e| TransportError::Service { channel, reason: format!("{e:?}") })
    }

    /// Creates a port (`port` names it in errors) of `channel`, retrying like [`Self::retrying`].
    pub(crate) fn port<T, E: Debug>(
        &self,
        channel: &'static str,
        port: &'static str,
        create: impl FnMut() -> Result<T, E>,
    ) -> Result<T, TransportError> {
        self.retrying(create, |reason| TransportError::Port { channel, port, reason })
    }

    /// Runs `create` until it succeeds, cleaning up dead nodes between tries while the
    /// error is one a crashed peer (or a concurrent opener) causes.
    pub(crate) fn retrying<T, E: Debug>(
        &self,
        mut create: impl FnMut() -> Result<T, E>,
        fail: impl FnOnce(String) -> TransportError,
    ) -> Result<T, TransportError> {
        let mut last = None;
        for attempt in 0..ATTEMPTS {
            match create() {
                Ok(v) => return Ok(v),
                Err(e) if is_transient(&e) => {
                    if attempt == 0 {
                        tracing::warn!(node = %self.name, "{e:?}: cleaning up dead nodes and retrying");
                    }
                    let _ = self.node.blocking_cleanup_dead_nodes(Duration::from_millis(10));
                    std::thread::sleep(PAUSE);
                    last = Some(e);
                }
                Err(e) => return Err(fail(format!("{e:?}"))),
            }
        }
        Err(fail(format!("{last:?} (still after {ATTEMPTS} tries and dead-node cleanups)")))
    }
}

/// Errors a crashed peer (or a concurrent opener) causes, which a retry fixes. iceoryx2
/// nests them in per-port and per-pattern enums; their variant names are matched.
fn is_transient(e: &impl Debug) -> bool {
    let text = format!("{e:?}");
    [
        "ExceedsMaxSupported",
        "ExceedsMaxNumberOfNodes",
        "HangsInCreation",
        "IsMarkedForDestruction",
        "IsBeingCreatedByAnotherInstance",
        "AlreadyExists",
        "DoesNotExist",
        "SystemInFlux",
    ]
    .iter()
    .any(|k| text.contains(k))
}

/// Zeroes a loaned, uninitialised sample (request, response) and marks it initialised.
/// Sound because every message type is `bytemuck::Zeroable`.
macro_rules! zeroed_sample {
    ($uninit:expr) => {{
        let mut uninit = $uninit;
        // SAFETY: the payload is a `Message`, hence `Zeroable`: all-zero bytes are a valid
        // value, and the whole payload is written before `assume_init`.
        unsafe {
            uninit.payload_mut().as_mut_ptr().write_bytes(0, 1);
            uninit.assume_init()
        }
    }};
}
pub(crate) use zeroed_sample;

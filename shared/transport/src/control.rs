//! Operator commands (`cell/control`): request/response, one reply per serving process.
//!
//! Every cell process runs a [`ControlServer`] and answers each command, if only to say
//! that it does not handle it. `copycell pause|resume|…` uses a [`ControlClient`], which
//! waits for the replies of every server the request reached.

use std::time::{Duration, Instant};

use copycell_messages::{ControlReplyMsg, ControlRequestMsg, Header, Message, monotonic_ns, process_epoch_ns};
use copycell_model::{ControlCommand, ControlReply};
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;

use crate::Ipc;
use crate::channels::CONTROL;
use crate::error::TransportError;
use crate::node::{CellNode, zeroed_sample};

type ControlService =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, ControlRequestMsg, (), ControlReplyMsg, ()>;

impl CellNode {
    fn open_control(&self) -> Result<ControlService, TransportError> {
        let name = Self::service_name(CONTROL.name)?;
        self.retrying(
            || {
                self.node()
                    .service_builder(&name)
                    .request_response::<ControlRequestMsg, ControlReplyMsg>()
                    .max_servers(CONTROL.max_servers)
                    .max_clients(CONTROL.max_clients)
                    .max_nodes(CONTROL.max_nodes)
                    .max_active_requests_per_client(CONTROL.max_active_requests_per_client)
                    .max_response_buffer_size(CONTROL.max_response_buffer_size)
                    .enable_safe_overflow_for_requests(true)
                    .enable_safe_overflow_for_responses(true)
                    .open_or_create()
            },
            |reason| TransportError::Service { channel: CONTROL.name, reason },
        )
    }

    /// Serves operator commands for this process.
    pub fn control_server(&self) -> Result<ControlServer, TransportError> {
        // The listener first, so that no request's wake-up is lost.
        let event = self.open_event(CONTROL.name, CONTROL.max_servers, CONTROL.max_nodes)?;
        let listener = self.port(CONTROL.name, "listener", || event.listener_builder().create())?;
        let service = self.open_control()?;
        let server = self.port(CONTROL.name, "server", || service.server_builder().create())?;
        Ok(ControlServer { server, listener, responder: self.name().to_owned(), replies: std::cell::Cell::new(0) })
    }

    /// Sends operator commands.
    pub fn control_client(&self) -> Result<ControlClient, TransportError> {
        let service = self.open_control()?;
        let client = self.port(CONTROL.name, "client", || service.client_builder().create())?;
        let event = self.open_event(CONTROL.name, CONTROL.max_servers, CONTROL.max_nodes)?;
        let notifier = self.port(CONTROL.name, "notifier", || event.notifier_builder().create())?;
        Ok(ControlClient { client, notifier, sequence: 0 })
    }
}

fn header<M: Message>(sequence: u64) -> Header {
    Header {
        schema_version: M::SCHEMA_VERSION,
        reserved: 0,
        sequence,
        stamp_ns: monotonic_ns(),
        sender_epoch_ns: process_epoch_ns(),
    }
}

pub struct ControlServer {
    server: Server<Ipc, ControlRequestMsg, (), ControlReplyMsg, ()>,
    listener: Listener<Ipc>,
    responder: String,
    /// Replies sent, for their headers' sequence numbers.
    replies: std::cell::Cell<u64>,
}

impl ControlServer {
    /// The listener to attach to a WaitSet; it wakes when a command arrives.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Answers every pending command with `handle`'s outcome and detail. A request of
    /// another schema version, or with an unknown command, is logged as an error and left
    /// unanswered, as every reader treats a message it cannot trust.
    pub fn serve(
        &self,
        mut handle: impl FnMut(ControlCommand) -> (copycell_model::ControlOutcome, String),
    ) -> Result<usize, TransportError> {
        let _ = self.listener.try_wait(|_| {});
        let mut served = 0;
        while let Some(request) = self.server.receive().map_err(|e| TransportError::io(CONTROL.name, "receive", e))? {
            let msg = request.payload();
            let reply = match (msg.header.schema_version == ControlRequestMsg::SCHEMA_VERSION, msg.to_domain()) {
                (true, Ok(command)) => {
                    let (outcome, detail) = handle(command);
                    tracing::info!(command = %command, ?outcome, "{detail}");
                    ControlReply { responder: self.responder.clone(), command, outcome, detail }
                }
                (false, _) => {
                    tracing::error!(
                        "ignoring a control request of schema version {} (this process reads version {})",
                        msg.header.schema_version,
                        ControlRequestMsg::SCHEMA_VERSION
                    );
                    continue;
                }
                (true, Err(e)) => {
                    tracing::error!("rejecting a malformed control request: {e}");
                    continue;
                }
            };
            let response = request.loan_uninit().map_err(|e| TransportError::io(CONTROL.name, "loan reply", e))?;
            let mut response = zeroed_sample!(response);
            let out = response.payload_mut();
            out.fill(&reply).map_err(|source| TransportError::Message { channel: CONTROL.name, source })?;
            self.replies.set(self.replies.get() + 1);
            out.header = header::<ControlReplyMsg>(self.replies.get());
            response.send().map_err(|e| TransportError::io(CONTROL.name, "send reply", e))?;
            served += 1;
        }
        Ok(served)
    }
}

pub struct ControlClient {
    client: Client<Ipc, ControlRequestMsg, (), ControlReplyMsg, ()>,
    notifier: Notifier<Ipc>,
    sequence: u64,
}

impl ControlClient {
    /// Sends `command` to every serving process and collects their replies until each has
    /// answered or `timeout` passes. Returns the replies and how many servers it reached.
    pub fn send(
        &mut self,
        command: ControlCommand,
        timeout: Duration,
    ) -> Result<(Vec<ControlReply>, usize), TransportError> {
        let request = self.client.loan_uninit().map_err(|e| TransportError::io(CONTROL.name, "loan request", e))?;
        self.sequence += 1;
        let mut request = zeroed_sample!(request);
        let msg = request.payload_mut();
        msg.fill(command);
        msg.header = header::<ControlRequestMsg>(self.sequence);
        let pending = request.send().map_err(|e| TransportError::io(CONTROL.name, "send request", e))?;
        self.notifier.notify().map_err(|e| TransportError::io(CONTROL.name, "notify", e))?;
        let reached = pending.number_of_server_connections();
        let deadline = Instant::now() + timeout;
        let mut replies = Vec::new();
        while replies.len() < reached && Instant::now() < deadline {
            match pending.receive().map_err(|e| TransportError::io(CONTROL.name, "receive reply", e))? {
                Some(response) => match response.payload().to_domain() {
                    Ok(reply) => replies.push(reply),
                    Err(e) => tracing::error!("ignoring a malformed control reply: {e}"),
                },
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
        Ok((replies, reached))
    }
}

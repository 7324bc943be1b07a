//! A channel's writer: loans a zeroed sample, lets the caller fill it, stamps the header,
//! sends, and wakes the readers through the paired event service.

use copycell_messages::{Header, Message, monotonic_ns, process_epoch_ns};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::PortFactory;

use crate::Ipc;
use crate::channels::Channel;
use crate::error::TransportError;
use crate::node::{CellNode, PubSubService, zeroed_sample};

pub struct Publisher<M: Message> {
    service: PubSubService<M>,
    publisher: IoxPublisher<Ipc, M, ()>,
    notifier: Notifier<Ipc>,
    channel: &'static str,
    sequence: u64,
    known_subscribers: Vec<u128>,
}

impl CellNode {
    /// Opens a channel for writing.
    pub fn publisher<M: Message>(&self, channel: &Channel<M>) -> Result<Publisher<M>, TransportError> {
        let service = self.open_pubsub(channel)?;
        let publisher = self.port(channel.name, "publisher", || service.publisher_builder().create())?;
        let event = self.open_event(channel.name, channel.qos.max_subscribers, channel.qos.max_nodes)?;
        let notifier = self.port(channel.name, "notifier", || event.notifier_builder().create())?;
        Ok(Publisher {
            service,
            publisher,
            notifier,
            channel: channel.name,
            sequence: 0,
            known_subscribers: Vec::new(),
        })
    }
}

impl<M: Message> Publisher<M> {
    /// Sends one message that `fill` writes into zeroed shared memory. Returns how many
    /// subscribers it reached. If `fill` fails nothing is sent.
    pub fn publish<E>(&mut self, fill: impl FnOnce(&mut M) -> Result<(), E>) -> Result<usize, PublishError<E>> {
        self.publish_as_version(M::SCHEMA_VERSION, fill)
    }

    pub(crate) fn publish_as_version<E>(
        &mut self,
        schema_version: u32,
        fill: impl FnOnce(&mut M) -> Result<(), E>,
    ) -> Result<usize, PublishError<E>> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| PublishError::Transport(TransportError::io(self.channel, "loan", e)))?;
        let mut sample = zeroed_sample!(sample);
        let payload = sample.payload_mut();
        fill(payload).map_err(PublishError::Fill)?;
        self.sequence += 1;
        *payload.header_mut() = Header {
            schema_version,
            reserved: 0,
            sequence: self.sequence,
            stamp_ns: monotonic_ns(),
            sender_epoch_ns: process_epoch_ns(),
        };
        let reached =
            sample.send().map_err(|e| PublishError::Transport(TransportError::io(self.channel, "send", e)))?;
        self.notifier.notify().map_err(|e| PublishError::Transport(TransportError::io(self.channel, "notify", e)))?;
        Ok(reached)
    }

    /// Connects subscribers that joined since the last call and hands them the history
    /// (iceoryx2 does this only when the publisher looks), then wakes them. Call it on a
    /// timer (every ~100 ms) so that a restarted reader gets the latest message promptly.
    pub fn maintain(&mut self) -> Result<(), TransportError> {
        let mut ids = Vec::new();
        self.service.dynamic_config().list_subscribers(|s| {
            ids.push(s.subscriber_id.value());
            iceoryx2::prelude::CallbackProgression::Continue
        });
        ids.sort_unstable();
        if ids != self.known_subscribers {
            let joined = ids.iter().any(|id| !self.known_subscribers.contains(id));
            self.known_subscribers = ids;
            self.publisher
                .update_connections()
                .map_err(|e| TransportError::io(self.channel, "update connections", e))?;
            if joined {
                self.notifier.notify().map_err(|e| TransportError::io(self.channel, "notify", e))?;
            }
        }
        Ok(())
    }

    /// How many subscribers the channel has now.
    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    pub fn channel(&self) -> &'static str {
        self.channel
    }
}

/// A failed publish: the caller's fill function, or the transport.
#[derive(Debug, thiserror::Error)]
pub enum PublishError<E> {
    #[error("{0}")]
    Fill(E),
    #[error(transparent)]
    Transport(TransportError),
}

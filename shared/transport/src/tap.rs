//! A tool's reader of a channel (`copycell status`, `top`, `record`): it never takes what the
//! cell needs.
//!
//! - It only opens a service the cell created; a tool never creates one.
//! - It takes one subscriber slot and one node slot, and only while the channel keeps room for
//!   the cell's own readers twice over ([`crate::channels::Qos::reserved_subscribers`]).
//! - It opens no event port: tools poll, so the listener slots stay the cell's.
//! - A subscriber gets its own copy of the history, so a tap takes nothing from the others.

use copycell_messages::{Header, Message, monotonic_ns};
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::MessagingPattern;
use iceoryx2::prelude::PortFactory as _;
use iceoryx2::sample::Sample;
use iceoryx2::service::Service as _;

use crate::Ipc;
use crate::channels::Channel;
use crate::node::{CellNode, PubSubService};

/// Why a tool could not tap a channel.
#[derive(Debug, thiserror::Error)]
pub enum TapError {
    #[error("channel {channel} does not exist (nothing of the cell has opened it)")]
    Absent { channel: &'static str },
    #[error(
        "channel {channel}: {used} of {max} {slot} slots are taken and {reserved} are kept for the cell, \
         so a tool takes none"
    )]
    NoRoom { channel: &'static str, slot: &'static str, used: usize, max: usize, reserved: usize },
    #[error("channel {channel}: {reason}")]
    Failed { channel: &'static str, reason: String },
}

/// A tool's subscriber on one channel.
pub struct Tap<M: Message> {
    service: PubSubService<M>,
    subscriber: IoxSubscriber<Ipc, M, ()>,
    channel: &'static str,
    opened_ns: u64,
    ignored: u64,
}

/// One message a tap received.
pub struct Tapped<M: Message> {
    sample: Sample<Ipc, M, ()>,
    /// When the tap received it (`CLOCK_MONOTONIC` ns).
    pub received_ns: u64,
    /// It was sent before the tap opened: history, delivered late by design.
    pub from_history: bool,
}

impl<M: Message> Tapped<M> {
    pub fn header(&self) -> &Header {
        self.sample.payload().header()
    }

    /// One-way delivery latency (ns), for a message sent while the tap was open.
    pub fn latency_ns(&self) -> Option<u64> {
        (!self.from_history).then(|| self.received_ns.saturating_sub(self.header().stamp_ns))
    }
}

impl<M: Message> std::ops::Deref for Tapped<M> {
    type Target = M;
    fn deref(&self) -> &M {
        self.sample.payload()
    }
}

/// Whether a tool may take one more slot: `used` + 1 must leave `reserved` of `max` free.
fn room(channel: &'static str, slot: &'static str, used: usize, max: usize, reserved: usize) -> Result<(), TapError> {
    if used + 1 + reserved <= max { Ok(()) } else { Err(TapError::NoRoom { channel, slot, used, max, reserved }) }
}

impl CellNode {
    /// Taps `channel` for a tool, if the cell created it and it has room to spare.
    pub fn tap<M: Message>(&self, channel: &Channel<M>) -> Result<Tap<M>, TapError> {
        let name = channel.name;
        let failed = |reason: String| TapError::Failed { channel: name, reason };
        let q = channel.qos;
        let service_name = Self::service_name(name).map_err(|e| failed(e.to_string()))?;
        let details = Ipc::details(&service_name, self.node().config(), MessagingPattern::PublishSubscribe)
            .map_err(|e| failed(format!("{e:?}")))?
            .ok_or(TapError::Absent { channel: name })?;
        let nodes = details.dynamic_details.map_or(0, |d| d.nodes.len());
        room(name, "node", nodes, q.max_nodes, q.reserved_nodes())?;
        let service = self.pubsub_builder(&service_name, channel).open().map_err(|e| match format!("{e:?}") {
            r if r.contains("DoesNotExist") => TapError::Absent { channel: name },
            r => failed(r),
        })?;
        room(
            name,
            "subscriber",
            service.dynamic_config().number_of_subscribers(),
            q.max_subscribers,
            q.reserved_subscribers(),
        )?;
        let opened_ns = monotonic_ns();
        let subscriber =
            service.subscriber_builder().buffer_size(q.tap_buffer).create().map_err(|e| failed(format!("{e:?}")))?;
        Ok(Tap { service, subscriber, channel: name, opened_ns, ignored: 0 })
    }
}

impl<M: Message> Tap<M> {
    /// The next message of this build's schema version, if any (others are counted).
    pub fn receive(&mut self) -> Result<Option<Tapped<M>>, TapError> {
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|e| TapError::Failed { channel: self.channel, reason: format!("receive: {e:?}") })?;
            let Some(sample) = sample else { return Ok(None) };
            if sample.payload().header().schema_version != M::SCHEMA_VERSION {
                self.ignored += 1;
                continue;
            }
            let received_ns = monotonic_ns();
            let from_history = sample.payload().header().stamp_ns < self.opened_ns;
            return Ok(Some(Tapped { sample, received_ns, from_history }));
        }
    }

    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Subscribers, this tap included.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Messages of another schema version, skipped.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }

    pub fn channel(&self) -> &'static str {
        self.channel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tool_leaves_the_reserve_free() {
        assert!(room("c", "subscriber", 0, 16, 4).is_ok());
        assert!(room("c", "subscriber", 11, 16, 4).is_ok());
        let e = room("c", "subscriber", 12, 16, 4).unwrap_err();
        assert!(e.to_string().contains("12 of 16 subscriber slots are taken and 4 are kept"), "{e}");
    }
}

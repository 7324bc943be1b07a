//! A channel's reader: its listener sleeps on a WaitSet; draining it yields each new
//! message once, after checking its schema version and noting sender restarts.

use std::cell::{Cell, RefCell};
use std::collections::HashSet;

use copycell_messages::{Message, monotonic_ns};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::sample::Sample;

use crate::Ipc;
use crate::channels::Channel;
use crate::error::TransportError;
use crate::node::CellNode;

pub struct Subscriber<M: Message> {
    subscriber: IoxSubscriber<Ipc, M, ()>,
    listener: Listener<Ipc>,
    channel: &'static str,
    // Interior mutability: a WaitSet guard borrows the listener while callbacks receive.
    last_epoch: Cell<Option<u64>>,
    reported_mismatches: RefCell<HashSet<(u64, u32)>>,
    ignored: Cell<u64>,
}

/// One message as received: the zero-copy sample plus what the transport learnt about it.
pub struct Received<M: Message> {
    sample: Sample<Ipc, M, ()>,
    /// The sender restarted (its epoch differs from the previous message's).
    pub sender_restarted: bool,
    /// One-way delivery latency, from the header stamp to now (ns).
    pub latency_ns: u64,
}

impl<M: Message> std::ops::Deref for Received<M> {
    type Target = M;
    fn deref(&self) -> &M {
        self.sample.payload()
    }
}

impl CellNode {
    /// Opens a channel for reading; it receives the channel's history first.
    pub fn subscriber<M: Message>(&self, channel: &Channel<M>) -> Result<Subscriber<M>, TransportError> {
        // The listener first: a publisher may hand the new subscriber its history and
        // notify at once, and that wake-up must not be lost.
        let event = self.open_event(channel.name, channel.qos.max_subscribers, channel.qos.max_nodes)?;
        let listener = self.port(channel.name, "listener", || event.listener_builder().create())?;
        let service = self.open_pubsub(channel)?;
        let subscriber = self.port(channel.name, "subscriber", || {
            service.subscriber_builder().buffer_size(channel.qos.subscriber_buffer).create()
        })?;
        Ok(Subscriber {
            subscriber,
            listener,
            channel: channel.name,
            last_epoch: Cell::new(None),
            reported_mismatches: RefCell::new(HashSet::new()),
            ignored: Cell::new(0),
        })
    }
}

impl<M: Message> Subscriber<M> {
    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consumes pending wake-ups and returns the next valid message, if any. Messages of
    /// another schema version are dropped with one error per sender and version.
    pub fn receive(&self) -> Result<Option<Received<M>>, TransportError> {
        // Wake-ups only say "look"; clear them so the WaitSet sleeps again.
        let _ = self.listener.try_wait(|_| {});
        self.poll()
    }

    /// Like [`Subscriber::receive`] but leaves the wake-ups alone: for loops that spin on
    /// the channel instead of sleeping on a WaitSet (no system call per try).
    pub fn poll(&self) -> Result<Option<Received<M>>, TransportError> {
        loop {
            let Some(sample) = self.subscriber.receive().map_err(|e| TransportError::io(self.channel, "receive", e))?
            else {
                return Ok(None);
            };
            let header = *sample.payload().header();
            if header.schema_version != M::SCHEMA_VERSION {
                self.ignored.set(self.ignored.get() + 1);
                if self.reported_mismatches.borrow_mut().insert((header.sender_epoch_ns, header.schema_version)) {
                    tracing::error!(
                        channel = self.channel,
                        "ignoring {} messages of schema version {} (this process reads version {}); \
                         the sender (epoch {}) runs another build of copycell",
                        M::KIND,
                        header.schema_version,
                        M::SCHEMA_VERSION,
                        header.sender_epoch_ns
                    );
                }
                continue;
            }
            let sender_restarted = self.last_epoch.get().is_some_and(|e| e != header.sender_epoch_ns);
            self.last_epoch.set(Some(header.sender_epoch_ns));
            let latency_ns = monotonic_ns().saturating_sub(header.stamp_ns);
            return Ok(Some(Received { sample, sender_restarted, latency_ns }));
        }
    }

    /// Receives everything pending and returns only the newest valid message.
    pub fn latest(&self) -> Result<Option<Received<M>>, TransportError> {
        let mut newest = None;
        while let Some(m) = self.receive()? {
            newest = Some(m);
        }
        Ok(newest)
    }

    /// Messages dropped for a schema version mismatch.
    pub fn ignored(&self) -> u64 {
        self.ignored.get()
    }

    pub fn channel(&self) -> &'static str {
        self.channel
    }
}

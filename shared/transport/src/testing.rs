//! Isolation for tests: a fresh prefix per test, and its files removed afterwards.
//!
//! Test prefixes are `cct` + 12 hex digits + `_`: all the same length and without inner
//! underscores, so no test's prefix is the start of another's (or of `copycell_`).

use std::sync::atomic::{AtomicU32, Ordering};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

/// A prefix no other test (in this or another process) uses.
pub fn unique_prefix() -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    let mix = (u64::from(std::process::id()) << 24) ^ (u64::from(n) << 8) ^ u64::from(nanos >> 8);
    format!("cct{:012x}_", mix & 0xffff_ffff_ffff)
}

/// An iceoryx2 configuration under a fresh prefix; its files are removed on drop.
pub struct IsolatedPrefix {
    pub prefix: String,
    pub config: Config,
}

impl IsolatedPrefix {
    pub fn new() -> IsolatedPrefix {
        let prefix = unique_prefix();
        let mut config = Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).expect("test prefixes are valid file names");
        IsolatedPrefix { prefix, config }
    }
}

impl Default for IsolatedPrefix {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for IsolatedPrefix {
    fn drop(&mut self) {
        crate::cleanup::remove_all(&self.config);
    }
}

/// Publishes a message stamped with another schema version, as a peer built from other
/// sources would.
pub fn publish_as_version<M: copycell_messages::Message>(
    publisher: &mut crate::Publisher<M>,
    schema_version: u32,
    fill: impl FnOnce(&mut M),
) {
    publisher
        .publish_as_version(schema_version, |m| {
            fill(m);
            Ok::<_, ()>(())
        })
        .expect("publishing to a test channel works");
}

/// A channel with QoS of a test's choosing (e.g. one publisher slot, to provoke
/// `ExceedsMaxSupportedPublishers`); the cell's own channels are in [`crate::channels`].
pub fn channel<M: copycell_messages::Message>(name: &'static str, qos: crate::channels::Qos) -> crate::Channel<M> {
    crate::Channel::new(name, qos)
}

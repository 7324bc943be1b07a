//! `copycell replay`: publishes a recording's channels again, with their original timing
//! (scaled by `--speed`), so that the rest of the cell can run against them. The timing is
//! the messages' publish times (their header stamps), not when the recorder received them.
//!
//! Each message is published with a fresh header, as a new sender would. After the last
//! message the publishers stay a while (`hold`), so that a reader that starts late still gets
//! each channel's history.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use copycell_transport::channels::NAMES;
use copycell_transport::{CellNode, TransportError};

use super::channels::AnyPublisher;
use super::recording::{Recorded, RecordingError, read};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("--only {channel}: not a channel of the cell (they are {})", NAMES.join(", "))]
    UnknownChannel { channel: String },
    #[error("--speed {0}: must be greater than 0")]
    Speed(f64),
}

/// What to replay and how.
#[derive(Clone, Debug)]
pub struct ReplaySettings {
    /// The channels to replay; all the recording has if empty.
    pub only: Vec<String>,
    /// Time runs this many times faster than recorded.
    pub speed: f64,
    /// How long the publishers stay after the last message.
    pub hold: Duration,
}

/// What a replay did, per channel.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Replayed {
    pub published: BTreeMap<String, u64>,
    /// Recorded messages that could not be published again (logged one by one).
    pub refused: u64,
}

/// The recorded messages `settings` selects, in time order.
pub fn select(path: &Path, settings: &ReplaySettings) -> Result<Vec<Recorded>, ReplayError> {
    if !(settings.speed.is_finite() && settings.speed > 0.0) {
        return Err(ReplayError::Speed(settings.speed));
    }
    if let Some(bad) = settings.only.iter().find(|c| !NAMES.contains(&c.as_str())) {
        return Err(ReplayError::UnknownChannel { channel: bad.clone() });
    }
    let mut messages: Vec<Recorded> =
        read(path)?.into_iter().filter(|m| settings.only.is_empty() || settings.only.contains(&m.channel)).collect();
    // In the order they were first published (a tap that opened late received a channel's
    // latest message from its history, later than it was sent); a stable sort, so messages
    // stamped alike keep their recorded order.
    messages.sort_by_key(|m| m.publish_time_ns);
    Ok(messages)
}

/// Replays `messages` (from [`select`]) on `node`, until done or `stop` says so.
pub fn replay(
    node: &CellNode,
    path: &Path,
    messages: &[Recorded],
    settings: &ReplaySettings,
    stop: &dyn Fn() -> bool,
) -> Result<Replayed, ReplayError> {
    let mut publishers: BTreeMap<String, AnyPublisher> = BTreeMap::new();
    for m in messages {
        if !publishers.contains_key(&m.channel)
            && let Some(p) = AnyPublisher::open(node, &m.channel)
        {
            publishers.insert(m.channel.clone(), p?);
        }
    }
    let mut done = Replayed::default();
    let start = Instant::now();
    let first = messages.first().map_or(0, |m| m.publish_time_ns);
    let maintain = |publishers: &mut BTreeMap<String, AnyPublisher>| {
        for p in publishers.values_mut() {
            if let Err(e) = p.maintain() {
                tracing::warn!("{e}");
            }
        }
    };
    let mut maintained = Instant::now();
    for (index, m) in messages.iter().enumerate() {
        let due = start + Duration::from_secs_f64((m.publish_time_ns - first) as f64 / 1e9 / settings.speed);
        while Instant::now() < due {
            if stop() {
                return Ok(done);
            }
            std::thread::sleep((due - Instant::now()).min(Duration::from_millis(20)));
            if maintained.elapsed() >= Duration::from_millis(100) {
                maintain(&mut publishers);
                maintained = Instant::now();
            }
        }
        let Some(p) = publishers.get_mut(&m.channel) else {
            tracing::warn!("{}: message {index} on {}: not a channel of the cell, skipped", path.display(), m.channel);
            done.refused += 1;
            continue;
        };
        match p.publish_json(&m.json) {
            Ok(()) => *done.published.entry(m.channel.clone()).or_default() += 1,
            Err(e) => {
                tracing::error!("{}: message {index} on {}: {e}", path.display(), m.channel);
                done.refused += 1;
            }
        }
    }
    let end = Instant::now() + settings.hold;
    while Instant::now() < end && !stop() {
        maintain(&mut publishers);
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(done)
}

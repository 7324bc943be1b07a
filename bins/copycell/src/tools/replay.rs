//! `copycell replay`: publishes a recording's channels again, with their original timing
//! (scaled by `--speed`), so that the rest of the cell can run against them. The timing is
//! the messages' publish times (their header stamps), not when the recorder received them.
//!
//! Each message is published with a fresh header, as a new sender would. After the last
//! message the publishers stay a while (`hold`), so that a reader that starts late still gets
//! each channel's history.
//!
//! Replay never mixes with a live sender, and never moves an arm unasked:
//! - A channel someone publishes on already is refused: a replayed robot state beside a live
//!   robot side would give motion two arms.
//! - `cell/robot/command` is left out unless asked for by name with `allow_motion`, and is
//!   refused outright in a cell configured for a real UR5 or while `ur-bridge` runs (checked
//!   before every command, as a bridge may start during a long replay).
//! - `cell/scene` and `cell/plan` reach motion, which builds what it is given: while a `motion`
//!   node is alive they too need `allow_motion`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use copycell_transport::channels::{NAMES, PLAN, ROBOT_COMMAND, SCENE};
use copycell_transport::{CellNode, TapError, TransportError, cleanup};

use super::channels::{AnyPublisher, AnyTap, message_type};
use super::recording::{MESSAGE_ENCODING, Recorded, RecordingError, read};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("--only {channel}: not a channel of the cell (they are {})", NAMES.join(", "))]
    UnknownChannel { channel: String },
    #[error("--speed {0}: must lie in [0.001, 1000]")]
    Speed(f64),
    #[error("--hold-s {0}: must lie in [0, 3600]")]
    Hold(f64),
    #[error(
        "{}: {channel} was recorded as {encoding} messages of schema version {recorded:?}; this copycell \
         replays json messages of version {current}", path.display()
    )]
    Version { path: std::path::PathBuf, channel: String, encoding: String, recorded: Option<u32>, current: u32 },
    #[error("{channel}: cannot tell whether someone publishes on it already ({reason}); not replayed")]
    Unknown { channel: String, reason: String },
    #[error(
        "cell/robot/command: ur-bridge is running under this prefix, so a robot may be connected; commands are not replayed"
    )]
    BridgeRunning,
    #[error(
        "{channel}: {publishers} publisher(s) of the cell publish on it already; a replay would mix with them \
         (stop them, or leave the channel out with --only)"
    )]
    Live { channel: String, publishers: usize },
    #[error(
        "cell/robot/command: replayed commands would move the arm; name it in --only and pass \
         --allow-motion to replay them to a simulated robot"
    )]
    CommandsNotAllowed,
    #[error("{channel}: motion runs under this prefix and would build what is replayed; pass --allow-motion to let it")]
    MotionRunning { channel: String },
    #[error("cell/robot/command: never replayed in a cell configured for a real UR5 ([robot] backend = \"ur\")")]
    RealRobot,
}

/// What to replay and how.
#[derive(Clone, Debug)]
pub struct ReplaySettings {
    /// The channels to replay; if empty, all the recording has but `cell/robot/command`.
    pub only: Vec<String>,
    /// Time runs this many times faster than recorded.
    pub speed: f64,
    /// How long the publishers stay after the last message (s).
    pub hold_s: f64,
    /// Replay what moves an arm: `cell/robot/command` (it must also be named in `only`), and
    /// `cell/scene` or `cell/plan` while motion runs.
    pub allow_motion: bool,
    /// The cell drives a real robot: commands are never replayed.
    pub real_robot: bool,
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
    if !(0.001..=1000.0).contains(&settings.speed) {
        return Err(ReplayError::Speed(settings.speed));
    }
    if !(0.0..=3600.0).contains(&settings.hold_s) {
        return Err(ReplayError::Hold(settings.hold_s));
    }
    if let Some(bad) = settings.only.iter().find(|c| !NAMES.contains(&c.as_str())) {
        return Err(ReplayError::UnknownChannel { channel: bad.clone() });
    }
    let commands_named = settings.only.iter().any(|c| c == ROBOT_COMMAND.name);
    if commands_named && settings.real_robot {
        return Err(ReplayError::RealRobot);
    }
    if commands_named && !settings.allow_motion {
        return Err(ReplayError::CommandsNotAllowed);
    }
    let selected = |channel: &str| {
        if settings.only.is_empty() {
            channel != ROBOT_COMMAND.name
        } else {
            settings.only.iter().any(|c| c == channel)
        }
    };
    let mut messages: Vec<Recorded> = read(path)?.into_iter().filter(|m| selected(&m.channel)).collect();
    for m in &messages {
        let Some(t) = message_type(&m.channel) else { continue };
        if m.encoding != MESSAGE_ENCODING || m.schema_version != Some(t.schema_version) {
            return Err(ReplayError::Version {
                path: path.into(),
                channel: m.channel.clone(),
                encoding: m.encoding.clone(),
                recorded: m.schema_version,
                current: t.schema_version,
            });
        }
    }
    // In the order they were first published; a stable sort, so messages stamped alike keep
    // their recorded order. What the recorder got from a channel's history was published
    // before the recording began: it goes out at the start, not as long before as it was sent.
    let start = messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    for m in &mut messages {
        m.publish_time_ns = m.publish_time_ns.max(start);
    }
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
    let alive = |name: &str| cleanup::alive_nodes(node.node().config()).iter().any(|(n, _)| n == name);
    for m in messages {
        if publishers.contains_key(&m.channel) {
            continue;
        }
        if m.channel == ROBOT_COMMAND.name && alive("ur-bridge") {
            return Err(ReplayError::BridgeRunning);
        }
        if (m.channel == SCENE.name || m.channel == PLAN.name) && !settings.allow_motion && alive("motion") {
            return Err(ReplayError::MotionRunning { channel: m.channel.clone() });
        }
        // Checked through a tap, which never creates the channel; only a channel that does
        // not exist yet is known to have no sender.
        match AnyTap::open(node, &m.channel) {
            Some(Ok(tap)) if tap.publishers() > 0 => {
                return Err(ReplayError::Live { channel: m.channel.clone(), publishers: tap.publishers() });
            }
            Some(Err(e @ (TapError::NoRoom { .. } | TapError::Failed { .. }))) => {
                return Err(ReplayError::Unknown { channel: m.channel.clone(), reason: e.to_string() });
            }
            _ => {}
        }
        if let Some(p) = AnyPublisher::open(node, &m.channel) {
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
        let due =
            start + Duration::from_secs_f64(m.publish_time_ns.saturating_sub(first) as f64 / 1e9 / settings.speed);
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
        if m.channel == ROBOT_COMMAND.name && alive("ur-bridge") {
            return Err(ReplayError::BridgeRunning);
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
    let end = Instant::now() + Duration::from_secs_f64(settings.hold_s);
    while Instant::now() < end && !stop() {
        maintain(&mut publishers);
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tools::channels::{AnyMessage, Arrival};
    use crate::tools::recording::Recorder;
    use copycell_messages::{RobotCommandMsg, RobotStateMsg, monotonic_ns, zeroed_box};

    fn settings(only: &[&str]) -> ReplaySettings {
        ReplaySettings {
            only: only.iter().map(|s| s.to_string()).collect(),
            speed: 1.0,
            hold_s: 0.0,
            allow_motion: false,
            real_robot: false,
        }
    }

    #[test]
    fn commands_are_left_out_unless_asked_for_and_never_go_to_a_real_robot() {
        let dir = std::env::temp_dir().join(format!("copycell-replay-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut rec = Recorder::create(&path).unwrap();
        let mut state = zeroed_box::<RobotStateMsg>();
        let mut command = zeroed_box::<RobotCommandMsg>();
        for (k, stamp) in [3_000u64, 1_000, 2_000].into_iter().enumerate() {
            state.header.schema_version = 2;
            state.header.stamp_ns = monotonic_ns() - stamp * 1_000_000;
            state.header.sequence = k as u64 + 1;
            let arrival = |m| Arrival {
                channel: "",
                message: m,
                received_ns: monotonic_ns(),
                from_history: false,
                latency_ns: None,
            };
            rec.write(&Arrival { channel: "cell/robot/state", ..arrival(AnyMessage::State(&state)) }).unwrap();
            command.header.schema_version = 1;
            rec.write(&Arrival { channel: "cell/robot/command", ..arrival(AnyMessage::Command(&command)) }).unwrap();
        }
        rec.finish().unwrap();

        let all = select(&path, &settings(&[])).unwrap();
        assert!(all.iter().all(|m| m.channel == "cell/robot/state"), "commands only when asked for");
        // In publish order; the first (from before the recording began) at the start.
        let times: Vec<u64> = all.iter().map(|m| m.publish_time_ns).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
        assert!(matches!(select(&path, &settings(&["cell/robot/command"])), Err(ReplayError::CommandsNotAllowed)));
        let mut allowed = settings(&["cell/robot/command"]);
        allowed.allow_motion = true;
        assert_eq!(select(&path, &allowed).unwrap().len(), 3);
        allowed.real_robot = true;
        assert!(matches!(select(&path, &allowed), Err(ReplayError::RealRobot)));
        assert!(matches!(select(&path, &settings(&["cell/nothing"])), Err(ReplayError::UnknownChannel { .. })));
        for speed in [0.0, -1.0, f64::NAN, 1e-300, 1e9] {
            let s = ReplaySettings { speed, ..settings(&[]) };
            assert!(matches!(select(&path, &s), Err(ReplayError::Speed(_))), "{speed}");
        }
        let s = ReplaySettings { hold_s: f64::NAN, ..settings(&[]) };
        assert!(matches!(select(&path, &s), Err(ReplayError::Hold(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

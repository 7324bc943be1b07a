//! Recordings of the cell's channels in MCAP, the format Foxglove and rosbag2 read.
//!
//! Each channel is an MCAP channel of the same name whose messages are the JSON form of the
//! cell's messages (`copycell_messages::json`), with the message type's JSON schema. A
//! message's log time is when the recorder received it and its publish time is its header
//! stamp, both in ns since the Unix epoch. Its header (sequence number, sender epoch) is kept
//! in the JSON, so [`check`] can tell from the sequence numbers whether any message was lost.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use copycell_messages::{Header, monotonic_ns};

use super::channels::{Arrival, message_type};
use super::mcap_read;

/// The profile written into recordings' headers.
pub const PROFILE: &str = "copycell";
/// The message and schema encodings.
pub const MESSAGE_ENCODING: &str = "json";
pub const SCHEMA_ENCODING: &str = "jsonschema";

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: cannot write the recording: {source}", path.display())]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("{}: not a readable MCAP file: {source}", path.display())]
    Malformed { path: PathBuf, source: super::mcap_read::McapReadError },
    #[error("{}: message {index} on {channel}: {reason}", path.display())]
    Message { path: PathBuf, index: usize, channel: String, reason: String },
    #[error("{channel}: not a channel of the cell")]
    UnknownChannel { channel: String },
}

/// Converts `CLOCK_MONOTONIC` stamps (the headers' clock) to Unix time.
#[derive(Clone, Copy, Debug)]
pub struct WallClock {
    offset_ns: i128,
}

impl WallClock {
    pub fn now() -> WallClock {
        let unix = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i128);
        WallClock { offset_ns: unix - i128::from(monotonic_ns()) }
    }

    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }
}

/// Whether a JSON value holds a `null` anywhere (how serde_json writes NaN and infinity).
fn holds_null(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => true,
        serde_json::Value::Array(a) => a.iter().any(holds_null),
        serde_json::Value::Object(o) => o.values().any(holds_null),
        _ => false,
    }
}

/// Writes a recording, one channel at a time as messages arrive.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<&'static str, u16>,
    clock: WallClock,
    counts: BTreeMap<&'static str, u64>,
    non_finite: BTreeMap<&'static str, u64>,
}

impl Recorder {
    /// Creates the recording `path`; an existing file is never overwritten.
    pub fn create(path: &Path) -> Result<Recorder, RecordingError> {
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|source| RecordingError::Io { path: path.into(), source })?;
        let writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(None)
            .create(BufWriter::new(file))
            .map_err(|source| RecordingError::Mcap { path: path.into(), source })?;
        Ok(Recorder {
            path: path.into(),
            writer,
            channels: HashMap::new(),
            clock: WallClock::now(),
            counts: BTreeMap::new(),
            non_finite: BTreeMap::new(),
        })
    }

    fn mcap_error(&self) -> impl FnOnce(mcap::McapError) -> RecordingError + '_ {
        |source| RecordingError::Mcap { path: self.path.clone(), source }
    }

    /// The MCAP channel of `name`, added (with its schema) on first use.
    fn channel(&mut self, name: &'static str) -> Result<u16, RecordingError> {
        if let Some(id) = self.channels.get(name) {
            return Ok(*id);
        }
        let t = message_type(name).ok_or_else(|| RecordingError::UnknownChannel { channel: name.into() })?;
        let schema = self
            .writer
            .add_schema(&format!("copycell.{}", t.type_name), SCHEMA_ENCODING, &t.json_schema)
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
        let metadata = BTreeMap::from([
            ("schema_version".to_string(), t.schema_version.to_string()),
            ("type".to_string(), format!("copycell::{}", t.type_name)),
        ]);
        let id = self
            .writer
            .add_channel(schema, name, MESSAGE_ENCODING, &metadata)
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
        self.channels.insert(name, id);
        Ok(id)
    }

    /// Writes one message a tap received.
    pub fn write(&mut self, arrival: &Arrival<'_>) -> Result<(), RecordingError> {
        let channel_id = self.channel(arrival.channel)?;
        let header = arrival.message.header();
        let record = mcap::records::MessageHeader {
            channel_id,
            // MCAP's sequence is 32 bits; the full one is in the message's header.
            sequence: header.sequence as u32,
            log_time: self.clock.unix_ns(arrival.received_ns),
            publish_time: self.clock.unix_ns(header.stamp_ns),
        };
        let data = arrival.message.to_json();
        // JSON has no NaN or infinity: serde_json writes them as `null`, the one place a
        // message's JSON form holds one. Such a message is recorded, counted and said; it
        // does not read back (replay refuses it).
        if serde_json::from_slice::<serde_json::Value>(&data).map_or(true, |v| holds_null(&v)) {
            *self.non_finite.entry(arrival.channel).or_default() += 1;
        }
        self.writer.write_to_known_channel(&record, &data).map_err(self.mcap_error())?;
        *self.counts.entry(arrival.channel).or_default() += 1;
        Ok(())
    }

    /// Messages written so far, per channel.
    pub fn counts(&self) -> &BTreeMap<&'static str, u64> {
        &self.counts
    }

    /// Messages that held a NaN or an infinity (written as `null`), per channel.
    pub fn non_finite(&self) -> &BTreeMap<&'static str, u64> {
        &self.non_finite
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<BTreeMap<&'static str, u64>, RecordingError> {
        self.writer.finish().map_err(self.mcap_error())?;
        Ok(self.counts)
    }
}

/// One recorded message.
#[derive(Clone, Debug)]
pub struct Recorded {
    pub channel: String,
    /// The channel's message encoding and the recorded schema version (its metadata).
    pub encoding: String,
    pub schema_version: Option<u32>,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub json: Vec<u8>,
}

/// Reads every message of a recording, in file order.
pub fn read(path: &Path) -> Result<Vec<Recorded>, RecordingError> {
    let bytes = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.into(), source })?;
    parse(path, &bytes)
}

/// The messages of a recording's bytes (`path` names it in errors), read by
/// [`super::mcap_read`], which checks every length before it allocates.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Vec<Recorded>, RecordingError> {
    let mut out = Vec::new();
    mcap_read::messages(bytes, |m| {
        out.push(Recorded {
            channel: m.channel.topic.clone(),
            encoding: m.channel.message_encoding.clone(),
            schema_version: m.channel.metadata.get("schema_version").and_then(|v| v.parse().ok()),
            log_time_ns: m.log_time,
            publish_time_ns: m.publish_time,
            json: m.data.to_vec(),
        })
    })
    .map_err(|source| RecordingError::Malformed { path: path.into(), source })?;
    Ok(out)
}

/// The header of a recorded message, read from its JSON form.
pub fn header_of(path: &Path, index: usize, m: &Recorded) -> Result<Header, RecordingError> {
    #[derive(serde::Deserialize)]
    struct HeaderOnly {
        header: Header,
    }
    serde_json::from_slice::<HeaderOnly>(&m.json).map(|h| h.header).map_err(|e| RecordingError::Message {
        path: path.into(),
        index,
        channel: m.channel.clone(),
        reason: format!("no readable header: {e}"),
    })
}

/// What [`check`] found on one channel.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelCheck {
    pub messages: u64,
    /// Distinct senders (sender epochs: a restarted sender is a new one).
    pub senders: usize,
    /// Messages missing between the first and the last of each sender.
    pub lost: u64,
    /// Messages whose sequence number did not go up (repeated or out of order).
    pub out_of_order: u64,
}

/// Checks from the sequence numbers that no message was lost: per channel and sender, the
/// recorded sequence numbers must run without gaps.
pub fn check(path: &Path) -> Result<BTreeMap<String, ChannelCheck>, RecordingError> {
    check_messages(path, &read(path)?)
}

/// [`check`] on messages read already.
pub fn check_messages(path: &Path, messages: &[Recorded]) -> Result<BTreeMap<String, ChannelCheck>, RecordingError> {
    let mut last: HashMap<(String, u64), u64> = HashMap::new();
    let mut report: BTreeMap<String, ChannelCheck> = BTreeMap::new();
    for (index, m) in messages.iter().enumerate() {
        let h = header_of(path, index, m)?;
        let entry = report.entry(m.channel.clone()).or_default();
        entry.messages += 1;
        match last.insert((m.channel.clone(), h.sender_epoch_ns), h.sequence) {
            None => entry.senders += 1,
            Some(prev) if h.sequence > prev => entry.lost += h.sequence - prev - 1,
            Some(prev) => {
                entry.out_of_order += 1;
                last.insert((m.channel.clone(), h.sender_epoch_ns), prev.max(h.sequence));
            }
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tools::channels::AnyMessage;
    use copycell_messages::{ExecutionMsg, RobotStateMsg, zeroed_box};

    fn state(sequence: u64, epoch: u64) -> Box<RobotStateMsg> {
        let mut m = zeroed_box::<RobotStateMsg>();
        m.header =
            Header { schema_version: 2, reserved: 0, sequence, stamp_ns: 1_000 + sequence, sender_epoch_ns: epoch };
        m.q[2] = sequence as f64 * 0.01;
        m
    }

    fn arrival<'a>(channel: &'static str, message: AnyMessage<'a>) -> Arrival<'a> {
        Arrival { channel, message, received_ns: monotonic_ns(), from_history: false, latency_ns: None }
    }

    #[test]
    fn a_recording_reads_back_and_its_check_finds_every_gap() {
        let dir = std::env::temp_dir().join(format!("copycell-recording-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut rec = Recorder::create(&path).unwrap();
        // Sender 7 loses 3 and 6..=7; sender 8 (a restart) starts over at 1.
        let states: Vec<_> =
            [(1, 7), (2, 7), (4, 7), (5, 7), (8, 7), (1, 8), (2, 8)].into_iter().map(|(s, e)| state(s, e)).collect();
        for s in &states {
            rec.write(&arrival("cell/robot/state", AnyMessage::State(s))).unwrap();
        }
        let e = zeroed_box::<ExecutionMsg>();
        rec.write(&arrival("cell/execution", AnyMessage::Execution(&e))).unwrap();
        let mut bad = state(9, 7);
        bad.qd[1] = f64::NAN;
        rec.write(&arrival("cell/robot/state", AnyMessage::State(&bad))).unwrap();
        assert_eq!(rec.non_finite()["cell/robot/state"], 1);
        let counts = rec.finish().unwrap();
        assert!(Recorder::create(&path).is_err(), "an existing recording is never overwritten");
        assert_eq!(counts["cell/robot/state"], 8);

        let back = read(&path).unwrap();
        assert_eq!(back.len(), 9);
        assert_eq!((back[0].encoding.as_str(), back[0].schema_version), ("json", Some(2)));
        assert_eq!(back[2].channel, "cell/robot/state");
        let m = copycell_messages::json::from_json::<RobotStateMsg>(&back[2].json).unwrap();
        assert_eq!((m.header.sequence, m.q[2]), (4, 0.04));
        let report = check(&path).unwrap();
        let s = &report["cell/robot/state"];
        assert_eq!((s.messages, s.senders, s.lost, s.out_of_order), (8, 2, 3, 0));
        assert_eq!(report["cell/execution"].lost, 0);

        std::fs::write(&path, b"not mcap").unwrap();
        let e = check(&path).unwrap_err();
        assert!(e.to_string().contains("run.mcap: not a readable MCAP file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_record_length_past_the_end_is_refused_not_overflowed() {
        // The `recordings` fuzz target's first crash of `mcap::MessageStream`: the magic, then
        // a record of opcode 0xff claiming u64::MAX bytes.
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.extend([0xff; 26]);
        let e = parse(Path::new("crash.mcap"), &bytes).unwrap_err();
        assert!(e.to_string().starts_with("crash.mcap: not a readable MCAP file"), "{e}");
    }

    proptest::proptest! {
        /// A recording changed or cut anywhere is refused with its name, or reads (and checks).
        #[test]
        fn a_damaged_recording_is_refused_or_read(at in 0usize..100_000, byte in 0u8..=255, cut in proptest::bool::ANY) {
            let dir = std::env::temp_dir().join(format!("copycell-damaged-{}-{at}-{byte}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("run.mcap");
            let mut rec = Recorder::create(&path).unwrap();
            for s in 1..20 {
                rec.write(&arrival("cell/robot/state", AnyMessage::State(&state(s, 3)))).unwrap();
            }
            rec.finish().unwrap();
            let mut bytes = std::fs::read(&path).unwrap();
            std::fs::remove_dir_all(&dir).unwrap();
            let at = at % bytes.len();
            if cut { bytes.truncate(at) } else { bytes[at] = byte }
            match parse(&path, &bytes) {
                Ok(messages) => drop(check_messages(&path, &messages)),
                Err(e) => proptest::prop_assert!(e.to_string().contains("run.mcap"), "{e}"),
            }
        }
    }
}

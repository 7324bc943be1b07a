//! Reads the messages of an MCAP file by hand, every length checked against the bytes that
//! are there before anything is allocated.
//!
//! Recordings are written with the `mcap` crate, but its reader trusts the lengths a file
//! claims: the `recordings` fuzz target made it overflow on a record length and try to
//! allocate 4 GB for a string. The few records a replay needs are simple (MCAP spec,
//! <https://mcap.dev/spec>): a magic, then `opcode u8, length u64, body` records; a chunk
//! holds more records. Channels and messages are read; every other record is skipped.

use std::collections::{BTreeMap, HashMap};

/// The magic that starts (and ends) an MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

const OP_FOOTER: u8 = 0x02;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;

/// A channel record.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelRecord {
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// A message record, with its channel.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageRecord<'a> {
    pub channel: &'a ChannelRecord,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// Why the bytes are not an MCAP file this reader can read, and where.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("at byte {at}: {reason}")]
pub struct McapReadError {
    pub at: usize,
    pub reason: String,
}

/// A cursor over a byte slice that never reads past its end.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where `data` starts in the file, for errors.
    base: usize,
}

impl<'a> Bytes<'a> {
    fn fail(&self, reason: impl Into<String>) -> McapReadError {
        McapReadError { at: self.base + self.pos, reason: reason.into() }
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], McapReadError> {
        let left = self.data.len() - self.pos;
        match usize::try_from(n) {
            Ok(n) if n <= left => {
                let out = &self.data[self.pos..self.pos + n];
                self.pos += n;
                Ok(out)
            }
            _ => Err(self.fail(format!("{what} claims {n} bytes, only {left} remain"))),
        }
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], McapReadError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N as u64, what)?);
        Ok(out)
    }

    fn u16(&mut self, what: &str) -> Result<u16, McapReadError> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u32(&mut self, what: &str) -> Result<u32, McapReadError> {
        self.array(what).map(u32::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64, McapReadError> {
        self.array(what).map(u64::from_le_bytes)
    }

    fn string(&mut self, what: &str) -> Result<String, McapReadError> {
        let len = self.u32(what)?;
        let at = self.pos;
        let bytes = self.take(u64::from(len), what)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| McapReadError { at: self.base + at, reason: format!("{what} is not UTF-8") })
    }

    fn done(&self) -> bool {
        self.pos == self.data.len()
    }
}

/// Calls `on_message` for every message of the file, in file order.
pub fn messages(file: &[u8], mut on_message: impl FnMut(MessageRecord<'_>)) -> Result<(), McapReadError> {
    let mut top = Bytes { data: file, pos: 0, base: 0 };
    if top.take(8, "the magic").ok() != Some(MAGIC.as_slice()) {
        return Err(McapReadError { at: 0, reason: "no MCAP magic".into() });
    }
    let mut channels: HashMap<u16, ChannelRecord> = HashMap::new();
    while !top.done() {
        let (opcode, mut body) = record(&mut top)?;
        match opcode {
            OP_FOOTER => return Ok(()),
            OP_CHUNK => {
                body.take(8 + 8 + 8 + 4, "the chunk's times, size and CRC")?;
                let compression = body.string("the chunk's compression")?;
                if !compression.is_empty() {
                    return Err(body.fail(format!(
                        "a chunk compressed with {compression} (copycell reads uncompressed recordings)"
                    )));
                }
                let len = body.u64("the chunk's records length")?;
                let base = body.base + body.pos;
                let mut inner = Bytes { data: body.take(len, "the chunk's records")?, pos: 0, base };
                while !inner.done() {
                    let (opcode, body) = record(&mut inner)?;
                    take(opcode, body, &mut channels, &mut on_message)?;
                }
            }
            _ => take(opcode, body, &mut channels, &mut on_message)?,
        }
    }
    Err(top.fail("the file ends without a footer (cut short?)"))
}

/// The next record: its opcode and body.
fn record<'a>(bytes: &mut Bytes<'a>) -> Result<(u8, Bytes<'a>), McapReadError> {
    let [opcode] = bytes.array::<1>("a record's opcode")?;
    let len = bytes.u64("a record's length")?;
    let base = bytes.base + bytes.pos;
    let body = bytes.take(len, &format!("a record of opcode {opcode:#04x}"))?;
    Ok((opcode, Bytes { data: body, pos: 0, base }))
}

/// Reads a channel or message record; skips any other.
fn take(
    opcode: u8,
    mut body: Bytes<'_>,
    channels: &mut HashMap<u16, ChannelRecord>,
    on_message: &mut impl FnMut(MessageRecord<'_>),
) -> Result<(), McapReadError> {
    match opcode {
        OP_CHANNEL => {
            let id = body.u16("the channel id")?;
            body.u16("the channel's schema id")?;
            let topic = body.string("the channel topic")?;
            let message_encoding = body.string("the channel's message encoding")?;
            let len = body.u32("the channel's metadata length")?;
            let base = body.base + body.pos;
            let mut map = Bytes { data: body.take(u64::from(len), "the channel's metadata")?, pos: 0, base };
            let mut metadata = BTreeMap::new();
            while !map.done() {
                let key = map.string("a metadata key")?;
                let value = map.string("a metadata value")?;
                metadata.insert(key, value);
            }
            channels.insert(id, ChannelRecord { topic, message_encoding, metadata });
        }
        OP_MESSAGE => {
            let id = body.u16("the message's channel id")?;
            let sequence = body.u32("the message's sequence")?;
            let log_time = body.u64("the message's log time")?;
            let publish_time = body.u64("the message's publish time")?;
            let channel = channels
                .get(&id)
                .ok_or_else(|| body.fail(format!("a message on channel id {id}, which no channel record has")))?;
            let data = &body.data[body.pos..];
            on_message(MessageRecord { channel, sequence, log_time, publish_time, data });
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_past_the_end_are_refused_before_anything_is_allocated() {
        let mut file = MAGIC.to_vec();
        file.push(0xff);
        file.extend(u64::MAX.to_le_bytes());
        let e = messages(&file, |_| {}).unwrap_err();
        assert_eq!(e.at, 17);
        assert!(e.reason.contains("claims 18446744073709551615 bytes, only 0 remain"), "{e}");
        // A channel whose topic claims 4 GB.
        let mut file = MAGIC.to_vec();
        let mut body = vec![1, 0, 0, 0];
        body.extend(u32::MAX.to_le_bytes());
        file.push(OP_CHANNEL);
        file.extend((body.len() as u64).to_le_bytes());
        file.extend(&body);
        let e = messages(&file, |_| {}).unwrap_err();
        assert!(e.reason.contains("the channel topic claims 4294967295 bytes, only 0 remain"), "{e}");
        assert!(messages(b"not mcap", |_| {}).is_err());
        assert!(messages(MAGIC, |_| {}).unwrap_err().reason.contains("without a footer"));
    }
}

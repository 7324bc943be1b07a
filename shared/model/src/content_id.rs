//! Content ids: the same content always gets the same id, in every process and run.
//!
//! Scenes and plans are named by a hash of their canonical JSON form, so a restarted
//! perception republishes the same scene id and a restarted planner the same plan id.

use std::fmt;

use serde::Serialize;
use sha2::{Digest, Sha256};

/// The first 64 bits of the SHA-256 of a value's canonical JSON. Never 0 (0 means "none"
/// in messages).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ContentId(pub u64);

impl ContentId {
    pub fn of<T: Serialize>(value: &T) -> ContentId {
        // Serialising plain data structures to a Vec cannot fail.
        let bytes = serde_json::to_vec(value).unwrap_or_default();
        let digest = Sha256::digest(&bytes);
        let mut first = [0u8; 8];
        first.copy_from_slice(&digest[..8]);
        ContentId(u64::from_be_bytes(first).max(1))
    }

    /// Parses the 16-hex-digit form written by `Display`.
    pub fn parse(text: &str) -> Option<ContentId> {
        if text.len() != 16 {
            return None;
        }
        u64::from_str_radix(text, 16).ok().filter(|v| *v != 0).map(ContentId)
    }
}

impl fmt::Display for ContentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_and_parseable() {
        let a = ContentId::of(&("arch", 5));
        assert_eq!(a, ContentId::of(&("arch", 5)));
        assert_ne!(a, ContentId::of(&("arch", 6)));
        assert_eq!(ContentId::parse(&a.to_string()), Some(a));
        assert_eq!(ContentId::parse("xyz"), None);
        // Pinned (SHA-256 of the JSON `"copycell"`, computed independently): ids must not
        // change between releases, or a restart after an upgrade would replan.
        assert_eq!(ContentId::of(&"copycell").to_string(), "a0a95e4321f0c7ee");
    }
}

//! Names of primitive types and primitive ids: short, printable, and stored inline.
//!
//! A [`Name`] holds up to 31 bytes of printable ASCII (no spaces or quotes) without a heap
//! allocation, and is `Copy`. Scenes and plans are full of them, and a message of 64 steps
//! converts to a plan without allocating a string per id.

use std::fmt;
use std::ops::Deref;

/// A type name (`brick-80`, `obj_000007`) or a primitive id (`L3`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Name {
    len: u8,
    bytes: [u8; Name::MAX],
}

impl Name {
    /// The longest name, in bytes.
    pub const MAX: usize = 31;

    /// Checks and stores `text`: 1 to 31 bytes of printable ASCII, no spaces, quotes or
    /// backslashes.
    pub fn new(text: &str) -> Result<Name, String> {
        Name::from_bytes(text.as_bytes()).map_err(|_| match check_chars(text) {
            Err(e) => e,
            Ok(()) => format!("`{text}` is {} bytes long, more than the {} allowed", text.len(), Name::MAX),
        })
    }

    /// The fast path, for names read back from messages: one pass over the bytes.
    pub fn from_bytes(text: &[u8]) -> Result<Name, InvalidName> {
        if text.is_empty() || text.len() > Name::MAX || !text.iter().fold(true, |ok, b| ok & is_name_byte(*b)) {
            return Err(InvalidName);
        }
        let mut bytes = [0; Name::MAX];
        bytes[..text.len()].copy_from_slice(text);
        Ok(Name { len: text.len() as u8, bytes })
    }

    pub fn as_str(&self) -> &str {
        // Only ASCII is ever stored.
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or_default()
    }
}

/// A name was empty, too long, or held a byte that is not printable ASCII (or a quote).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InvalidName;

fn is_name_byte(b: u8) -> bool {
    b.is_ascii_graphic() && b != b'"' && b != b'\\'
}

/// Non-empty printable ASCII without spaces, quotes or backslashes.
pub fn check_chars(text: &str) -> Result<(), String> {
    if text.is_empty() {
        return Err("is empty".into());
    }
    match text.chars().find(|c| !c.is_ascii_graphic() || *c == '"' || *c == '\\') {
        Some(c) => {
            Err(format!("`{}` contains {c:?}; use printable ASCII without spaces or quotes", text.escape_debug()))
        }
        None => Ok(()),
    }
}

impl Deref for Name {
    type Target = str;
    fn deref(&self) -> &str {
        self.as_str()
    }
}

impl AsRef<str> for Name {
    fn as_ref(&self) -> &str {
        self.as_str()
    }
}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<&str> for Name {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl std::str::FromStr for Name {
    type Err = String;
    fn from_str(s: &str) -> Result<Name, String> {
        Name::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_names_and_refuses_the_rest() {
        let n = Name::new("brick-80").unwrap();
        assert_eq!(n, "brick-80");
        assert_eq!(n.to_string(), "brick-80");
        assert_eq!(format!("{n:?}"), "\"brick-80\"");
        assert!(Name::new(&"x".repeat(31)).is_ok());
        assert!(Name::new(&"x".repeat(32)).unwrap_err().contains("32 bytes"));
        for bad in ["", "has space", "quo\"te", "back\\slash", "tab\t", "é"] {
            assert!(Name::new(bad).is_err(), "{bad}");
        }
        assert!(Name::new("L2") < Name::new("L3"));
    }
}

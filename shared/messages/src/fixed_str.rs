//! Fixed-capacity strings for messages: zero-padded bytes, no allocation.

use bytemuck::Zeroable;
use iceoryx2::prelude::ZeroCopySend;

use copycell_model::Name;

use crate::MessageError;

/// Up to `N` bytes of UTF-8, zero-padded; the text ends at the first zero byte.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend, Zeroable)]
#[repr(C)]
pub struct FixedStr<const N: usize> {
    bytes: [u8; N],
}

impl<const N: usize> FixedStr<N> {
    /// Stores `value` exactly, or fails if it is too long or holds a zero byte. `what`
    /// names the field in the error; it is only called on failure.
    pub fn set(&mut self, value: &str, what: impl FnOnce() -> String) -> Result<(), MessageError> {
        if value.len() > N {
            return Err(MessageError::TooLong { what: what(), value: value.into(), len: value.len(), max: N });
        }
        if value.bytes().any(|b| b == 0) {
            return Err(MessageError::invalid(what(), "text holds a NUL byte"));
        }
        self.bytes = [0; N];
        self.bytes[..value.len()].copy_from_slice(value.as_bytes());
        Ok(())
    }

    /// Stores a [`Name`] (always printable ASCII, never longer than 31 bytes) into a
    /// zeroed slot of at least 32 bytes: a copy, nothing to check.
    pub fn set_name(&mut self, name: &Name) {
        let bytes = name.as_bytes();
        self.bytes[..bytes.len()].copy_from_slice(bytes);
    }

    /// Stores as much of `value` as fits, cut at a character boundary (for free text).
    pub fn set_truncated(&mut self, value: &str) {
        let mut end = value.len().min(N);
        while !value.is_char_boundary(end) {
            end -= 1;
        }
        let cut = value[..end].split('\0').next().unwrap_or("");
        self.bytes = [0; N];
        self.bytes[..cut.len()].copy_from_slice(cut.as_bytes());
    }

    pub fn from_str_truncated(value: &str) -> Self {
        let mut s = Self::zeroed();
        s.set_truncated(value);
        s
    }

    /// The stored text; fails on bytes that are not UTF-8 (`what` names the field).
    pub fn get(&self, what: impl FnOnce() -> String) -> Result<&str, MessageError> {
        let len = self.bytes.iter().position(|b| *b == 0).unwrap_or(N);
        std::str::from_utf8(&self.bytes[..len]).map_err(|_| MessageError::invalid(what(), "text is not UTF-8"))
    }

    /// The stored text as a [`Name`] (no allocation).
    pub fn name(&self, what: impl FnOnce() -> String) -> Result<Name, MessageError> {
        let len = self.bytes.iter().position(|b| *b == 0).unwrap_or(N);
        Name::from_bytes(&self.bytes[..len]).map_err(|_| {
            let reason = Name::new(&String::from_utf8_lossy(&self.bytes[..len])).err().unwrap_or_default();
            MessageError::invalid(what(), reason)
        })
    }

    /// The stored text as an owned string.
    pub fn to_string(&self, what: impl FnOnce() -> String) -> Result<String, MessageError> {
        self.get(what).map(str::to_owned)
    }

    /// The stored text, with invalid bytes replaced (for logs and tools).
    pub fn lossy(&self) -> String {
        let len = self.bytes.iter().position(|b| *b == 0).unwrap_or(N);
        String::from_utf8_lossy(&self.bytes[..len]).into_owned()
    }
}

// SAFETY: a `FixedStr` is `#[repr(C)]` around `[u8; N]`: no padding, and any bytes are a
// valid value (text is checked when it is read).
unsafe impl<const N: usize> bytemuck::Pod for FixedStr<N> {}

/// The JSON form: the text, or (for bytes that are not UTF-8 text followed by zeros) the
/// `N` raw bytes, so that reading it back gives the same bytes.
impl<const N: usize> serde::Serialize for FixedStr<N> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let len = self.bytes.iter().position(|b| *b == 0).unwrap_or(N);
        match std::str::from_utf8(&self.bytes[..len]) {
            Ok(text) if self.bytes[len..].iter().all(|b| *b == 0) => serializer.serialize_str(text),
            _ => self.bytes.as_slice().serialize(serializer),
        }
    }
}

impl<'de, const N: usize> serde::Deserialize<'de> for FixedStr<N> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Form {
            Text(String),
            Bytes(Vec<u8>),
        }
        let mut s = Self::zeroed();
        match Form::deserialize(deserializer)? {
            Form::Text(text) => s.set(&text, || "text".into()).map_err(serde::de::Error::custom)?,
            Form::Bytes(bytes) if bytes.len() == N => s.bytes.copy_from_slice(&bytes),
            Form::Bytes(bytes) => {
                return Err(serde::de::Error::custom(format!("{} raw bytes, not {N}", bytes.len())));
            }
        }
        Ok(s)
    }
}

impl<const N: usize> schemars::JsonSchema for FixedStr<N> {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        format!("FixedStr{N}").into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": format!("up to {N} bytes of UTF-8 text; or, for bytes that are not text, all {N} of them"),
            "anyOf": [
                { "type": "string", "maxLength": N },
                { "type": "array", "items": { "type": "integer", "minimum": 0, "maximum": 255 }, "minItems": N, "maxItems": N }
            ]
        })
    }
}

impl<const N: usize> core::fmt::Debug for FixedStr<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.lossy())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stores_exactly_or_refuses() {
        let mut s = FixedStr::<8>::zeroed();
        let id = || "id".to_owned();
        s.set("L12", id).unwrap();
        assert_eq!(s.get(id).unwrap(), "L12");
        s.set("12345678", id).unwrap();
        assert_eq!(s.get(id).unwrap(), "12345678");
        assert!(matches!(s.set("123456789", id), Err(MessageError::TooLong { .. })));
        assert!(s.set("a\0b", id).is_err());
    }

    #[test]
    fn truncates_free_text_at_char_boundaries() {
        let s = FixedStr::<4>::from_str_truncated("aé€x");
        assert_eq!(s.get(|| "t".into()).unwrap(), "aé");
        let bad = FixedStr::<2> { bytes: [0xff, 0xfe] };
        assert!(bad.get(|| "t".into()).is_err());
        assert_eq!(bad.lossy(), "\u{fffd}\u{fffd}");
    }
}

//! RTDE framing: a package is `u16 size` (big-endian, counting the 3 header bytes), `u8 type`,
//! then the payload. [`Framer`] cuts packages out of a byte stream and refuses, without
//! panicking or allocating beyond one package, anything whose size field lies.

/// The largest package the protocol can frame (its size field is a u16).
pub const MAX_PACKAGE: usize = u16::MAX as usize;

const HEADER: usize = 3;

/// The package types of protocol version 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum PackageType {
    RequestProtocolVersion = b'V',
    GetUrcontrolVersion = b'v',
    TextMessage = b'M',
    DataPackage = b'U',
    SetupOutputs = b'O',
    SetupInputs = b'I',
    Start = b'S',
    Pause = b'P',
}

impl PackageType {
    pub const ALL: [PackageType; 8] = [
        PackageType::RequestProtocolVersion,
        PackageType::GetUrcontrolVersion,
        PackageType::TextMessage,
        PackageType::DataPackage,
        PackageType::SetupOutputs,
        PackageType::SetupInputs,
        PackageType::Start,
        PackageType::Pause,
    ];

    pub fn from_u8(v: u8) -> Option<PackageType> {
        PackageType::ALL.into_iter().find(|t| *t as u8 == v)
    }
}

/// Why bytes are not an RTDE package.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("a package's size field says {0} bytes, fewer than its own 3-byte header")]
    SizeTooSmall(usize),
    #[error("unknown package type {0:#04x}")]
    UnknownType(u8),
    #[error("a {what} payload of {len} bytes does not fit one package")]
    TooLong { what: &'static str, len: usize },
}

/// One package: its type and payload.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Package {
    pub kind: PackageType,
    pub payload: Vec<u8>,
}

impl Package {
    /// The package on the wire.
    pub fn encode(&self) -> Result<Vec<u8>, FrameError> {
        let size = HEADER + self.payload.len();
        if size > MAX_PACKAGE {
            return Err(FrameError::TooLong { what: "package", len: self.payload.len() });
        }
        let mut out = Vec::with_capacity(size);
        out.extend_from_slice(&(size as u16).to_be_bytes());
        out.push(self.kind as u8);
        out.extend_from_slice(&self.payload);
        Ok(out)
    }
}

/// Cuts packages out of a byte stream as it arrives.
#[derive(Debug, Default)]
pub struct Framer {
    buffer: Vec<u8>,
}

impl Framer {
    /// Adds bytes received.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// The next whole package, `Ok(None)` until one has arrived, or why the stream is not
    /// RTDE (the connection should then be closed: nothing after it can be trusted).
    pub fn next_package(&mut self) -> Result<Option<Package>, FrameError> {
        if self.buffer.len() < HEADER {
            return Ok(None);
        }
        let size = usize::from(u16::from_be_bytes([self.buffer[0], self.buffer[1]]));
        if size < HEADER {
            return Err(FrameError::SizeTooSmall(size));
        }
        let kind = PackageType::from_u8(self.buffer[2]).ok_or(FrameError::UnknownType(self.buffer[2]))?;
        if self.buffer.len() < size {
            return Ok(None);
        }
        let payload = self.buffer[HEADER..size].to_vec();
        self.buffer.drain(..size);
        Ok(Some(Package { kind, payload }))
    }

    /// Bytes held that do not make a whole package yet (at most one package's worth, plus
    /// what the last read brought).
    pub fn pending(&self) -> usize {
        self.buffer.len()
    }
}

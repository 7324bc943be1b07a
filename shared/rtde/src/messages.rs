//! The RTDE v2 messages, typed, in both directions: what a client (`ur-bridge`) sends and what
//! a controller (a UR, or `mock-ur`) answers. Each decodes from a [`Package`] with its exact
//! payload size, and anything else is an error that names the package.

use crate::package::{FrameError, Package, PackageType};

/// The longest list of field names one setup may carry (bytes).
pub const MAX_NAMES_BYTES: usize = 2048;

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("{kind:?}: a payload of {len} bytes, {expected}")]
    Size { kind: PackageType, len: usize, expected: &'static str },
    #[error("{kind:?}: {reason}")]
    Malformed { kind: PackageType, reason: String },
    #[error("a {0:?} package is not one this side receives")]
    Unexpected(PackageType),
    #[error(transparent)]
    Frame(#[from] FrameError),
}

/// A text message (`M`), either way.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TextMessage {
    pub message: String,
    pub source: String,
    /// 0 exception, 1 error, 2 warning, 3 info.
    pub level: u8,
}

/// What a client sends.
#[derive(Clone, Debug, PartialEq)]
pub enum ToController {
    RequestProtocolVersion(u16),
    GetUrcontrolVersion,
    SetupOutputs {
        frequency: f64,
        names: Vec<String>,
    },
    SetupInputs {
        names: Vec<String>,
    },
    Start,
    Pause,
    /// An input data package: its recipe id and the encoded fields.
    Data {
        recipe: u8,
        fields: Vec<u8>,
    },
    Text(TextMessage),
}

/// What a controller answers.
#[derive(Clone, Debug, PartialEq)]
pub enum FromController {
    ProtocolVersionAccepted(bool),
    UrcontrolVersion {
        major: u32,
        minor: u32,
        bugfix: u32,
        build: u32,
    },
    /// The recipe id and, per requested name, its type or `NOT_FOUND`.
    OutputsSetup {
        recipe: u8,
        types: Vec<String>,
    },
    /// The recipe id and, per name, its type, `IN_USE` or `NOT_FOUND`.
    InputsSetup {
        recipe: u8,
        types: Vec<String>,
    },
    Started(bool),
    Paused(bool),
    Data {
        recipe: u8,
        fields: Vec<u8>,
    },
    Text(TextMessage),
}

fn names_payload(names: &[String]) -> Result<Vec<u8>, FrameError> {
    let joined = names.join(",");
    if joined.len() > MAX_NAMES_BYTES {
        return Err(FrameError::TooLong { what: "field-name list", len: joined.len() });
    }
    Ok(joined.into_bytes())
}

/// Comma-separated names; a trailing comma is allowed, an empty name is not.
fn parse_names(kind: PackageType, bytes: &[u8]) -> Result<Vec<String>, DecodeError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|_| DecodeError::Malformed { kind, reason: "the names are not UTF-8".into() })?;
    if text.is_empty() {
        return Err(DecodeError::Malformed { kind, reason: "no names".into() });
    }
    let text = text.strip_suffix(',').unwrap_or(text);
    let names: Vec<String> = text.split(',').map(str::to_owned).collect();
    if names.iter().any(|n| n.is_empty()) {
        return Err(DecodeError::Malformed { kind, reason: format!("an empty name in `{text}`") });
    }
    Ok(names)
}

fn exact(kind: PackageType, payload: &[u8], len: usize, expected: &'static str) -> Result<(), DecodeError> {
    if payload.len() == len { Ok(()) } else { Err(DecodeError::Size { kind, len: payload.len(), expected }) }
}

fn text_payload(t: &TextMessage) -> Result<Vec<u8>, FrameError> {
    let (m, s) = (t.message.as_bytes(), t.source.as_bytes());
    let long = |what, len: usize| if len > 255 { Err(FrameError::TooLong { what, len }) } else { Ok(()) };
    long("text message", m.len())?;
    long("text source", s.len())?;
    let mut out = vec![m.len() as u8];
    out.extend_from_slice(m);
    out.push(s.len() as u8);
    out.extend_from_slice(s);
    out.push(t.level);
    Ok(out)
}

fn parse_text(p: &[u8]) -> Result<TextMessage, DecodeError> {
    let kind = PackageType::TextMessage;
    let bad = |reason: &str| DecodeError::Malformed { kind, reason: reason.into() };
    let m_len = usize::from(*p.first().ok_or_else(|| bad("empty"))?);
    let message = p.get(1..1 + m_len).ok_or_else(|| bad("the message is cut short"))?;
    let s_len = usize::from(*p.get(1 + m_len).ok_or_else(|| bad("no source length"))?);
    let source = p.get(2 + m_len..2 + m_len + s_len).ok_or_else(|| bad("the source is cut short"))?;
    let level = *p.get(2 + m_len + s_len).ok_or_else(|| bad("no level"))?;
    exact(kind, p, 3 + m_len + s_len, "the lengths given plus 3")?;
    Ok(TextMessage {
        message: String::from_utf8_lossy(message).into_owned(),
        source: String::from_utf8_lossy(source).into_owned(),
        level,
    })
}

impl ToController {
    pub fn to_package(&self) -> Result<Package, FrameError> {
        let (kind, payload) = match self {
            ToController::RequestProtocolVersion(v) => (PackageType::RequestProtocolVersion, v.to_be_bytes().to_vec()),
            ToController::GetUrcontrolVersion => (PackageType::GetUrcontrolVersion, Vec::new()),
            ToController::SetupOutputs { frequency, names } => {
                let mut p = frequency.to_be_bytes().to_vec();
                p.extend(names_payload(names)?);
                (PackageType::SetupOutputs, p)
            }
            ToController::SetupInputs { names } => (PackageType::SetupInputs, names_payload(names)?),
            ToController::Start => (PackageType::Start, Vec::new()),
            ToController::Pause => (PackageType::Pause, Vec::new()),
            ToController::Data { recipe, fields } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(fields);
                (PackageType::DataPackage, p)
            }
            ToController::Text(t) => (PackageType::TextMessage, text_payload(t)?),
        };
        Ok(Package { kind, payload })
    }

    /// A package a controller received.
    pub fn from_package(p: &Package) -> Result<ToController, DecodeError> {
        let (kind, b) = (p.kind, p.payload.as_slice());
        Ok(match kind {
            PackageType::RequestProtocolVersion => {
                exact(kind, b, 2, "2 expected (u16 version)")?;
                ToController::RequestProtocolVersion(u16::from_be_bytes([b[0], b[1]]))
            }
            PackageType::GetUrcontrolVersion => {
                exact(kind, b, 0, "none expected")?;
                ToController::GetUrcontrolVersion
            }
            PackageType::SetupOutputs => {
                if b.len() < 9 {
                    return Err(DecodeError::Size {
                        kind,
                        len: b.len(),
                        expected: "at least 9 (f64 frequency, names)",
                    });
                }
                let frequency = f64::from_be_bytes(b[..8].try_into().unwrap_or_default());
                if !(frequency.is_finite() && frequency > 0.0) {
                    return Err(DecodeError::Malformed { kind, reason: format!("frequency {frequency}") });
                }
                ToController::SetupOutputs { frequency, names: parse_names(kind, &b[8..])? }
            }
            PackageType::SetupInputs => ToController::SetupInputs { names: parse_names(kind, b)? },
            PackageType::Start => {
                exact(kind, b, 0, "none expected")?;
                ToController::Start
            }
            PackageType::Pause => {
                exact(kind, b, 0, "none expected")?;
                ToController::Pause
            }
            PackageType::DataPackage => match b.split_first() {
                Some((recipe, fields)) => ToController::Data { recipe: *recipe, fields: fields.to_vec() },
                None => return Err(DecodeError::Size { kind, len: 0, expected: "at least 1 (recipe id)" }),
            },
            PackageType::TextMessage => ToController::Text(parse_text(b)?),
        })
    }
}

impl FromController {
    pub fn to_package(&self) -> Result<Package, FrameError> {
        let flag = |b: bool| vec![u8::from(b)];
        let setup = |recipe: u8, types: &[String]| -> Result<Vec<u8>, FrameError> {
            let mut p = vec![recipe];
            p.extend(names_payload(types)?);
            Ok(p)
        };
        let (kind, payload) = match self {
            FromController::ProtocolVersionAccepted(b) => (PackageType::RequestProtocolVersion, flag(*b)),
            FromController::UrcontrolVersion { major, minor, bugfix, build } => {
                let p = [major, minor, bugfix, build].iter().flat_map(|v| v.to_be_bytes()).collect();
                (PackageType::GetUrcontrolVersion, p)
            }
            FromController::OutputsSetup { recipe, types } => (PackageType::SetupOutputs, setup(*recipe, types)?),
            FromController::InputsSetup { recipe, types } => (PackageType::SetupInputs, setup(*recipe, types)?),
            FromController::Started(b) => (PackageType::Start, flag(*b)),
            FromController::Paused(b) => (PackageType::Pause, flag(*b)),
            FromController::Data { recipe, fields } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(fields);
                (PackageType::DataPackage, p)
            }
            FromController::Text(t) => (PackageType::TextMessage, text_payload(t)?),
        };
        Ok(Package { kind, payload })
    }

    /// A package a client received.
    pub fn from_package(p: &Package) -> Result<FromController, DecodeError> {
        let (kind, b) = (p.kind, p.payload.as_slice());
        let flag = |b: &[u8]| -> Result<bool, DecodeError> {
            exact(kind, b, 1, "1 expected (u8 accepted)")?;
            match b[0] {
                0 => Ok(false),
                1 => Ok(true),
                v => Err(DecodeError::Malformed { kind, reason: format!("accepted flag {v}") }),
            }
        };
        let setup = |b: &[u8]| -> Result<(u8, Vec<String>), DecodeError> {
            let (recipe, types) =
                b.split_first().ok_or(DecodeError::Size { kind, len: 0, expected: "at least 2 (recipe id, types)" })?;
            Ok((*recipe, parse_names(kind, types)?))
        };
        Ok(match kind {
            PackageType::RequestProtocolVersion => FromController::ProtocolVersionAccepted(flag(b)?),
            PackageType::GetUrcontrolVersion => {
                exact(kind, b, 16, "16 expected (4 × u32)")?;
                let at = |i: usize| u32::from_be_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
                FromController::UrcontrolVersion { major: at(0), minor: at(1), bugfix: at(2), build: at(3) }
            }
            PackageType::SetupOutputs => {
                let (recipe, types) = setup(b)?;
                FromController::OutputsSetup { recipe, types }
            }
            PackageType::SetupInputs => {
                let (recipe, types) = setup(b)?;
                FromController::InputsSetup { recipe, types }
            }
            PackageType::Start => FromController::Started(flag(b)?),
            PackageType::Pause => FromController::Paused(flag(b)?),
            PackageType::DataPackage => match b.split_first() {
                Some((recipe, fields)) => FromController::Data { recipe: *recipe, fields: fields.to_vec() },
                None => return Err(DecodeError::Size { kind, len: 0, expected: "at least 1 (recipe id)" }),
            },
            PackageType::TextMessage => FromController::Text(parse_text(b)?),
        })
    }
}

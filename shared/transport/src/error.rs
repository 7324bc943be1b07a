//! Transport errors: what failed, on which channel, and iceoryx2's reason.

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 configuration {path}: {reason}")]
    Config { path: String, reason: String },
    #[error("cannot create the iceoryx2 node `{node}`: {reason}")]
    Node { node: String, reason: String },
    #[error("channel {channel}: cannot open the service: {reason}")]
    Service { channel: &'static str, reason: String },
    #[error("channel {channel}: cannot create the {port}: {reason}")]
    Port { channel: &'static str, port: &'static str, reason: String },
    #[error("channel {channel}: {action} failed: {reason}")]
    Io { channel: &'static str, action: &'static str, reason: String },
    #[error("channel {channel}: the message does not fit: {source}")]
    Message {
        channel: &'static str,
        #[source]
        source: copycell_messages::MessageError,
    },
    #[error("cannot create a WaitSet: {0}")]
    WaitSet(String),
}

impl TransportError {
    pub(crate) fn io(channel: &'static str, action: &'static str, e: impl core::fmt::Debug) -> Self {
        TransportError::Io { channel, action, reason: format!("{e:?}") }
    }
}

impl From<iceoryx2::waitset::WaitSetAttachmentError> for TransportError {
    fn from(e: iceoryx2::waitset::WaitSetAttachmentError) -> Self {
        TransportError::WaitSet(format!("cannot attach to the WaitSet: {e:?}"))
    }
}

impl From<iceoryx2::waitset::WaitSetRunError> for TransportError {
    fn from(e: iceoryx2::waitset::WaitSetRunError) -> Self {
        TransportError::WaitSet(format!("the WaitSet failed: {e:?}"))
    }
}

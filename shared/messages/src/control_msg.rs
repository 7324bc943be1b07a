//! `cell/control`: an operator command (request) and each process's reply (response).

use bytemuck::Zeroable;
use copycell_model::{ControlCommand, ControlOutcome, ControlReply};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MessageError;
use crate::fixed_str::FixedStr;
use crate::header::Header;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::ControlRequestMsg")]
pub struct ControlRequestMsg {
    pub header: Header,
    /// [`ControlCommand`] code.
    pub command: u32,
    pub reserved: u32,
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::ControlReplyMsg")]
pub struct ControlReplyMsg {
    pub header: Header,
    pub responder: FixedStr<32>,
    pub command: u8,
    pub outcome: u8,
    pub reserved: [u8; 6],
    pub detail: FixedStr<160>,
}

message!(ControlRequestMsg, version 1, "control request");

message!(ControlReplyMsg, version 1, "control reply");

impl ControlRequestMsg {
    pub fn fill(&mut self, command: ControlCommand) {
        self.command = command as u32;
    }

    pub fn to_domain(&self) -> Result<ControlCommand, MessageError> {
        u8::try_from(self.command)
            .ok()
            .and_then(ControlCommand::from_u8)
            .ok_or_else(|| MessageError::invalid("command", format!("unknown code {}", self.command)))
    }
}

impl ControlReplyMsg {
    /// Writes `r`; the responder must fit, a long detail is cut at 160 bytes.
    pub fn fill(&mut self, r: &ControlReply) -> Result<(), MessageError> {
        self.responder.set(&r.responder, || "responder".into())?;
        self.command = r.command as u8;
        self.outcome = r.outcome as u8;
        self.detail.set_truncated(&r.detail);
        Ok(())
    }

    pub fn to_domain(&self) -> Result<ControlReply, MessageError> {
        Ok(ControlReply {
            responder: self.responder.to_string(|| "responder".into())?,
            command: ControlCommand::from_u8(self.command)
                .ok_or_else(|| MessageError::invalid("command", format!("unknown code {}", self.command)))?,
            outcome: ControlOutcome::from_u8(self.outcome)
                .ok_or_else(|| MessageError::invalid("outcome", format!("unknown code {}", self.outcome)))?,
            detail: self.detail.to_string(|| "detail".into())?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;

    #[test]
    fn round_trips_are_exact() {
        for c in ControlCommand::ALL {
            let mut msg = zeroed::<ControlRequestMsg>();
            msg.fill(c);
            assert_eq!(msg.to_domain().unwrap(), c);
        }
        let r = ControlReply {
            responder: "perception".into(),
            command: ControlCommand::Pause,
            outcome: ControlOutcome::NotHandled,
            detail: "perception has no build to pause".into(),
        };
        let mut msg = zeroed::<ControlReplyMsg>();
        msg.fill(&r).unwrap();
        assert_eq!(msg.to_domain().unwrap(), r);
        let mut bad = zeroed::<ControlRequestMsg>();
        bad.command = 77;
        assert!(bad.to_domain().is_err());
    }
}

//! Operator commands on `cell/control` and the processes' replies.

use std::fmt;
use std::str::FromStr;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum ControlCommand {
    /// Finish the current motion segment, then wait.
    Pause = 0,
    /// Go on after a pause or a recovered fault.
    Resume = 1,
    /// Abandon the current build.
    Cancel = 2,
    /// Clear a protective stop and restart the robot program (robot side).
    Recover = 3,
    /// Stop the arm now.
    Stop = 4,
}

impl ControlCommand {
    pub const ALL: [ControlCommand; 5] = [
        ControlCommand::Pause,
        ControlCommand::Resume,
        ControlCommand::Cancel,
        ControlCommand::Recover,
        ControlCommand::Stop,
    ];

    pub fn from_u8(v: u8) -> Option<ControlCommand> {
        ControlCommand::ALL.into_iter().find(|c| *c as u8 == v)
    }

    pub fn name(self) -> &'static str {
        match self {
            ControlCommand::Pause => "pause",
            ControlCommand::Resume => "resume",
            ControlCommand::Cancel => "cancel",
            ControlCommand::Recover => "recover",
            ControlCommand::Stop => "stop",
        }
    }
}

impl fmt::Display for ControlCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControlCommand {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControlCommand::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("unknown command `{s}` (pause, resume, cancel, recover, stop)"))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum ControlOutcome {
    /// The process acted on the command.
    Done = 0,
    /// The process handles the command but cannot carry it out now; `detail` says why.
    Refused = 1,
    /// The process does not handle this command.
    NotHandled = 2,
}

impl ControlOutcome {
    pub fn from_u8(v: u8) -> Option<ControlOutcome> {
        [ControlOutcome::Done, ControlOutcome::Refused, ControlOutcome::NotHandled].into_iter().find(|o| *o as u8 == v)
    }
}

/// One process's answer to one operator command.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlReply {
    /// The answering process (`motion`, `perception`, …).
    pub responder: String,
    pub command: ControlCommand,
    pub outcome: ControlOutcome,
    pub detail: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_codes_round_trip() {
        for c in ControlCommand::ALL {
            assert_eq!(c.name().parse::<ControlCommand>(), Ok(c));
            assert_eq!(ControlCommand::from_u8(c as u8), Some(c));
        }
        assert!("jump".parse::<ControlCommand>().is_err());
        assert_eq!(ControlOutcome::from_u8(2), Some(ControlOutcome::NotHandled));
        assert_eq!(ControlOutcome::from_u8(3), None);
    }
}

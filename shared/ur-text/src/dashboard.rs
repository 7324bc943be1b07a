//! The dashboard server (TCP 29999): one text command per line, one answer per line. Only
//! the commands the cell uses: the version, the robot and safety modes, whether it is in
//! remote control, the program's state, and the recovery `copycell recover` runs (`close
//! safety popup`, `unlock protective stop`, `play`), and `stop`.

use crate::MAX_LINE;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    PolyscopeVersion,
    RobotMode,
    SafetyStatus,
    IsInRemoteControl,
    ProgramState,
    CloseSafetyPopup,
    UnlockProtectiveStop,
    Play,
    Stop,
}

impl Command {
    pub const ALL: [Command; 9] = [
        Command::PolyscopeVersion,
        Command::RobotMode,
        Command::SafetyStatus,
        Command::IsInRemoteControl,
        Command::ProgramState,
        Command::CloseSafetyPopup,
        Command::UnlockProtectiveStop,
        Command::Play,
        Command::Stop,
    ];

    /// The line UR's dashboard server takes.
    pub fn text(self) -> &'static str {
        match self {
            Command::PolyscopeVersion => "PolyscopeVersion",
            Command::RobotMode => "robotmode",
            Command::SafetyStatus => "safetystatus",
            Command::IsInRemoteControl => "is in remote control",
            Command::ProgramState => "programState",
            Command::CloseSafetyPopup => "close safety popup",
            Command::UnlockProtectiveStop => "unlock protective stop",
            Command::Play => "play",
            Command::Stop => "stop",
        }
    }

    pub fn parse(line: &str) -> Result<Command, DashboardError> {
        if line.len() > MAX_LINE {
            return Err(DashboardError::TooLong(line.len()));
        }
        let line = line.trim();
        Command::ALL.into_iter().find(|c| c.text() == line).ok_or_else(|| DashboardError::Unknown(line.to_string()))
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DashboardError {
    #[error("a line of {0} bytes is longer than {MAX_LINE}")]
    TooLong(usize),
    #[error("`{0}` is not a dashboard command the cell uses")]
    Unknown(String),
}

/// The answer a server gives `command`, from the robot's state, in UR's words.
pub fn answer(command: Command, state: &DashboardState) -> String {
    match command {
        Command::PolyscopeVersion => format!("URSoftware {} (copycell mock-ur)", state.version),
        Command::RobotMode => format!("Robotmode: {}", state.robot_mode),
        Command::SafetyStatus => format!("Safetystatus: {}", state.safety_status),
        Command::IsInRemoteControl => state.remote_control.to_string(),
        Command::ProgramState => format!("{} copycell_control.urp", if state.playing { "PLAYING" } else { "STOPPED" }),
        Command::CloseSafetyPopup => "closing safety popup".into(),
        Command::UnlockProtectiveStop if state.safety_status == "PROTECTIVE_STOP" => "Protective stop releasing".into(),
        Command::UnlockProtectiveStop => "Failed to execute: unlock protective stop".into(),
        Command::Play if state.safety_status == "NORMAL" => "Starting program".into(),
        Command::Play => "Failed to execute: play".into(),
        Command::Stop => "Stopped".into(),
    }
}

/// What a dashboard answer is made from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DashboardState {
    pub version: String,
    /// `RUNNING`, `IDLE`, `POWER_OFF`, …
    pub robot_mode: String,
    /// `NORMAL`, `PROTECTIVE_STOP`, …
    pub safety_status: String,
    pub remote_control: bool,
    pub playing: bool,
}

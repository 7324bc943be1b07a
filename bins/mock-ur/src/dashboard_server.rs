//! The dashboard server (TCP 29999) on the emulated controller: UR's greeting on connect,
//! then one answer line per command line, in UR's words (`copycell_ur_text::dashboard`), on
//! the shared [`Emulator`]. `unlock protective stop` returns the robot to normal safety mode
//! (the program stays stopped), `play` starts the last uploaded program again, `stop` stops
//! it. A line the server does not know is answered `could not understand: '<line>'`, as UR's
//! is, and the connection stays open; `quit` ends it.

use copycell_ur_text::dashboard::{Command, DashboardState, answer};

use crate::emulator::Emulator;
use crate::lines::Line;
use crate::script_emulation::PLAYING;

/// The line the server sends first on every connection (newline included).
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server\n";

/// The answer to one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reply {
    /// The answer, newline included.
    pub line: String,
    /// The server closes the connection after it.
    pub close: bool,
}

/// The answer to `line`, applied to `emulator`.
pub fn respond(emulator: &mut Emulator, line: &Line) -> Reply {
    let text = match line {
        Line::Text(t) => t.trim(),
        Line::TooLong(n) => {
            return Reply { line: format!("could not understand: '<a line of {n} bytes>'\n"), close: false };
        }
    };
    if text == "quit" {
        return Reply { line: "Disconnected\n".into(), close: true };
    }
    let Ok(command) = Command::parse(text) else {
        return Reply { line: format!("could not understand: '{text}'\n"), close: false };
    };
    // UR's answer from the state the command found, unless the command could not be done.
    let said = answer(command, &state(emulator));
    let done = match command {
        Command::UnlockProtectiveStop => emulator.unlock_protective_stop(),
        Command::Play => emulator.play(),
        Command::Stop => {
            emulator.stop_program();
            true
        }
        _ => true,
    };
    let said = if done { said } else { format!("Failed to execute: {}", command.text()) };
    Reply { line: format!("{said}\n"), close: false }
}

/// What the dashboard reports, from the controller's state.
pub fn state(emulator: &Emulator) -> DashboardState {
    let c = &emulator.controller;
    let (major, minor, bugfix, build) = emulator.version();
    DashboardState {
        version: format!("{major}.{minor}.{bugfix}.{build}"),
        robot_mode: robot_mode_name(c.robot_mode).into(),
        safety_status: safety_mode_name(c.safety_mode).into(),
        remote_control: true,
        playing: c.runtime_state == PLAYING,
    }
}

/// UR's name of an RTDE `robot_mode`.
pub fn robot_mode_name(mode: i32) -> &'static str {
    match mode {
        -1 => "NO_CONTROLLER",
        0 => "DISCONNECTED",
        1 => "CONFIRM_SAFETY",
        2 => "BOOTING",
        3 => "POWER_OFF",
        4 => "POWER_ON",
        5 => "IDLE",
        6 => "BACKDRIVE",
        7 => "RUNNING",
        8 => "UPDATING_FIRMWARE",
        _ => "UNKNOWN",
    }
}

/// UR's name of an RTDE `safety_mode`.
pub fn safety_mode_name(mode: i32) -> &'static str {
    match mode {
        1 => "NORMAL",
        2 => "REDUCED",
        3 => "PROTECTIVE_STOP",
        4 => "RECOVERY",
        5 => "SAFEGUARD_STOP",
        6 => "SYSTEM_EMERGENCY_STOP",
        7 => "ROBOT_EMERGENCY_STOP",
        8 => "VIOLATION",
        9 => "FAULT",
        _ => "UNKNOWN",
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;
    use crate::emulator::{CONTROL_PROGRAM, Setup};
    use crate::faults::FaultPlan;
    use crate::rtde_session::CONTROLLER_VERSION;
    use crate::script_emulation::Limits;
    use copycell_kinematics::Arm;

    fn emulator() -> Emulator {
        Emulator::new(Setup {
            q: [0.0; 6],
            arm: Arm::UR5,
            limits: Limits { velocity: [3.0; 6], acceleration: [10.0; 6] },
            watchdog_hz: 0.01,
            version: CONTROLLER_VERSION,
            faults: FaultPlan::default(),
            grip_object_width_m: None,
            time_scale: 1.0,
        })
        .unwrap()
    }

    fn say(e: &mut Emulator, line: &str) -> String {
        let reply = respond(e, &Line::Text(line.into()));
        assert!(!reply.close);
        reply.line.strip_suffix('\n').unwrap().to_string()
    }

    #[test]
    fn the_recovery_goes_as_on_a_ur() {
        let mut e = emulator();
        assert_eq!(say(&mut e, "PolyscopeVersion"), "URSoftware 3.15.7.106 (copycell mock-ur)");
        assert_eq!(say(&mut e, "is in remote control"), "true");
        assert_eq!(say(&mut e, "play"), "Failed to execute: play", "no program yet");
        e.upload(CONTROL_PROGRAM).unwrap();
        assert_eq!(say(&mut e, "programState"), "PLAYING copycell_control.urp");
        e.protective_stop();
        assert_eq!(say(&mut e, "robotmode"), "Robotmode: RUNNING");
        assert_eq!(say(&mut e, "safetystatus"), "Safetystatus: PROTECTIVE_STOP");
        assert_eq!(say(&mut e, "programState"), "STOPPED copycell_control.urp");
        assert_eq!(say(&mut e, "play"), "Failed to execute: play");
        assert_eq!(say(&mut e, "close safety popup"), "closing safety popup");
        assert_eq!(say(&mut e, "unlock protective stop"), "Protective stop releasing");
        assert_eq!(say(&mut e, "safetystatus"), "Safetystatus: NORMAL");
        assert_eq!(say(&mut e, "programState"), "STOPPED copycell_control.urp");
        assert_eq!(say(&mut e, "unlock protective stop"), "Failed to execute: unlock protective stop");
        assert_eq!(say(&mut e, "play"), "Starting program");
        assert_eq!(say(&mut e, "programState"), "PLAYING copycell_control.urp");
        assert_eq!(say(&mut e, "stop"), "Stopped");
        assert_eq!(say(&mut e, "programState"), "STOPPED copycell_control.urp");
    }

    #[test]
    fn unknown_lines_are_not_understood_and_quit_closes() {
        let mut e = emulator();
        assert_eq!(say(&mut e, "power on please"), "could not understand: 'power on please'");
        assert_eq!(say(&mut e, "  robotmode \r"), "Robotmode: RUNNING");
        assert!(say(&mut e, "").starts_with("could not understand"));
        assert!(respond(&mut e, &Line::TooLong(9000)).line.starts_with("could not understand"));
        assert_eq!(respond(&mut e, &Line::Text("quit".into())), Reply { line: "Disconnected\n".into(), close: true });
    }
}

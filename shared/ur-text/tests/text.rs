//! The Robotiq and dashboard text protocols: the lines the notes give, round trips, refusals
//! that name what is wrong, and random lines that never panic.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_ur_text::dashboard::{Command, DashboardError, DashboardState, answer};
use copycell_ur_text::robotiq::{Answer, Request, RobotiqError, Var, pos_of, width_of};
use proptest::prelude::*;

#[test]
fn robotiq_lines_parse_and_print_as_the_socket_has_them() {
    let set = Request::parse("SET POS 255 SPE 255 FOR 100 GTO 1").unwrap();
    assert_eq!(set, Request::Set(vec![(Var::Pos, 255), (Var::Spe, 255), (Var::For, 100), (Var::Gto, 1)]));
    assert_eq!(set.line(), "SET POS 255 SPE 255 FOR 100 GTO 1\n");
    assert_eq!(Request::parse("SET ACT 1").unwrap(), Request::Set(vec![(Var::Act, 1)]));
    assert_eq!(Request::parse("GET POS").unwrap(), Request::Get(Var::Pos));
    assert_eq!(Answer::parse("POS 227").unwrap(), Answer::Value(Var::Pos, 227));
    assert_eq!(Answer::parse("ack").unwrap(), Answer::Ack);
    assert_eq!(Answer::Value(Var::Obj, 2).line(), "OBJ 2\n");
    assert_eq!(Request::parse("SET POS 256"), Err(RobotiqError::Value { var: "POS", value: "256".into() }));
    assert_eq!(Request::parse("SET OBJ 1"), Err(RobotiqError::ReadOnly("OBJ")));
    assert_eq!(Request::parse("SET POS"), Err(RobotiqError::Pairs));
    assert_eq!(Request::parse("GET"), Err(RobotiqError::GetOne));
    assert_eq!(Request::parse("MOVE 3"), Err(RobotiqError::Verb("MOVE".into())));
    assert_eq!(Request::parse("GET XYZ"), Err(RobotiqError::Var("XYZ".into())));
    assert!(Answer::parse("POS x").is_err());
    // Positions and widths: 0 fully open at 85 mm, 255 closed.
    assert!((width_of(0) - 0.085).abs() < 1e-12 && width_of(255) == 0.0);
    assert_eq!(pos_of(0.085), 0);
    assert_eq!(pos_of(0.0), 255);
    assert_eq!(pos_of(width_of(128)), 128);
    assert_eq!(pos_of(0.2), 0, "clamped to the stroke");
}

#[test]
fn dashboard_commands_parse_and_answer_in_urs_words() {
    let state = DashboardState {
        version: "3.15.7.106".into(),
        robot_mode: "RUNNING".into(),
        safety_status: "PROTECTIVE_STOP".into(),
        remote_control: true,
        playing: false,
    };
    assert_eq!(Command::parse("robotmode\n").unwrap(), Command::RobotMode);
    assert_eq!(answer(Command::RobotMode, &state), "Robotmode: RUNNING");
    assert_eq!(answer(Command::SafetyStatus, &state), "Safetystatus: PROTECTIVE_STOP");
    assert_eq!(answer(Command::UnlockProtectiveStop, &state), "Protective stop releasing");
    assert_eq!(answer(Command::Play, &state), "Failed to execute: play", "no play during a protective stop");
    assert_eq!(answer(Command::IsInRemoteControl, &state), "true");
    let normal = DashboardState { safety_status: "NORMAL".into(), ..state };
    assert_eq!(answer(Command::Play, &normal), "Starting program");
    assert!(answer(Command::PolyscopeVersion, &normal).starts_with("URSoftware 3.15.7.106"));
    assert_eq!(Command::parse("jump"), Err(DashboardError::Unknown("jump".into())));
    for c in Command::ALL {
        assert_eq!(Command::parse(c.text()), Ok(c));
    }
}

proptest! {
    #[test]
    fn random_lines_never_panic(line in ".{0,300}") {
        let _ = Request::parse(&line);
        let _ = Answer::parse(&line);
        let _ = Command::parse(&line);
    }
}

//! ur-bridge's RTDE client against the real `mock-ur` binary over loopback TCP: the handshake,
//! servo frames written to the registers moving the emulated arm and acknowledged, and the
//! watchdog stopping the program once the frames stop, as it would when the bridge dies.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use cell_harness::{TestCell, start_mock_ur, wait_for};
use copycell_rtde::Value;
use copycell_rtde::registers::{Frame, INPUTS, ScriptCommand};
use copycell_ur_bridge::rtde_client::{Client, Setup};

#[test]
fn servo_frames_move_mock_urs_arm_and_the_watchdog_stops_it_when_they_stop() {
    let mut cell = TestCell::new();
    // The cell's own loopback address, and ports free on it.
    let host = cell.config.robot.host.clone();
    let (_, ports) = start_mock_ur(&mut cell, &["--time-scale", "1"]);
    let (port, script_port) = (ports.rtde, ports.script);
    let stream = TcpStream::connect((host.as_str(), port)).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut client = Client::new(stream);
    let setup = Setup {
        frequency: Some(125.0),
        outputs: ["actual_q", "runtime_state", "output_int_register_24"].map(String::from).to_vec(),
        inputs: vec![INPUTS.iter().map(|(n, _)| n.to_string()).collect()],
    };
    let connected = client.handshake(&setup).unwrap();
    let out = &connected.output;
    let first = client.read_outputs(out).unwrap();
    let Value::Vector6d(home) = first[0] else { panic!("actual_q") };
    assert_eq!(first[1], Value::Uint32(1), "no program runs before one is uploaded");
    // The heartbeat first, then the program, as the bridge does: its watchdog finds it fresh.
    let hold = Frame { sequence: 0, heartbeat: 0, command: ScriptCommand::Hold };
    client.write_inputs(&connected.inputs[0], &hold.values()).unwrap();
    let program = std::fs::read(cell_harness::repo().join("config/ur5_control.script")).unwrap();
    let mut upload = TcpStream::connect((host.as_str(), script_port)).unwrap();
    upload.write_all(&program).unwrap();
    drop(upload);
    let mut beat = 0;
    wait_for(Duration::from_secs(5), "the program playing", || {
        beat += 1;
        let hold = Frame { sequence: beat, heartbeat: beat, command: ScriptCommand::Hold };
        client.write_inputs(&connected.inputs[0], &hold.values()).unwrap();
        (client.read_outputs(out).unwrap()[1] == Value::Uint32(2)).then_some(())
    });
    // Half a second of servo frames towards home + 0.05 rad on the base joint.
    let mut target = home;
    target[0] += 0.05;
    let started = Instant::now();
    let mut sequence = beat;
    while started.elapsed() < Duration::from_millis(600) {
        sequence += 1;
        let frame = Frame {
            sequence,
            heartbeat: sequence,
            command: ScriptCommand::Servo { q: target, t: 0.008, lookahead: 0.1, gain: 300.0 },
        };
        client.write_inputs(&connected.inputs[0], &frame.values()).unwrap();
        let v = client.read_outputs(out).unwrap();
        assert_eq!(v[1], Value::Uint32(2), "the program keeps playing while frames come");
    }
    let now = client.read_outputs(out).unwrap();
    let Value::Vector6d(q) = now[0] else { panic!("actual_q") };
    assert!((q[0] - target[0]).abs() < 1e-3, "the base joint reached its target: {} vs {}", q[0], target[0]);
    let Value::Int32(acked) = now[2] else { panic!("the ack register") };
    assert!(acked > sequence - 5 && acked <= sequence, "acks follow the frames: {acked} of {sequence}");
    // The frames stop: within 100 ms the watchdog stops the program.
    let quiet = Instant::now();
    let stopped = loop {
        let v = client.read_outputs(out).unwrap();
        if v[1] == Value::Uint32(1) {
            break quiet.elapsed();
        }
        assert!(quiet.elapsed() < Duration::from_secs(2), "the watchdog never fired");
    };
    assert!(stopped < Duration::from_millis(100) + Duration::from_millis(40), "stopped after {stopped:?}");
}

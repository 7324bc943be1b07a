//! The real `mock-ur` binary over loopback TCP, with raw RTDE (the shared codec, no client
//! library) and raw text lines: the dashboard's greeting, answers and the protective-stop
//! recovery (an injected stop, `unlock protective stop`, `play`); the Robotiq socket opening
//! and closing the emulated 2F-85 with and without an object between its fingers; the TCP
//! pose being forward kinematics of `actual_q`, the status bits, and the tool outputs
//! following their masks; a CB3's and an e-Series' version and rate; every RTDE connection
//! dropped at the set time, new ones served after; a slow controller streaming late only
//! within its window.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use cell_harness::{ControllerPorts, TestCell, start_mock_ur, wait_for};
use copycell_kinematics::{Arm, Joints, to_ur_pose};
use copycell_rtde::{Framer, FromController, Recipe, ToController, Value, WireType};
use copycell_ur_text::robotiq::pos_of;

/// A `mock-ur` process of a test cell, and its ports.
struct MockUr {
    cell: TestCell,
    host: String,
    rtde: u16,
    script: u16,
    dashboard: u16,
    gripper: u16,
}

impl MockUr {
    /// Starts mock-ur on four free ports of a new cell's loopback address
    /// ([`start_mock_ur`]).
    fn start(args: &[&str]) -> MockUr {
        let mut cell = TestCell::new();
        let host = cell.config.robot.host.clone();
        let (_, ports) = start_mock_ur(&mut cell, args);
        let ControllerPorts { rtde, script, dashboard, gripper } = ports;
        MockUr { cell, host, rtde, script, dashboard, gripper }
    }

    fn connect(&self, port: u16) -> TcpStream {
        let stream = TcpStream::connect((self.host.as_str(), port)).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        stream
    }

    /// Uploads the cell's control program to the script port.
    fn upload_program(&self) {
        let program = std::fs::read(cell_harness::repo().join("config/ur5_control.script")).unwrap();
        let mut upload = self.connect(self.script);
        upload.write_all(&program).unwrap();
    }
}

/// A text connection: one line out, one line back.
struct Lines {
    reader: BufReader<TcpStream>,
}

impl Lines {
    fn new(stream: TcpStream) -> Lines {
        Lines { reader: BufReader::new(stream) }
    }

    /// The next line, without its newline; `None` once the server closed.
    fn read(&mut self) -> Option<String> {
        let mut line = String::new();
        match self.reader.read_line(&mut line).unwrap() {
            0 => None,
            _ => Some(line.strip_suffix('\n').unwrap().to_string()),
        }
    }

    fn ask(&mut self, line: &str) -> String {
        self.reader.get_mut().write_all(format!("{line}\n").as_bytes()).unwrap();
        self.read().unwrap_or_else(|| panic!("no answer to {line:?}"))
    }
}

/// Raw RTDE on the shared codec.
struct Rtde {
    stream: TcpStream,
    framer: Framer,
}

impl Rtde {
    fn new(stream: TcpStream) -> Rtde {
        Rtde { stream, framer: Framer::default() }
    }

    fn send(&mut self, m: &ToController) {
        self.stream.write_all(&m.to_package().unwrap().encode().unwrap()).unwrap();
    }

    /// The next package from the controller, text messages skipped; `None` once the
    /// connection is closed.
    fn recv(&mut self) -> Option<FromController> {
        let mut buf = [0u8; 4096];
        loop {
            if let Some(p) = self.framer.next_package().unwrap() {
                match FromController::from_package(&p).unwrap() {
                    FromController::Text(_) => continue,
                    m => return Some(m),
                }
            }
            match self.stream.read(&mut buf) {
                Ok(0) => return None,
                Ok(n) => self.framer.push(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return None,
                Err(e) => panic!("reading RTDE: {e}"),
            }
        }
    }

    fn ask(&mut self, m: &ToController) -> FromController {
        self.send(m);
        self.recv().unwrap_or_else(|| panic!("no answer to {m:?}"))
    }

    /// Protocol version 2 and the output recipe; the types the controller gave.
    fn setup_outputs(&mut self, frequency: f64, names: &[&str]) -> (Recipe, Vec<String>) {
        assert_eq!(self.ask(&ToController::RequestProtocolVersion(2)), FromController::ProtocolVersionAccepted(true));
        let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        let FromController::OutputsSetup { recipe, types } =
            self.ask(&ToController::SetupOutputs { frequency, names: names.clone() })
        else {
            panic!("an outputs setup answer")
        };
        let fields = names.into_iter().zip(&types).map(|(n, t)| (n, WireType::parse(t).unwrap_or(WireType::Bool)));
        (Recipe { id: recipe, fields: fields.collect() }, types)
    }

    fn setup_inputs(&mut self, names: &[&str]) -> Recipe {
        let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        let FromController::InputsSetup { recipe, types } =
            self.ask(&ToController::SetupInputs { names: names.clone() })
        else {
            panic!("an inputs setup answer")
        };
        assert_ne!(recipe, 0, "inputs refused: {types:?}");
        let fields = names.into_iter().zip(&types).map(|(n, t)| (n, WireType::parse(t).unwrap()));
        Recipe { id: recipe, fields: fields.collect() }
    }

    fn start(&mut self) {
        assert_eq!(self.ask(&ToController::Start), FromController::Started(true));
    }

    /// The next data package's values; `None` once the connection is closed.
    fn data(&mut self, recipe: &Recipe) -> Option<Vec<Value>> {
        match self.recv()? {
            FromController::Data { recipe: id, fields } if id == recipe.id => Some(recipe.decode(&fields).unwrap()),
            other => panic!("a data package, not {other:?}"),
        }
    }

    fn write(&mut self, recipe: &Recipe, values: &[Value]) {
        let payload = recipe.encode(values).unwrap();
        self.send(&ToController::Data { recipe: recipe.id, fields: payload[1..].to_vec() });
    }
}

fn double(v: &Value) -> f64 {
    let Value::Double(x) = v else { panic!("a DOUBLE, not {v:?}") };
    *x
}

fn vector(v: &Value) -> [f64; 6] {
    let Value::Vector6d(x) = v else { panic!("a VECTOR6D, not {v:?}") };
    *x
}

#[test]
fn the_dashboard_answers_and_recovers_from_an_injected_protective_stop() {
    let ur = MockUr::start(&["--time-scale", "1", "--protective-stop-at", "2.5", "--watchdog-hz", "0.001"]);
    let mut dash = Lines::new(ur.connect(ur.dashboard));
    assert_eq!(dash.read().unwrap(), "Connected: Universal Robots Dashboard Server");
    assert!(dash.ask("PolyscopeVersion").starts_with("URSoftware 3.15.7"));
    // Unknown commands are answered, and the connection goes on.
    assert_eq!(dash.ask("power on the moon"), "could not understand: 'power on the moon'");
    assert_eq!(dash.ask("robotmode"), "Robotmode: RUNNING");
    assert_eq!(dash.ask("is in remote control"), "true");
    assert_eq!(dash.ask("safetystatus"), "Safetystatus: NORMAL");
    assert_eq!(dash.ask("programState"), "STOPPED copycell_control.urp");
    // The program runs (the watchdog is slow enough not to need heartbeats here).
    ur.upload_program();
    wait_for(Duration::from_secs(2), "the program playing", || {
        (dash.ask("programState") == "PLAYING copycell_control.urp").then_some(())
    });
    let mut rtde = Rtde::new(ur.connect(ur.rtde));
    let names = ["timestamp", "safety_mode", "runtime_state", "actual_qd", "robot_status_bits", "safety_status_bits"];
    let (out, _) = rtde.setup_outputs(125.0, &names);
    rtde.start();
    let v = rtde.data(&out).unwrap();
    assert!(double(&v[0]) < 2.5, "the stop was injected before the test saw the program play");
    assert_eq!(v[1..3], [Value::Int32(1), Value::Uint32(2)]);
    assert_eq!((v[4], v[5]), (Value::Uint32(0b11), Value::Uint32(1)), "powered and running; normal");
    // The stop: safety mode 3, the arm halted, the program stopped, at the time asked.
    let v = wait_for(Duration::from_secs(5), "the protective stop", || {
        let v = rtde.data(&out).unwrap();
        (v[1] == Value::Int32(3)).then_some(v)
    });
    let at = double(&v[0]);
    assert!(at > 2.5 && at < 2.7, "stopped at controller time {at}");
    assert_eq!((v[2], vector(&v[3])), (Value::Uint32(1), [0.0; 6]));
    assert_eq!((v[4], v[5]), (Value::Uint32(0b01), Value::Uint32((1 << 2) | (1 << 10))));
    assert_eq!(dash.ask("safetystatus"), "Safetystatus: PROTECTIVE_STOP");
    assert_eq!(dash.ask("programState"), "STOPPED copycell_control.urp");
    assert_eq!(dash.ask("play"), "Failed to execute: play", "no program plays in a protective stop");
    // The recovery `copycell recover` runs.
    assert_eq!(dash.ask("close safety popup"), "closing safety popup");
    assert_eq!(dash.ask("unlock protective stop"), "Protective stop releasing");
    assert_eq!(dash.ask("safetystatus"), "Safetystatus: NORMAL");
    assert_eq!(dash.ask("programState"), "STOPPED copycell_control.urp", "unlocking starts nothing");
    assert_eq!(dash.ask("play"), "Starting program");
    assert_eq!(dash.ask("programState"), "PLAYING copycell_control.urp");
    wait_for(Duration::from_secs(2), "RTDE reporting the program playing", || {
        let v = rtde.data(&out).unwrap();
        (v[1] == Value::Int32(1) && v[2] == Value::Uint32(2)).then_some(())
    });
    assert_eq!(dash.ask("stop"), "Stopped");
    assert_eq!(dash.ask("programState"), "STOPPED copycell_control.urp");
    assert_eq!(dash.ask("quit"), "Disconnected");
    assert_eq!(dash.read(), None, "quit closes the connection");
    drop(ur.cell);
}

/// `SET ACT 1` and the wait for `STA 3`.
fn activated(ur: &MockUr) -> Lines {
    let mut g = Lines::new(ur.connect(ur.gripper));
    assert_eq!(g.ask("SET ACT 1"), "ack");
    wait_for(Duration::from_secs(5), "the gripper activated", || (g.ask("GET STA") == "STA 3").then_some(()));
    g
}

/// Waits for OBJ to leave 0 (moving); the OBJ and POS answers then, and how long it took.
fn until_stopped(g: &mut Lines) -> (String, String, Duration) {
    let started = Instant::now();
    let obj = wait_for(Duration::from_secs(10), "the fingers stopping", || {
        let obj = g.ask("GET OBJ");
        (obj != "OBJ 0").then_some(obj)
    });
    (obj, g.ask("GET POS"), started.elapsed())
}

#[test]
fn the_robotiq_socket_closes_and_opens_the_fingers_to_the_position_asked() {
    let ur = MockUr::start(&["--time-scale", "1"]);
    let mut g = activated(&ur);
    assert_eq!(g.ask("SET POS 255 SPE 255 FOR 100 GTO 1"), "ack");
    assert_eq!(g.ask("GET OBJ"), "OBJ 0", "moving");
    assert_eq!(g.ask("GET PRE"), "PRE 255");
    let (obj, pos, took) = until_stopped(&mut g);
    assert_eq!((obj.as_str(), pos.as_str()), ("OBJ 3", "POS 255"), "closed fully, no object");
    // 85 mm at 150 mm/s: 0.57 s of controller time, here real time.
    assert!(took > Duration::from_millis(300) && took < Duration::from_secs(3), "closed in {took:?}");
    // A bad line is answered with an error, and the connection goes on.
    assert!(g.ask("SET POS banana").starts_with("ERR "));
    assert!(g.ask("MOVE IT").starts_with("ERR "));
    assert_eq!(g.ask("GET STA"), "STA 3");
    assert_eq!(g.ask("SET POS 0 SPE 255 GTO 1"), "ack");
    let (obj, pos, _) = until_stopped(&mut g);
    assert_eq!((obj.as_str(), pos.as_str()), ("OBJ 3", "POS 0"), "open again");
}

#[test]
fn an_object_between_the_fingers_stalls_them_at_its_width() {
    let ur = MockUr::start(&["--time-scale", "10", "--grip-object-width-m", "0.04"]);
    let mut g = activated(&ur);
    assert_eq!(g.ask("SET POS 255 SPE 128 FOR 50 GTO 1"), "ack");
    let (obj, pos, _) = until_stopped(&mut g);
    assert_eq!(obj, "OBJ 2", "stopped by the object while closing");
    assert_eq!(pos, format!("POS {}", pos_of(0.04)));
    assert_eq!(g.ask("SET POS 0 GTO 1"), "ack");
    let (obj, pos, _) = until_stopped(&mut g);
    assert_eq!((obj.as_str(), pos.as_str()), ("OBJ 3", "POS 0"), "released and open");
}

#[test]
fn the_tcp_pose_is_forward_kinematics_of_actual_q_and_tool_outputs_follow_their_masks() {
    let ur = MockUr::start(&[]);
    let mut rtde = Rtde::new(ur.connect(ur.rtde));
    let names = [
        "actual_q",
        "actual_TCP_pose",
        "target_TCP_pose",
        "robot_status_bits",
        "safety_status_bits",
        "speed_scaling",
        "target_speed_fraction",
        "actual_TCP_speed",
        "actual_digital_output_bits",
    ];
    let (out, types) = rtde.setup_outputs(125.0, &names);
    let want = ["VECTOR6D", "VECTOR6D", "VECTOR6D", "UINT32", "UINT32", "DOUBLE", "DOUBLE", "VECTOR6D", "UINT64"];
    assert_eq!(types, want);
    let inputs = rtde.setup_inputs(&["tool_digital_output_mask", "tool_digital_output"]);
    rtde.start();
    let v = rtde.data(&out).unwrap();
    let q = vector(&v[0]);
    let fk = to_ur_pose(&Arm::of(ur.cell.config.robot.model).forward(&Joints::from(q)));
    for (got, want) in vector(&v[1]).iter().zip(fk) {
        assert!((got - want).abs() < 1e-12, "actual_TCP_pose {:?} vs FK {fk:?}", v[1]);
    }
    assert_eq!(v[2], v[1], "target_TCP_pose");
    assert_eq!(v[3..7], [Value::Uint32(1), Value::Uint32(1), Value::Double(1.0), Value::Double(1.0)]);
    assert_eq!((vector(&v[7]), v[8]), ([0.0; 6], Value::Uint64(0)));
    // Only the masked tool outputs change; they sit at bits 16 and 17.
    for (mask, value, bits) in [(0b01, 0b11, 0b01), (0b10, 0b10, 0b11), (0b11, 0b00, 0b00), (0b00, 0b11, 0b00)] {
        rtde.write(&inputs, &[Value::Uint8(mask), Value::Uint8(value)]);
        let want = Value::Uint64(bits << 16);
        wait_for(Duration::from_secs(2), "the tool outputs", || (rtde.data(&out).unwrap()[8] == want).then_some(()));
    }
    // A second client cannot take the tool outputs; unknown names are NOT_FOUND.
    let mut other = Rtde::new(ur.connect(ur.rtde));
    let (_, types) = other.setup_outputs(10.0, &["actual_q", "actual_joint_voltage"]);
    assert_eq!(types, ["VECTOR6D", "NOT_FOUND"]);
    let answer = other.ask(&ToController::SetupInputs { names: vec!["tool_digital_output".into()] });
    assert_eq!(answer, FromController::InputsSetup { recipe: 0, types: vec!["IN_USE".into()] });
}

/// Data packages received in one second of streaming at 500 Hz asked, and the version.
fn rate_and_version(args: &[&str]) -> (usize, FromController) {
    let ur = MockUr::start(args);
    let mut rtde = Rtde::new(ur.connect(ur.rtde));
    let version = rtde.ask(&ToController::GetUrcontrolVersion);
    let (out, _) = rtde.setup_outputs(500.0, &["timestamp"]);
    rtde.start();
    rtde.data(&out).unwrap();
    let started = Instant::now();
    let mut n = 0;
    while started.elapsed() < Duration::from_secs(1) {
        rtde.data(&out).unwrap();
        n += 1;
    }
    (n, version)
}

#[test]
fn a_cb3_streams_at_125_hz_and_an_e_series_at_up_to_500() {
    let (n, version) = rate_and_version(&[]);
    assert!(matches!(version, FromController::UrcontrolVersion { major: 3, minor: 15, .. }), "{version:?}");
    assert!((100..=140).contains(&n), "{n} packages in 1 s from a CB3");
    let (n, version) = rate_and_version(&["--e-series"]);
    assert!(matches!(version, FromController::UrcontrolVersion { major: 5, minor: 15, bugfix: 0, .. }));
    assert!((200..=560).contains(&n), "{n} packages in 1 s from an e-Series");
    let (n, _) = rate_and_version(&["--e-series", "--max-frequency", "50"]);
    assert!((35..=60).contains(&n), "{n} packages in 1 s with --max-frequency 50");
}

#[test]
fn every_rtde_connection_drops_at_the_set_time_and_new_ones_are_served() {
    let ur = MockUr::start(&["--time-scale", "1", "--drop-connections-at", "1.5"]);
    let mut streaming = Rtde::new(ur.connect(ur.rtde));
    let (out, _) = streaming.setup_outputs(125.0, &["timestamp"]);
    let mut quiet = Rtde::new(ur.connect(ur.rtde));
    assert_eq!(quiet.ask(&ToController::RequestProtocolVersion(2)), FromController::ProtocolVersionAccepted(true));
    let inputs = quiet.setup_inputs(&["input_int_register_40"]);
    streaming.start();
    let first = double(&streaming.data(&out).unwrap()[0]);
    assert!(first < 1.5, "connected before the drop (controller time {first})");
    let mut last = first;
    while let Some(v) = streaming.data(&out) {
        last = double(&v[0]);
    }
    assert!(last > 1.3 && last < 1.51, "the stream ended at controller time {last}");
    assert!(quiet.recv().is_none(), "the idle connection is closed too");
    // New connections are served, and the drop does not come again; the inputs were freed.
    let mut again = Rtde::new(ur.connect(ur.rtde));
    let (out, _) = again.setup_outputs(125.0, &["timestamp"]);
    assert_eq!(again.setup_inputs(&["input_int_register_40"]).fields, inputs.fields);
    again.start();
    let from = double(&again.data(&out).unwrap()[0]);
    while double(&again.data(&out).expect("no second drop")[0]) < from + 1.0 {}
}

#[test]
fn a_slow_controller_streams_late_within_its_window_only() {
    let ur = MockUr::start(&["--time-scale", "1", "--slow-ms", "60", "--slow-at", "0.5", "--slow-for-s", "1.0"]);
    let mut rtde = Rtde::new(ur.connect(ur.rtde));
    let (out, _) = rtde.setup_outputs(125.0, &["timestamp"]);
    rtde.start();
    let mut stamps = Vec::new();
    while stamps.last().is_none_or(|t| *t < 2.5) {
        stamps.push(double(&rtde.data(&out).unwrap()[0]));
    }
    let gaps = |from: f64, to: f64| -> Vec<f64> {
        stamps.windows(2).filter(|w| w[0] >= from && w[1] < to).map(|w| w[1] - w[0]).collect()
    };
    let slow = gaps(0.6, 1.4);
    assert!(slow.len() >= 5 && slow.iter().all(|g| *g > 0.045), "within the window: {slow:?}");
    let fast = gaps(1.7, 2.5);
    let mean = fast.iter().sum::<f64>() / fast.len() as f64;
    assert!(fast.len() > 30 && mean < 0.015, "after the window: {} packages, every {mean} s", fast.len());
}

//! The real `ur-bridge` against the real `mock-ur` over loopback TCP, with the cell's
//! channels in real shared memory: the handshake and the state on `cell/robot/state`, a joint
//! path executed within 1 mrad of its goal, kill -9 of the bridge mid-path (the watchdog
//! stops the arm within 100 ms) and a restarted bridge reporting the true state, the machine
//! holding mock-ur (and the bridge) up mid-path for longer than the watchdog's timeout
//! without tripping it, a protective stop failing the command until `recover`, a dropped
//! connection, and the gripper on the Robotiq socket and on a tool output.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::net::TcpStream;
use std::time::{Duration, Instant};

use cell_harness::{ControllerPorts, TestCell, Tweaks, is_alive, start_mock_ur, wait_for};
use copycell_kinematics::Arm;
use copycell_messages::{RobotCommandMsg, RobotStateMsg};
use copycell_model::{
    CommandId, CommandKind, CommandState, ControlCommand, ControlOutcome, JointPath, JointVector, RobotCommand,
    RobotMode, RobotState, SafetyMode,
};
use copycell_rtde::Value;
use copycell_transport::channels::{ROBOT_COMMAND, ROBOT_STATE};
use copycell_transport::{CellNode, Publisher, Subscriber};
use copycell_ur_bridge::rtde_client::{Client, Setup};

/// One rig at a time: each is two processes with a 50 ms watchdog between them, and the
/// machine has two cores.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A test cell with mock-ur and ur-bridge on the cell's own loopback address.
struct Rig {
    cell: TestCell,
    node: CellNode,
    commands: Publisher<RobotCommandMsg>,
    states: Subscriber<RobotStateMsg>,
    ports: ControllerPorts,
    mock: u32,
    bridge: u32,
    next_id: u64,
}

impl Rig {
    /// mock-ur at `time_scale` with `mock_args`, then the bridge; waits until the program plays.
    fn start(time_scale: f64, mock_args: &[&str]) -> Rig {
        Rig::with(&[&format!("time_scale = {time_scale}")], mock_args)
    }

    /// The same with `[robot]` lines of the test's own.
    fn with(robot: &[&str], mock_args: &[&str]) -> Rig {
        let robot = robot.iter().map(|l| l.to_string()).collect();
        let mut cell = TestCell::with(Tweaks { robot, ..Tweaks::default() });
        let (mock, ports) = start_mock_ur(&mut cell, mock_args);
        let node = cell.node("test");
        let commands = node.publisher(&ROBOT_COMMAND).unwrap();
        let states = node.subscriber(&ROBOT_STATE).unwrap();
        let mut rig = Rig { cell, node, commands, states, ports, mock, bridge: 0, next_id: 0 };
        rig.start_bridge();
        rig.wait_state(Duration::from_secs(10), "the program playing", |s| s.program_running);
        rig
    }

    fn start_bridge(&mut self) {
        let mut cmd = self.cell.command("ur-bridge");
        cmd.args(["run", "--config"]).arg(&self.cell.config_path).args(self.ports.args());
        self.bridge = self.cell.spawn(cmd);
    }

    /// The newest state on the channel within `timeout` that satisfies `f`.
    fn wait_state(&mut self, timeout: Duration, what: &str, f: impl Fn(&RobotState) -> bool) -> RobotState {
        wait_for(timeout, what, || {
            self.commands.maintain().unwrap();
            let mut found = None;
            while let Some(m) = self.states.receive().unwrap() {
                let s = m.to_domain().unwrap();
                if f(&s) {
                    found = Some(s);
                }
            }
            found
        })
    }

    fn send(&mut self, kind: CommandKind) -> CommandId {
        self.next_id += 1;
        let id = CommandId(self.next_id);
        self.commands.publish(|m: &mut RobotCommandMsg| m.fill(&RobotCommand { id, kind })).unwrap();
        id
    }

    /// Waits for command `id` to end, and returns its end state.
    fn outcome(&mut self, id: CommandId, timeout: Duration) -> RobotState {
        self.wait_state(timeout, "the command's end", |s| {
            s.last_command == Some(id) && !matches!(s.command_state, CommandState::Executing)
        })
    }

    /// A raw RTDE reader of mock-ur's arm, beside the bridge.
    fn observer(&self) -> (Client<TcpStream>, copycell_rtde::Recipe) {
        let host = self.cell.config.robot.host.as_str();
        let stream = TcpStream::connect((host, self.ports.rtde)).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut client = Client::new(stream);
        let outputs = ["timestamp", "actual_q", "actual_qd", "runtime_state"].map(String::from).to_vec();
        let connected = client.handshake(&Setup { frequency: Some(500.0), outputs, inputs: vec![] }).unwrap();
        (client, connected.output)
    }
}

fn path(from: JointVector, j: usize, dq: f64, t: f64) -> JointPath {
    cell_harness::smooth_move(from, j, dq, t)
}

/// `kill -<signal>` to each of `pids`, in order.
fn signal(signal: &str, pids: &[u32]) {
    let status =
        std::process::Command::new("kill").arg(format!("-{signal}")).args(pids.iter().map(u32::to_string)).status();
    assert!(status.unwrap().success(), "kill -{signal} {pids:?}");
}

#[test]
fn the_bridge_reports_the_arm_and_executes_a_path_within_a_milliradian() {
    let _serial = serial();
    let mut rig = Rig::start(1.0, &[]);
    let first = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    let home = JointVector::from(rig.cell.config.motion.home_q_rad);
    assert!((first.q - home).amax() < 1e-9, "mock-ur starts at home: {:?}", first.q);
    assert_eq!((first.robot_mode, first.safety_mode), (RobotMode::Running, SafetyMode::Normal));
    // The TCP pose is the flange's, as forward kinematics gives it.
    let flange = Arm::of(rig.cell.config.robot.model).forward(&first.q);
    assert!((first.tcp.0.translation.vector - flange.translation.vector).norm() < 1e-6, "{:?}", first.tcp);
    assert!(first.tcp.0.rotation.angle_to(&flange.rotation) < 1e-6);
    let p = path(first.q, 0, 0.3, 1.0);
    let goal = p.knots().last().unwrap().q;
    let id = rig.send(CommandKind::JointPath(p));
    let end = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(end.command_state, CommandState::Done);
    let off = (end.q - goal).amax();
    assert!(off <= 1e-3, "the path ends {off} rad from its goal");
    // A path beyond the joint speed is refused without moving.
    let id = rig.send(CommandKind::JointPath(path(end.q, 1, 2.0, 1.0)));
    assert_eq!(rig.outcome(id, Duration::from_secs(5)).command_state, CommandState::Rejected);
}

#[test]
fn kill_9_mid_path_the_watchdog_stops_the_arm_and_a_new_bridge_reports_the_true_state() {
    let _serial = serial();
    let mut rig = Rig::start(1.0, &[]);
    let start = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    let (mut observer, recipe) = rig.observer();
    let id = rig.send(CommandKind::JointPath(path(start.q, 0, 1.0, 3.0)));
    rig.wait_state(Duration::from_secs(5), "the arm moving", |s| s.last_command == Some(id) && s.qd[0].abs() > 0.2);
    let mut bridge = rig.cell.take(rig.bridge);
    bridge.kill().unwrap();
    let killed = Instant::now();
    bridge.wait().unwrap();
    // Mock-ur's clock runs at real time here: the program stops within 100 ms of the kill.
    let stopped = loop {
        let v = observer.read_outputs(&recipe).unwrap();
        if v[3] == Value::Uint32(1) {
            break killed.elapsed();
        }
        assert!(killed.elapsed() < Duration::from_secs(1), "the watchdog never stopped the program");
    };
    assert!(stopped < Duration::from_millis(100), "the program stopped {stopped:?} after the kill");
    // And the arm comes to rest.
    let rest = wait_for(Duration::from_secs(3), "the arm at rest", || {
        let v = observer.read_outputs(&recipe).unwrap();
        let (Value::Vector6d(q), Value::Vector6d(qd)) = (v[1], v[2]) else { panic!("fields") };
        qd.iter().all(|x| x.abs() < 1e-9).then_some(JointVector::from(q))
    });
    assert!((rest - start.q).amax() > 0.05, "it had moved before the stop");
    // A new bridge reconnects, reports where the arm really is, and uploads the program again.
    rig.start_bridge();
    let again =
        rig.wait_state(Duration::from_secs(10), "the new bridge's state", |s| s.robot_mode == RobotMode::Running);
    assert!((again.q - rest).amax() < 1e-9, "the true state: {:?} vs {:?}", again.q, rest);
    rig.wait_state(Duration::from_secs(10), "the program playing again", |s| s.program_running);
    let id = rig.send(CommandKind::JointPath(path(rest, 0, -0.2, 1.0)));
    assert_eq!(rig.outcome(id, Duration::from_secs(10)).command_state, CommandState::Done);
}

#[test]
fn the_machine_holding_mock_ur_and_the_bridge_up_mid_path_trips_no_watchdog() {
    let _serial = serial();
    // The demo's 4× clock and the cell's 20 Hz watchdog: 50 ms of real time without a fresh
    // heartbeat would trip it; the bridge takes 100 ms of silence for a lost connection.
    let mut rig = Rig::start(4.0, &[]);
    let start = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    let id = rig.send(CommandKind::JointPath(path(start.q, 0, 0.5, 8.0)));
    rig.wait_state(Duration::from_secs(5), "the arm moving", |s| s.last_command == Some(id) && s.qd[0].abs() > 0.05);
    // mock-ur alone held up for 80 ms: no data packages, so no heartbeats; its clock stands still.
    signal("STOP", &[rig.mock]);
    std::thread::sleep(Duration::from_millis(80));
    signal("CONT", &[rig.mock]);
    std::thread::sleep(Duration::from_millis(300));
    // Both held up, as a virtual machine's host holds up its CPUs: the bridge for 150 ms, then
    // waiting for the stream while mock-ur is held up 20 ms more.
    signal("STOP", &[rig.mock, rig.bridge]);
    std::thread::sleep(Duration::from_millis(150));
    signal("CONT", &[rig.bridge]);
    std::thread::sleep(Duration::from_millis(20));
    signal("CONT", &[rig.mock]);
    let end = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(end.command_state, CommandState::Done, "{end:?}");
    assert!(end.program_running, "the watchdog did not stop the program");
    // The watchdog still guards the link: a bridge held up while mock-ur runs stops the program.
    let (mut observer, recipe) = rig.observer();
    let id = rig.send(CommandKind::JointPath(path(end.q, 0, -0.5, 8.0)));
    rig.wait_state(Duration::from_secs(5), "the arm moving", |s| s.last_command == Some(id) && s.qd[0].abs() > 0.05);
    signal("STOP", &[rig.bridge]);
    let stopped = Instant::now();
    let after = loop {
        if observer.read_outputs(&recipe).unwrap()[3] == Value::Uint32(1) {
            break stopped.elapsed();
        }
        assert!(stopped.elapsed() < Duration::from_secs(1), "the watchdog never stopped the program");
    };
    signal("CONT", &[rig.bridge]);
    assert!(after < Duration::from_millis(100), "the program stopped {after:?} after the bridge");
}

#[test]
fn a_protective_stop_fails_the_command_and_only_recover_clears_it() {
    let _serial = serial();
    // The stop comes 2 s into mock-ur's (4× real time) clock, while the 4 s path runs.
    let mut rig = Rig::start(4.0, &["--protective-stop-at", "2.0"]);
    let start = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    let id = rig.send(CommandKind::JointPath(path(start.q, 0, 0.5, 4.0)));
    let end = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(end.command_state, CommandState::Failed, "{end:?}");
    assert_eq!(end.safety_mode, SafetyMode::ProtectiveStop);
    let id = rig.send(CommandKind::JointPath(path(end.q, 0, 0.1, 1.0)));
    assert_eq!(rig.outcome(id, Duration::from_secs(5)).command_state, CommandState::Rejected);
    // Still stopped a while later: the bridge does not clear it by itself.
    std::thread::sleep(Duration::from_millis(500));
    let s = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    assert_eq!((s.safety_mode, s.program_running), (SafetyMode::ProtectiveStop, false));
    let mut control = rig.node.control_client().unwrap();
    let (replies, reached) = control.send(ControlCommand::Recover, Duration::from_secs(5)).unwrap();
    assert_eq!(reached, 1);
    assert_eq!(replies[0].outcome, ControlOutcome::Done, "{}", replies[0].detail);
    let s = rig.wait_state(Duration::from_secs(10), "the program again", |s| {
        s.safety_mode == SafetyMode::Normal && s.program_running
    });
    let id = rig.send(CommandKind::JointPath(path(s.q, 0, 0.1, 1.0)));
    assert_eq!(rig.outcome(id, Duration::from_secs(10)).command_state, CommandState::Done);
    // With nothing to recover, recover says so.
    let (replies, _) = control.send(ControlCommand::Recover, Duration::from_secs(5)).unwrap();
    assert_eq!(replies[0].outcome, ControlOutcome::Refused, "{}", replies[0].detail);
}

#[test]
fn the_gripper_on_the_robotiq_socket_closes_on_a_primitive_and_lets_go() {
    let _serial = serial();
    let mut rig = Rig::start(4.0, &["--grip-object-width-m", "0.04"]);
    let open = rig.wait_state(Duration::from_secs(10), "the gripper active", |s| s.gripper.width_m > 0.08);
    assert!(!open.gripper.holding);
    let id = rig.send(CommandKind::Gripper { width_m: 0.04, force_n: 20.0 });
    let closed = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(closed.command_state, CommandState::Done);
    assert!(closed.gripper.holding, "the fingers stalled on the 40 mm primitive");
    assert!((closed.gripper.width_m - 0.04).abs() < 0.001, "{}", closed.gripper.width_m);
    let id = rig.send(CommandKind::Gripper { width_m: 0.06, force_n: 20.0 });
    let released = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(released.command_state, CommandState::Done);
    assert!(!released.gripper.holding && (released.gripper.width_m - 0.06).abs() < 0.001);
    assert!(is_alive(rig.bridge));
}

#[test]
fn a_dropped_connection_fails_the_path_and_the_bridge_reconnects_and_goes_on() {
    let _serial = serial();
    // mock-ur drops every RTDE connection 6 s into its (4× real time) clock, while an 8 s path runs.
    let mut rig = Rig::start(4.0, &["--drop-connections-at", "6.0"]);
    let start = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    let id = rig.send(CommandKind::JointPath(path(start.q, 0, 0.5, 8.0)));
    let end = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(end.command_state, CommandState::Failed, "the path cannot go on without its link: {end:?}");
    // Reconnected: the state first, then the program again (the watchdog stopped it meanwhile).
    let back = rig.wait_state(Duration::from_secs(10), "the program again", |s| {
        s.robot_mode == RobotMode::Running && s.program_running
    });
    let id = rig.send(CommandKind::JointPath(path(back.q, 0, -0.2, 2.0)));
    assert_eq!(rig.outcome(id, Duration::from_secs(10)).command_state, CommandState::Done);
}

#[test]
fn a_gripper_on_a_tool_output_closes_and_opens_through_rtde() {
    let _serial = serial();
    let mut rig = Rig::with(&["time_scale = 4.0", "gripper_io = \"tool-outputs\"", "tool_output = 1"], &[]);
    let open = rig.wait_state(Duration::from_secs(2), "a state", |_| true);
    assert!(!open.gripper.holding);
    let id = rig.send(CommandKind::Gripper { width_m: 0.04, force_n: 20.0 });
    let closed = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(closed.command_state, CommandState::Done);
    assert!(closed.gripper.holding && closed.gripper.width_m == 0.0, "{:?}", closed.gripper);
    let id = rig.send(CommandKind::Gripper { width_m: 0.06, force_n: 20.0 });
    let opened = rig.outcome(id, Duration::from_secs(10));
    assert_eq!(opened.command_state, CommandState::Done);
    assert!(!opened.gripper.holding && opened.gripper.width_m > 0.08, "{:?}", opened.gripper);
}

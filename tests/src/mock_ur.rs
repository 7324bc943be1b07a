//! Starting the real `mock-ur` on ports of a test cell's own, which every test of the robot
//! side needs and none should do differently.
//!
//! A port is found free by binding it and letting it go, so two ports found one after the
//! other may be the same one, and a port found free may be taken before mock-ur binds it. Either
//! way mock-ur cannot serve it and exits. [`start_mock_ur`] holds all four ports at once while
//! it finds them, and starts mock-ur again, on other ports, when it exits before it serves.

use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use crate::{TestCell, is_alive};

/// The four ports a controller serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControllerPorts {
    pub rtde: u16,
    pub script: u16,
    pub dashboard: u16,
    pub gripper: u16,
}

impl ControllerPorts {
    /// Four distinct ports free on `host`: each listener is held until all four are found.
    pub fn free_on(host: &str) -> ControllerPorts {
        let listeners: Vec<TcpListener> =
            (0..4).map(|_| TcpListener::bind((host, 0)).expect("a free port on the cell's address")).collect();
        let port = |i: usize| listeners[i].local_addr().expect("a bound listener's address").port();
        ControllerPorts { rtde: port(0), script: port(1), dashboard: port(2), gripper: port(3) }
    }

    /// The flags that give `mock-ur run` or `ur-bridge run` these ports.
    pub fn args(&self) -> Vec<String> {
        [
            ("--rtde-port", self.rtde),
            ("--script-port", self.script),
            ("--dashboard-port", self.dashboard),
            ("--gripper-port", self.gripper),
        ]
        .iter()
        .flat_map(|(flag, port)| [flag.to_string(), port.to_string()])
        .collect()
    }
}

/// How long one start of mock-ur may take to serve its ports.
const START_TIMEOUT: Duration = Duration::from_secs(20);

/// Starts `mock-ur run` with `args` for `cell`, on free ports of the cell's own address, and
/// returns its pid and ports once it serves all four. A start whose process exits first (a
/// port taken), or does not serve within [`START_TIMEOUT`] (it is then killed), is made again
/// on other ports, three times in all. mock-ur's log goes to `mock-ur-N.log` in the cell's
/// folder, and a failure quotes the last one.
pub fn start_mock_ur(cell: &mut TestCell, args: &[&str]) -> (u32, ControllerPorts) {
    const ATTEMPTS: usize = 3;
    let host = cell.config.robot.host.clone();
    let dir = cell.dir.clone();
    let log_path = |attempt: usize| dir.join(format!("mock-ur-{attempt}.log"));
    for attempt in 1..=ATTEMPTS {
        let ports = ControllerPorts::free_on(&host);
        let log = std::fs::File::create(log_path(attempt)).expect("mock-ur's log file");
        let mut cmd = cell.command("mock-ur");
        cmd.args(["run", "--config"]).arg(&cell.config_path).args(ports.args()).args(args).stderr(log);
        let pid = cell.spawn(cmd);
        // The gripper socket is bound last: once it answers, and mock-ur still runs, every
        // socket is mock-ur's.
        let deadline = Instant::now() + START_TIMEOUT;
        while is_alive(pid) && Instant::now() < deadline {
            if TcpStream::connect((host.as_str(), ports.gripper)).is_ok() && is_alive(pid) {
                return (pid, ports);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let alive = is_alive(pid);
        eprintln!("mock-ur did not serve {ports:?} on {host} (attempt {attempt} of {ATTEMPTS}, alive: {alive})");
        // One that runs without serving is stopped before the next start.
        let mut child = cell.take(pid);
        let _ = child.kill();
        let _ = child.wait();
    }
    let log = std::fs::read_to_string(log_path(ATTEMPTS)).unwrap_or_default();
    panic!("mock-ur did not serve its ports in {ATTEMPTS} attempts; its last log:\n{log}");
}

//! The harness of the process tests: an isolated cell instance per test.
//!
//! [`TestCell`] writes a `cell.toml` into a fresh temporary folder, pointing at the
//! repository's `config/` files, under a prefix no other test uses (`cct…_`), with fast
//! polling and restarts. Its processes are real binaries from the same `target/` folder as
//! the test; on drop every process it started is killed and every shared-memory file of
//! its prefix is removed.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod mock_ur;
pub use mock_ur::{ControllerPorts, start_mock_ur};

use copycell_config::CellConfig;
use copycell_transport::testing::unique_prefix;
use copycell_transport::{CellNode, IceoryxConfig, SignalHandling, cleanup, iceoryx2_config};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().expect("the repository exists")
}

/// A binary of the workspace, from the `target/<profile>/` folder this test runs from.
/// `cargo test --workspace` builds it because its own package has integration tests.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its path");
    let dir =
        exe.parent().and_then(|d| if d.ends_with("deps") { d.parent() } else { Some(d) }).expect("a target folder");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is not built: run the tests with `cargo test --workspace` (it builds every binary)",
        path.display()
    );
    path
}

/// Extra `cell.toml` lines a test wants (appended under their section headers).
#[derive(Default, Clone)]
pub struct Tweaks {
    pub perception: Vec<String>,
    pub restart: Vec<String>,
    pub planner: Vec<String>,
    /// `[robot]` lines; the test cell runs the mocks at 50× real time unless one sets
    /// `time_scale`, and on a loopback address of its own (127.0.0.2 …) unless one sets `host`,
    /// so that tests running side by side never share a controller port.
    pub robot: Vec<String>,
}

pub struct TestCell {
    pub dir: PathBuf,
    pub prefix: String,
    pub config_path: PathBuf,
    pub config: CellConfig,
    pub ice: IceoryxConfig,
    children: Vec<Child>,
}

impl TestCell {
    pub fn new() -> TestCell {
        TestCell::with(Tweaks::default())
    }

    /// A cell of its own with `tweaks`. Its motion stops the arm after 2 s without robot
    /// state, not the cell's 0.5 s: tests run whole cells side by side on two cores, where a
    /// process is sometimes not scheduled for half a second, and the stop that follows waits
    /// for an operator. The executive's own tests hold the 0.5 s rule.
    pub fn with(tweaks: Tweaks) -> TestCell {
        let prefix = unique_prefix();
        let dir = std::env::temp_dir().join(format!("copycell-test-{}", prefix.trim_end_matches('_')));
        std::fs::create_dir_all(&dir).expect("a temporary folder");
        let config_dir = repo().join("config");
        let text = format!(
            r#"[cell]
prefix = "{prefix}"
iceoryx2_config = "{ice}"
var_dir = "{var}"

[perception]
library = "{config}/objects.toml"
target_camera = "{config}/demo/target-camera.json"
layout_camera = "{config}/demo/layout-camera.json"
{perception}

[restart]
initial_backoff_ms = 20
max_backoff_ms = 200
stop_grace_ms = 3000
term_grace_ms = 1000
{restart}

[planner]
{planner}

[robot]
{robot}

[motion]
urdf = "{config}/ur5.urdf"
state_timeout_s = 2.0

[log]
level = "info"
"#,
            ice = config_dir.join("iceoryx2.toml").display(),
            var = dir.join("var").display(),
            config = config_dir.display(),
            perception = perception_lines(&tweaks.perception),
            restart = tweaks.restart.join("\n"),
            planner = tweaks.planner.join("\n"),
            robot = robot_lines(&tweaks.robot, &prefix, &config_dir),
        );
        let config_path = dir.join("cell.toml");
        std::fs::write(&config_path, text).expect("cell.toml written");
        let config = CellConfig::from_str(
            &std::fs::read_to_string(&config_path).expect("readable"),
            &config_path,
            &Default::default(),
        )
        .expect("the test configuration is valid");
        let ice = iceoryx2_config(&config).expect("iceoryx2 configuration");
        TestCell { dir, prefix, config_path, config, ice, children: Vec::new() }
    }

    /// A node of the test itself, to read and write the cell's channels.
    pub fn node(&self, name: &str) -> CellNode {
        CellNode::new(name, &self.ice, SignalHandling::Own).expect("test node")
    }

    /// A command for a workspace binary, with this cell's prefix in its environment.
    ///
    /// The process gets SIGTERM (and stops as on any stop request) when the thread that
    /// starts it ends. A test that panics drops its cell and stops its processes itself, but
    /// a test binary that aborts (a stack overflow, say) runs no drop: without this its
    /// processes would run on, holding every file descriptor they inherited.
    pub fn command(&self, binary_name: &str) -> Command {
        let mut cmd = Command::new(binary(binary_name));
        cmd.env(copycell_config::PREFIX_ENV, &self.prefix).env_remove("RUST_LOG").current_dir(&self.dir);
        copycell_process::child::stop_with_parent(&mut cmd);
        cmd
    }

    /// Starts a process that the cell owns; it is killed when the test ends.
    pub fn spawn(&mut self, mut cmd: Command) -> u32 {
        let child = cmd.stdin(Stdio::null()).spawn().expect("the process starts");
        let pid = child.id();
        self.children.push(child);
        pid
    }

    /// Takes back a started process (to wait for it or signal it).
    pub fn take(&mut self, pid: u32) -> Child {
        let i = self.children.iter().position(|c| c.id() == pid).expect("a started process");
        self.children.remove(i)
    }

    /// Drops `name` into the inbox atomically (written beside it, then renamed).
    pub fn drop_into_inbox(&self, name: &str, contents: &[u8]) -> PathBuf {
        let inbox = self.config.inbox_dir();
        std::fs::create_dir_all(&inbox).expect("inbox");
        let tmp = inbox.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, contents).expect("written");
        let dest = inbox.join(name);
        std::fs::rename(&tmp, &dest).expect("renamed");
        dest
    }

    /// The shared-memory files of this cell's prefix that exist now.
    pub fn shm_files(&self) -> Vec<PathBuf> {
        cleanup::files(&self.ice)
    }
}

impl Default for TestCell {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for TestCell {
    fn drop(&mut self) {
        for child in &mut self.children {
            // SIGINT first, so a supervisor stops its own children in order.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for child in &mut self.children {
            while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        std::thread::sleep(Duration::from_millis(50));
        cleanup::remove_all(&self.ice);
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Polls `f` every 10 ms until it returns `Some`, or panics after `timeout` with `what`.
pub fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {} s waiting for {what}", timeout.as_secs_f64());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Whether a process with `pid` exists (and is not a zombie we own).
pub fn is_alive(pid: u32) -> bool {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Field 3 is the state; Z (zombie) and X (dead) do not count.
    stat.rsplit_once(") ").map(|(_, rest)| !rest.starts_with('Z') && !rest.starts_with('X')).unwrap_or(false)
}

/// CPU time (user + system) a process has used, in clock ticks, from /proc.
pub fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = stat.rsplit_once(") ")?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the name: state is field 3, utime 14 and stime 15 (1-based in proc(5)).
    Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
}

/// The `[perception]` lines of a test cell: `tweaks`, plus fast inbox polling (20 ms, files
/// settled for 40 ms) where `tweaks` set none.
fn perception_lines(tweaks: &[String]) -> String {
    let sets = |key: &str| tweaks.iter().any(|l| l.trim_start().starts_with(key));
    let mut lines = tweaks.to_vec();
    if !sets("inbox_poll_ms") {
        lines.push("inbox_poll_ms = 20".into());
    }
    if !sets("inbox_settle_ms") {
        lines.push("inbox_settle_ms = 40".into());
    }
    lines.join("\n")
}

/// The `[robot]` lines of a test cell: `tweaks`, plus a 50× time scale and a loopback host of
/// the cell's own where `tweaks` set none.
fn robot_lines(tweaks: &[String], prefix: &str, config_dir: &Path) -> String {
    let sets = |key: &str| tweaks.iter().any(|l| l.trim_start().starts_with(key));
    let mut lines = tweaks.to_vec();
    if !sets("time_scale") {
        lines.push("time_scale = 50.0".into());
    }
    if !sets("host") {
        let n = prefix.bytes().fold(0u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
        lines.push(format!("host = \"127.0.0.{}\"", 2 + n % 250));
    }
    if !sets("control_script") {
        lines.push(format!("control_script = \"{}\"", config_dir.join("ur5_control.script").display()));
    }
    lines.join("\n")
}

/// A scripted robot for tests of the executive: it carries out each command at once (a
/// path puts the arm at its last knot, a gripper move closing on a width below the current
/// one holds) and reports it done. Not a simulation: `mock-robot` is the cell's.
pub struct ScriptedRobot {
    pub state: copycell_model::RobotState,
}

impl ScriptedRobot {
    /// Idle at `q`, normal, program running, gripper open and empty.
    pub fn at(q: copycell_model::JointVector) -> ScriptedRobot {
        use copycell_model::{CommandState, GripperState, Pose, RobotMode, RobotState, SafetyMode};
        ScriptedRobot {
            state: RobotState {
                q,
                qd: Default::default(),
                tcp: Pose::identity(),
                gripper: GripperState { width_m: 0.085, holding: false },
                robot_mode: RobotMode::Running,
                safety_mode: SafetyMode::Normal,
                program_running: true,
                last_command: None,
                command_state: CommandState::None,
            },
        }
    }

    pub fn execute(&mut self, command: &copycell_model::RobotCommand) {
        use copycell_model::{CommandKind, CommandState};
        match &command.kind {
            CommandKind::JointPath(path) => {
                if let Some(last) = path.knots().last() {
                    self.state.q = last.q;
                }
            }
            CommandKind::Gripper { width_m, .. } => {
                self.state.gripper.holding = *width_m < self.state.gripper.width_m;
                self.state.gripper.width_m = *width_m;
            }
            CommandKind::Stop | CommandKind::Hold => {}
        }
        self.state.last_command = Some(command.id);
        self.state.command_state = CommandState::Done;
    }
}

/// A smooth rest-to-rest move of joint `joint` by `dq` rad over `t` s (smoothstep, knots
/// 10 ms apart): peak speed 1.5 dq / t, peak acceleration 6 dq / t². The robot-side tests'
/// one test path.
pub fn smooth_move(from: copycell_model::JointVector, joint: usize, dq: f64, t: f64) -> copycell_model::JointPath {
    use copycell_model::{JointPath, JointVector, Knot};
    let steps = (t / 0.01).ceil() as usize;
    let knots = (0..=steps)
        .map(|i| {
            let s = i as f64 / steps as f64;
            let mut q = from;
            q[joint] += dq * (3.0 * s * s - 2.0 * s * s * s);
            let mut qd = JointVector::zeros();
            qd[joint] = dq * (6.0 * s - 6.0 * s * s) / t;
            Knot { t: s * t, q, qd }
        })
        .collect();
    JointPath::new(knots).expect("a smoothstep's knots are well formed")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A process started by a thread that ends without stopping it (as every thread does
    /// when a test binary aborts) is stopped all the same.
    #[test]
    fn a_process_stops_when_the_thread_that_started_it_ends() {
        let cell = TestCell::new();
        let mut cmd = cell.command("perception");
        cmd.arg("run").arg("--config").arg(&cell.config_path).stdin(Stdio::null()).stderr(Stdio::piped());
        let (mut child, log) = std::thread::spawn(move || {
            let mut child = cmd.spawn().expect("perception starts");
            // The thread ends once the process runs: its node up and its stop handler set,
            // as its log says once it watches the inbox.
            let mut log = std::io::BufRead::lines(std::io::BufReader::new(child.stderr.take().expect("piped")));
            let watching = log.by_ref().map_while(Result::ok).any(|line| line.contains("watching"));
            (child, watching.then_some(log))
        })
        .join()
        .expect("spawned");
        assert!(log.is_some(), "perception ended before it watched its inbox");
        let deadline = Instant::now() + Duration::from_secs(20);
        let exited = loop {
            if let Some(status) = child.try_wait().expect("perception's status") {
                break status;
            }
            if Instant::now() > deadline {
                // Not left running: it would hold the test's output open.
                let _ = child.kill();
                let _ = child.wait();
                panic!("perception still ran 20 s after the thread that started it ended");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        // It stopped on its signal, as on a stop request: in order, and with success.
        assert!(exited.success(), "perception exited with {exited}");
    }
}

//! The operator's tools against real cells: `status` (text, JSON, exit 3 without a cell),
//! `top` in a real pseudo-terminal, `record` of a 500 Hz state stream without a lost message,
//! `export --csv`, and the replay contract: a recorded build's scene replayed into a fresh
//! planner gives the recorded plan, and its plan and robot state replayed into a fresh motion
//! give the recorded commands up to where they depend on timing.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::{Read, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cell_harness::{TestCell, binary, repo, wait_for};
use copycell_messages::json::from_json;
use copycell_messages::{PlanMsg, RobotCommandMsg};
use copycell_model::Outcome;
use copycell_transport::channels::{EXECUTION, PLAN, ROBOT_COMMAND, ROBOT_STATE, SUPERVISOR};
use serde_json::Value;

const TIMEOUT: Duration = Duration::from_secs(30);

fn run(cell: &TestCell, args: &[&str]) -> (i32, String, String) {
    let out = cell.command("copycell").args(args).arg("--config").arg(&cell.config_path).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `copycell <args>` on a file argument (no --config).
fn tool(cell: &TestCell, args: &[&str]) -> (i32, String, String) {
    let out = cell.command("copycell").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn up(cell: &mut TestCell, extra: &[&str]) -> u32 {
    let mut cmd = cell.command("copycell");
    cmd.arg("up").arg("--config").arg(&cell.config_path).arg("--quiet").args(extra).stdout(Stdio::null());
    cell.spawn(cmd)
}

/// Waits until the cell's supervisor reports every process alive.
fn wait_until_up(cell: &TestCell) {
    let node = cell.node("test");
    let table = node.subscriber(&SUPERVISOR).unwrap();
    wait_for(TIMEOUT, "every process alive", || {
        let t = table.latest().ok()??.to_domain().ok()?;
        (t.processes.len() >= 4 && t.processes.iter().all(|p| p.alive)).then_some(())
    });
}

#[test]
fn status_says_when_no_cell_runs_and_exits_3() {
    let cell = TestCell::new();
    let (code, text, _) = run(&cell, &["status", "--window-ms", "200"]);
    assert_eq!(code, 3, "{text}");
    assert!(text.starts_with(&format!("no cell is running under prefix `{}`", cell.prefix)), "{text}");
    let (code, json, _) = run(&cell, &["status", "--json", "--window-ms", "200"]);
    assert_eq!(code, 3);
    let v: Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["cell_running"], false);
    assert_eq!(v["channels"].as_array().unwrap().len(), 6);
    assert_eq!(v["channels"][0]["tapped"], false);
    // Asking left nothing behind.
    assert!(cell.shm_files().is_empty(), "{:?}", cell.shm_files());
}

#[test]
fn status_reports_processes_channels_and_the_robot_and_takes_nothing_from_the_cell() {
    let mut cell = TestCell::new();
    up(&mut cell, &[]);
    wait_until_up(&cell);
    let node = cell.node("test");
    let states = node.subscriber(&ROBOT_STATE).unwrap();
    wait_for(TIMEOUT, "robot state", || states.latest().ok()?.map(|_| ()));

    let (code, json, err) = run(&cell, &["status", "--json"]);
    assert_eq!(code, 0, "{json}{err}");
    let v: Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["cell_running"], true);
    assert!(v["supervisor_pid"].as_i64().unwrap() > 0);
    let names: Vec<&str> = v["processes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["perception", "planner", "motion", "mock-robot"]);
    for p in v["processes"].as_array().unwrap() {
        assert_eq!(p["alive"], true, "{p}");
        assert!(p["pid"].as_u64().unwrap() > 0 && p["uptime_s"].as_f64().unwrap() >= 0.0, "{p}");
    }
    let channel = |name: &str| v["channels"].as_array().unwrap().iter().find(|c| c["name"] == name).unwrap().clone();
    let state = channel("cell/robot/state");
    assert_eq!((state["tapped"].clone(), state["publishers"].clone()), (Value::Bool(true), Value::from(1)));
    // motion, the supervisor and this test read it; the tool's own tap is not counted.
    assert_eq!(state["subscribers"], 3, "{state}");
    let rate = state["rate_hz"].as_f64().unwrap();
    assert!((60.0..=200.0).contains(&rate), "the mock publishes at 125 Hz: {state}");
    assert!(state["latency_p50_us"].as_f64().unwrap() <= state["latency_p99_us"].as_f64().unwrap());
    assert!(state["last_age_ms"].as_f64().unwrap() < 500.0, "{state}");
    assert_eq!(channel("cell/supervisor")["publishers"], 1);
    assert_eq!(v["robot"]["mode"], "Running");
    assert_eq!(v["robot"]["safety_mode"], "Normal");
    assert_eq!(v["robot"]["q_rad"].as_array().unwrap().len(), 6);

    // The text form says the same.
    let (code, text, _) = run(&cell, &["status", "--window-ms", "300"]);
    assert_eq!(code, 0);
    assert!(text.starts_with(&format!("cell `{}` is running", cell.prefix)), "{text}");
    assert!(text.contains("mock-robot   alive") && text.contains("cell/robot/state"), "{text}");
    assert!(text.contains("robot: mode Running, safety Normal"), "{text}");

    // The tools' taps are gone with them: the cell's readers are as before.
    let tap_gone = || {
        let t = node.tap(&ROBOT_STATE).ok()?;
        (t.subscribers() == 4).then_some(())
    };
    wait_for(TIMEOUT, "the status tool's tap to be gone", tap_gone);
}

/// A pseudo-terminal of 120×40: the master side, and the slave side for a child's stdio.
fn pty() -> (std::fs::File, OwnedFd) {
    let (mut master, mut slave) = (0, 0);
    let size = libc::winsize { ws_row: 40, ws_col: 120, ws_xpixel: 0, ws_ypixel: 0 };
    // SAFETY: openpty writes two fds into the valid ints we pass; the size is read only.
    let rc = unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), &size) };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: both fds were just opened and are owned by nothing else.
    unsafe { (std::fs::File::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) }
}

#[test]
fn top_draws_the_cell_in_a_terminal_and_quits_on_q() {
    let mut cell = TestCell::new();
    up(&mut cell, &[]);
    wait_until_up(&cell);
    let (mut master, slave) = pty();
    let mut child = cell
        .command("copycell")
        .args(["top", "--config"])
        .arg(&cell.config_path)
        .env("TERM", "xterm-256color")
        .stdin(Stdio::from(slave.try_clone().unwrap()))
        .stdout(Stdio::from(slave.try_clone().unwrap()))
        .stderr(Stdio::from(slave))
        .spawn()
        .unwrap();
    let screen = Arc::new(Mutex::new(Vec::new()));
    let reader = {
        let screen = screen.clone();
        let mut master = master.try_clone().unwrap();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = master.read(&mut buf) {
                if n == 0 {
                    break;
                }
                screen.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        })
    };
    let seen = |what: &str| String::from_utf8_lossy(&screen.lock().unwrap()).contains(what);
    wait_for(TIMEOUT, "top to draw the channels and processes", || {
        (seen("cell/robot/state") && seen("mock-robot") && seen("running")).then_some(())
    });
    // Redrawn at 5 Hz: the screen keeps coming.
    let before = screen.lock().unwrap().len();
    std::thread::sleep(Duration::from_millis(1000));
    assert!(screen.lock().unwrap().len() > before, "top stopped redrawing");
    master.write_all(b"q").unwrap();
    let status = wait_for(Duration::from_secs(5), "top to quit on q", || child.try_wait().unwrap());
    assert!(status.success(), "{status:?}");
    drop(master);
    let _ = reader;
}

/// The path of a file in the test's folder.
fn file(cell: &TestCell, name: &str) -> PathBuf {
    cell.dir.join(name)
}

#[test]
fn recording_a_500_hz_state_stream_loses_nothing_and_exports_as_a_table() {
    let mut cell = TestCell::new();
    let mut robot = cell.command("mock-robot");
    robot.args(["run", "--time-scale", "1", "--state-hz", "500", "--config"]).arg(&cell.config_path);
    cell.spawn(robot);
    let node = cell.node("test");
    let states = node.subscriber(&ROBOT_STATE).unwrap();
    wait_for(TIMEOUT, "mock-robot's state", || states.latest().ok()?.map(|_| ()));

    let out = file(&cell, "run.mcap");
    let out_s = out.to_str().unwrap();
    let (code, _, err) = run(&cell, &["record", "--out", out_s, "--duration-s", "3"]);
    assert_eq!(code, 0, "{err}");
    let (code, report, err) = tool(&cell, &["record", "--check", out_s]);
    assert_eq!(code, 0, "{report}{err}");
    assert!(report.contains("no message lost"), "{report}");
    let line = report.lines().find(|l| l.contains("cell/robot/state")).unwrap();
    let count: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(count >= 1200, "3 s at 500 Hz, at least 80 % of it: {line}");
    assert!(line.contains(": 0 lost, 0 out of order"), "{line}");

    // The same recording as a table: one row per message, every joint a column.
    let csv = file(&cell, "state.csv");
    let (code, _, err) =
        tool(&cell, &["export", out_s, "--channel", "cell/robot/state", "--csv", "--out", csv.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let table = std::fs::read_to_string(&csv).unwrap();
    let mut rows = table.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    assert_eq!(&header[..2], ["log_time_ns", "publish_time_ns"]);
    for column in ["q.0", "q.5", "header.sequence", "tcp.position.2", "robot_mode"] {
        assert!(header.contains(&column), "{column} missing from {header:?}");
    }
    assert_eq!(rows.clone().count() as u64, count);
    let q1 = header.iter().position(|h| *h == "q.1").unwrap();
    let first: Vec<&str> = rows.next().unwrap().split(',').collect();
    assert!((first[q1].parse::<f64>().unwrap() + std::f64::consts::FRAC_PI_2).abs() < 1e-6, "home q1 = -90°");

    // Replay never mixes with a live sender, nor sends commands unasked.
    let config = cell.config_path.to_str().unwrap();
    let (code, _, err) = tool(&cell, &["replay", out_s, "--only", "cell/robot/state", "--config", config]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("cell/robot/state: 1 publisher(s) of the cell publish on it already"), "{err}");
    let (code, _, err) = tool(&cell, &["replay", out_s, "--only", "cell/robot/command", "--config", config]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("replayed commands would move the arm"), "{err}");

    // Bad input names the file and exits 2.
    std::fs::write(&csv, "not an mcap").unwrap();
    let (code, _, err) = tool(&cell, &["record", "--check", csv.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("state.csv: not a readable MCAP file"), "{err}");
    let (code, _, err) = tool(&cell, &["export", out_s, "--channel", "cell/nothing", "--csv"]);
    assert_eq!(code, 2);
    assert!(err.contains("no message on channel cell/nothing"), "{err}");
}

/// The recorded messages of `channel`, decoded.
fn recorded<M: copycell_messages::Message>(path: &Path, channel: &str) -> Vec<Box<M>> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == channel)
        .map(|m| from_json::<M>(&m.data).unwrap())
        .collect()
}

/// A plan's JSON form without what differs from run to run: the header and the planning time.
fn plan_content(p: &PlanMsg) -> Value {
    let mut v: Value = serde_json::from_slice(&copycell_messages::json::to_json(p)).unwrap();
    v.as_object_mut().unwrap().remove("header");
    v.as_object_mut().unwrap().remove("elapsed_ms");
    v
}

/// A command's JSON form without its header and id.
fn command_content(c: &RobotCommandMsg) -> Value {
    let mut v: Value = serde_json::from_slice(&copycell_messages::json::to_json(c)).unwrap();
    v.as_object_mut().unwrap().remove("header");
    v.as_object_mut().unwrap().remove("command_id");
    v
}

/// Replays `channels` of `recording` into `cell` at `speed`, in the background.
fn replay(cell: &mut TestCell, recording: &Path, channels: &str, speed: &str) -> u32 {
    let mut cmd = cell.command("copycell");
    cmd.arg("replay").arg(recording).args(["--only", channels, "--speed", speed, "--hold-s", "30", "--allow-motion"]);
    cmd.arg("--config");
    cmd.arg(&cell.config_path);
    cmd.stderr(Stdio::null());
    cell.spawn(cmd)
}

/// A child killed and reaped if the test ends first: a failed assertion must not leave a
/// recorder running (holding, among others, whatever file locks the test runner held).
struct Reaped(std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_recorded_build_replays_into_a_fresh_planner_and_a_fresh_motion() {
    // Record the demo's build: the recorder taps every channel of a running cell, then the
    // scene is queued.
    let mut recorded_cell = TestCell::new();
    up(&mut recorded_cell, &[]);
    wait_until_up(&recorded_cell);
    let recording = file(&recorded_cell, "build.mcap");
    let mut recorder = recorded_cell.command("copycell");
    recorder.arg("record").arg("--out").arg(&recording).arg("--config").arg(&recorded_cell.config_path);
    let mut recorder = Reaped(recorder.stdin(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = recorder.0.stderr.take().unwrap();
    // Read the recorder's every line, to its end, so that it never writes into a closed pipe.
    std::thread::spawn(move || {
        for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)).map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut tapped = 0;
    while tapped < 6 {
        let line = rx.recv_timeout(TIMEOUT).unwrap();
        tapped += usize::from(line.starts_with("recording cell/"));
    }
    let node = recorded_cell.node("test");
    let executions = node.subscriber(&EXECUTION).unwrap();
    copycell_supervisor::scene_input::prepare(
        &repo().join("config/demo"),
        &recorded_cell.config,
        binary("perception").parent().unwrap(),
    )
    .unwrap();
    wait_for(Duration::from_secs(60), "the demo built", || {
        let e = executions.receive().ok()??.to_domain().ok()?;
        (e.outcome == Outcome::BuildDone).then_some(())
    });
    // SAFETY: a plain signal to our own child.
    unsafe { libc::kill(recorder.0.id() as libc::pid_t, libc::SIGINT) };
    assert!(recorder.0.wait().unwrap().success());
    let (code, report, _) = tool(&recorded_cell, &["record", "--check", recording.to_str().unwrap()]);
    assert_eq!(code, 0, "{report}");
    let plans = recorded::<PlanMsg>(&recording, PLAN.name);
    let commands = recorded::<RobotCommandMsg>(&recording, ROBOT_COMMAND.name);
    assert!(!plans.is_empty() && commands.len() > 10, "{report}");

    // The scene into a fresh planner: the same plan.
    let mut fresh = TestCell::new();
    let mut planner = fresh.command("planner");
    planner.args(["run", "--config"]).arg(&fresh.config_path);
    fresh.spawn(planner);
    let node = fresh.node("test");
    let plan_sub = node.subscriber(&PLAN).unwrap();
    replay(&mut fresh, &recording, "cell/scene", "1");
    let plan = wait_for(TIMEOUT, "the fresh planner's plan", || plan_sub.receive().ok()?);
    assert_eq!(plan_content(&plan), plan_content(plans.last().unwrap()));
    assert_eq!(plan.plan_id(), plans.last().unwrap().plan_id());
    drop(fresh);

    // The scene, plan and robot state into a fresh motion: the same commands, up to where
    // they depend on timing (each next command waits for the robot side to acknowledge the
    // last by its id, and a fresh motion's ids are new). The test cell's mock runs at 50×, so
    // the arm grasps within ~0.1 s of the first command: at a fifth of the speed, the fresh
    // motion plans its build (~0.1 s) before the replayed arm has moved.
    let mut fresh = TestCell::new();
    let node = fresh.node("test");
    let command_sub = node.subscriber(&ROBOT_COMMAND).unwrap();
    let mut motion = fresh.command("motion");
    motion.args(["run", "--config"]).arg(&fresh.config_path);
    fresh.spawn(motion);
    std::thread::sleep(Duration::from_millis(500));
    replay(&mut fresh, &recording, "cell/scene,cell/plan,cell/robot/state", "0.2");
    let first = wait_for(TIMEOUT, "the fresh motion's first command", || command_sub.receive().ok()?);
    let mut replayed = vec![command_content(&first)];
    let quiet_until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < quiet_until {
        while let Some(c) = command_sub.receive().unwrap() {
            replayed.push(command_content(&c));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let matching = replayed.iter().zip(&commands).take_while(|(a, b)| **a == command_content(b)).count();
    assert!(
        matching >= 1 && matching == replayed.len(),
        "a command differs:\n{}\n{}",
        replayed[0],
        command_content(&commands[0])
    );
    eprintln!("{matching} of {} replayed commands match the recorded ones, in order", replayed.len());
}

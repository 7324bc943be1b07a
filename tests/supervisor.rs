//! The supervisor with real processes: restart after kill -9, ordered stop on Ctrl-C,
//! `--once` exit codes, and operator commands.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::Duration;

use cell_harness::{TestCell, Tweaks, is_alive, wait_for};
use copycell_messages::SupervisorMsg;
use copycell_model::{ContentId, LayoutPrimitive, ProcessStatus, Scene};
use copycell_transport::Subscriber;
use copycell_transport::channels::{SCENE, SUPERVISOR};

const TIMEOUT: Duration = Duration::from_secs(20);

/// A small valid scene; `name` makes its content (and id) unique.
fn scene_json(name: &str) -> String {
    format!(
        r#"{{"format": "assembly-scene/1", "name": "{name}", "table_z": 0.0, "epsilon_m": 0.01,
        "library": [{{"type": "cube-40", "size": [0.04, 0.04, 0.04], "mass_kg": 0.04}}],
        "layout": [{{"id": "L0", "type": "cube-40", "pose": {{"position": [0.4, -0.3, 0.02], "quat_xyzw": [0, 0, 0, 1]}}}}],
        "target": [{{"type": "cube-40", "score": 0.99, "pose": {{"position": [0.5, 0.2, 0.02], "quat_xyzw": [0, 0, 0, 1]}}}}]}}"#
    )
}

fn up(cell: &mut TestCell, extra: &[&str]) -> u32 {
    let mut cmd = cell.command("copycell");
    cmd.arg("up").arg("--config").arg(&cell.config_path).arg("--quiet").args(extra).stdout(Stdio::null());
    cell.spawn(cmd)
}

fn process(table: &Subscriber<SupervisorMsg>, name: &str) -> Option<ProcessStatus> {
    let t = table.latest().ok()??.to_domain().ok()?;
    t.processes.into_iter().find(|p| p.name == name)
}

#[test]
fn a_killed_child_is_restarted_and_its_channel_works_again() {
    let mut cell = TestCell::new();
    up(&mut cell, &[]);
    let node = cell.node("test");
    let table = node.subscriber(&SUPERVISOR).unwrap();
    let scenes = node.subscriber(&SCENE).unwrap();
    let mut last = None;
    let first_pid = wait_for(TIMEOUT, "perception running", || {
        last = process(&table, "perception").or(last.take());
        last.as_ref().filter(|p| p.alive).and_then(|p| p.pid)
    });
    cell.drop_into_inbox("first.json", scene_json("first").as_bytes());
    let (first_id, first_epoch) = wait_for(TIMEOUT, "the first scene", || {
        scenes.receive().unwrap().map(|m| (m.scene_id(), m.header.sender_epoch_ns))
    });

    unsafe { libc::kill(first_pid as libc::pid_t, libc::SIGKILL) };
    let restarted = wait_for(TIMEOUT, "perception restarted", || {
        let p = process(&table, "perception")?;
        (p.alive && p.pid.is_some_and(|pid| pid != first_pid)).then_some(p)
    });
    assert_eq!(restarted.restarts, 1);
    assert!(!is_alive(first_pid), "the killed process was reaped");
    assert_eq!(restarted.last_exit.and_then(|e| e.signal), Some(libc::SIGKILL));

    // The restarted perception republishes the same scene id, from a new sender epoch …
    let (again_id, again_epoch) = wait_for(TIMEOUT, "the scene republished", || {
        scenes.receive().unwrap().map(|m| (m.scene_id(), m.header.sender_epoch_ns))
    });
    assert_eq!(again_id, first_id);
    assert_ne!(again_epoch, first_epoch);
    // … and takes new scenes.
    cell.drop_into_inbox("second.json", scene_json("second").as_bytes());
    let second: ContentId = wait_for(TIMEOUT, "the second scene", || scenes.receive().unwrap().map(|m| m.scene_id()));
    assert_ne!(second, first_id);
}

#[test]
fn ctrl_c_stops_every_process_and_leaves_no_shared_memory() {
    let mut cell = TestCell::new();
    let sup = up(&mut cell, &[]);
    let pid = {
        let node = cell.node("test");
        let table = node.subscriber(&SUPERVISOR).unwrap();
        let scenes = node.subscriber(&SCENE).unwrap();
        let pid = wait_for(TIMEOUT, "perception running", || {
            process(&table, "perception").filter(|p| p.alive).and_then(|p| p.pid)
        });
        // Perception is fully up (its signal handling too) once it has published a scene.
        cell.drop_into_inbox("up.json", scene_json("up").as_bytes());
        wait_for(TIMEOUT, "a scene from perception", || scenes.receive().unwrap().map(|_| ()));
        pid
    };
    assert!(!cell.shm_files().is_empty(), "a running cell has shared memory");
    let mut supervisor = cell.take(sup);
    unsafe { libc::kill(sup as libc::pid_t, libc::SIGINT) };
    let status = wait_for(TIMEOUT, "the supervisor to exit", || supervisor.try_wait().unwrap());
    assert!(status.success(), "{status:?}");
    assert!(!is_alive(pid), "perception was stopped");
    let left = cell.shm_files();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

fn once(cell: &TestCell, scene: &std::path::Path) -> (i32, String) {
    once_with(cell, scene, &[])
}

fn once_with(cell: &TestCell, scene: &std::path::Path, extra: &[&str]) -> (i32, String) {
    let out = cell
        .command("copycell")
        .arg("up")
        .arg("--config")
        .arg(&cell.config_path)
        .arg("--quiet")
        .arg("--once")
        .arg("--once-timeout-s")
        .arg("60")
        .arg("--scene")
        .arg(scene)
        .args(extra)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

/// The build summary says the demo was planned with three hidden primitives inferred, built
/// within 2 mm of the plan, standing, and where its picture is.
fn summary_holds(text: &str, what: &str) {
    assert!(text.contains("8 detected and 3 inferred"), "{what}: {text}");
    assert!(text.contains("stands: yes"), "{what}: {text}");
    // The built line ends with its error: any fault (a primitive not placed, picked twice, a
    // world of another build) would follow it after a semicolon.
    let built = text.lines().find(|l| l.contains("built: final error")).unwrap_or_default();
    assert!(!built.contains(';'), "{what}: faults in the build: {built}");
    let max_mm: f64 = text
        .split("final error against the plan: max ")
        .nth(1)
        .and_then(|rest| rest.split(" mm").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{what}: no final error in {text}"));
    assert!(max_mm < 2.0, "{what}: the built structure is {max_mm} mm from the plan");
    assert!(text.contains("first robot command +") && text.contains("since the robot side started"), "{what}: {text}");
}

#[test]
fn once_exits_with_the_documented_codes() {
    let cell = TestCell::new();
    let demo = cell_harness::repo().join("config/demo");
    let (code, text) = once(&cell, &demo);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("planned scene 25bfa7e0fc04635f in 11 steps"), "the planner planned the demo: {text}");
    assert!(text.contains("and built it"), "motion built it on the mock robot: {text}");
    assert!(cell.shm_files().is_empty(), "--once cleans up: {:#?}", cell.shm_files());
    summary_holds(&text, "the mock robot");
    // "planned scene … in 11 steps (PLAN_ID), and built it": the pictures are named by the plan.
    let plan_id = text.split("in 11 steps (").nth(1).and_then(|t| t.get(..16)).unwrap();
    let picture = cell.config.builds_dir().join(format!("{plan_id}.svg"));
    assert!(std::fs::read_to_string(&picture).unwrap().contains("the simulated robot's world: stands"));
    let timeline = std::fs::read_to_string(cell.config.builds_dir().join(format!("{plan_id}-timeline.svg"))).unwrap();
    assert_eq!(timeline.matches(r#"<rect class="phase""#).count(), 11 * 8 + 1, "every phase of 11 steps, the way home");
    assert!(text.contains("timeline: "), "{text}");

    // The same build through ur-bridge and mock-ur, over RTDE on the cell's loopback address.
    // The watchdog at 5 Hz: a whole-cell run on two loaded cores must not stop on one late
    // heartbeat (the bridge's own tests hold it to 20 Hz and 100 ms).
    let sim = TestCell::with(cell_harness::Tweaks { robot: vec!["watchdog_hz = 5.0".into()], ..Default::default() });
    let (code, text) = once_with(&sim, &demo, &["--robot", "ur-sim"]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("and built it"), "built through ur-bridge and mock-ur: {text}");
    summary_holds(&text, "ur-bridge and mock-ur");
    assert!(sim.shm_files().is_empty(), "--once cleans up: {:#?}", sim.shm_files());

    // A malformed CSV in the scene folder: exit 2, naming the file and the line.
    let bad = cell.dir.join("bad-scene");
    std::fs::create_dir_all(&bad).unwrap();
    let target = std::fs::read_to_string(demo.join("target.csv")).unwrap();
    let truncated = &target[..target.len() - 40];
    std::fs::write(bad.join("target.csv"), truncated).unwrap();
    std::fs::copy(demo.join("layout.csv"), bad.join("layout.csv")).unwrap();
    let (code, text) = once(&cell, &bad);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("target.csv: line 10"), "{text}");

    // A scene perception itself rejects (too many primitives for a message): exit 2.
    let mut big = Scene::from_json_str(&scene_json("big")).unwrap();
    let template = big.layout[0].clone();
    big.layout = (0..70).map(|i| LayoutPrimitive { id: format!("L{i}").parse().unwrap(), ..template }).collect();
    let big_path = cell.dir.join("big.json");
    std::fs::write(&big_path, big.to_json_string()).unwrap();
    let (code, text) = once(&cell, &big_path);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("does not fit a cell/scene message"), "{text}");

    // A bad configuration: exit 2, naming the key.
    let broken = cell.dir.join("broken.toml");
    std::fs::write(
        &broken,
        std::fs::read_to_string(&cell.config_path).unwrap().replace("inbox_poll_ms = 20", "inbox_poll_ms = \"often\""),
    )
    .unwrap();
    let out = cell
        .command("copycell")
        .arg("up")
        .arg("--config")
        .arg(&broken)
        .arg("--once")
        .arg("--scene")
        .arg(&demo)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken.toml") && err.contains("perception.inbox_poll_ms"), "{err}");
}

#[test]
fn operator_commands_get_plain_answers() {
    let mut cell = TestCell::with(Tweaks::default());
    up(&mut cell, &[]);
    {
        let node = cell.node("test");
        let table = node.subscriber(&SUPERVISOR).unwrap();
        wait_for(TIMEOUT, "perception running", || process(&table, "perception").filter(|p| p.alive));
    }
    // Alive in the table comes before serving: ask until perception and the planner have their servers up.
    let (out, text) = wait_for(TIMEOUT, "perception answering", || {
        let out = cell.command("copycell").arg("pause").arg("--config").arg(&cell.config_path).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        (text.contains("perception: not handled")
            && text.contains("planner: not handled")
            && text.contains("motion: refused"))
        .then_some((out, text))
    });
    assert!(text.contains("perception: not handled: perception ingests scenes and has no build to pause"), "{text}");
    assert!(text.contains("planner: not handled: the planner plans scenes and has no build to pause"), "{text}");
    assert!(text.contains("motion: refused: no build is running"), "{text}");
    assert_eq!(out.status.code(), Some(1), "nobody paused anything: {text}");

    // A second supervisor of the same instance refuses to start a second cell.
    let out = cell.command("copycell").arg("up").arg("--config").arg(&cell.config_path).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("already running"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

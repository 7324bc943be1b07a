//! Crash anything: a whole cell (`copycell up --once`, the mock robot at 50× real time)
//! builds the suite's A (5 primitives) while one process, chosen in turn, is killed with
//! SIGKILL at a seeded random moment (`ur-bridge` in a cell whose robot side is `ur-bridge`
//! and `mock-ur`, the others in one on `mock-robot`) (after a random number of the 40 phases, and a random
//! fraction of the next); the supervisor restarts it and the build completes.
//! Then every process of the cell is killed at once, and a new `copycell up` resumes the
//! build. Every run must place every primitive exactly once (picked once, within 2 mm of
//! its planned place), journal each phase once, and leave no shared memory behind. Bad
//! input dropped into the inbox during a build is rejected and leaves the build alone.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use cell_harness::{TestCell, is_alive, wait_for};
use copycell_config::BuildStore;
use copycell_messages::SupervisorMsg;
use copycell_model::ProcessStatus;
use copycell_model::execution::Phase;
use copycell_planner::suite;
use copycell_sim_world::{BuildReport, World};
use copycell_transport::Subscriber;
use copycell_transport::channels::SUPERVISOR;

/// A small deterministic generator for the moments (xorshift64*).
struct Moments(u64);

impl Moments {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn scene_file(cell: &TestCell) -> PathBuf {
    let a = suite::paper_structures().swap_remove(0);
    let path = cell.dir.join("a.json");
    std::fs::write(&path, a.synth.scene.to_json_string()).unwrap();
    path
}

/// The robot side of a test cell.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Robot {
    Mock,
    /// `ur-bridge` and `mock-ur` over RTDE, the watchdog at 5 Hz (a whole cell on two loaded
    /// cores must not stop on one late heartbeat; the bridge's own tests hold it to 20 Hz).
    UrSim,
}

impl Robot {
    /// The robot side a victim belongs to.
    fn of(victim: &str) -> Robot {
        if victim == "ur-bridge" { Robot::UrSim } else { Robot::Mock }
    }

    fn cell(self) -> TestCell {
        match self {
            Robot::Mock => TestCell::new(),
            Robot::UrSim => {
                TestCell::with(cell_harness::Tweaks { robot: vec!["watchdog_hz = 5.0".into()], ..Default::default() })
            }
        }
    }
}

/// `copycell up --once` on `scene`, its output in `log`.
fn up(cell: &TestCell, scene: &Path, log: &Path) -> Child {
    up_with(cell, scene, log, Robot::Mock)
}

fn up_with(cell: &TestCell, scene: &Path, log: &Path, robot: Robot) -> Child {
    let mut cmd = cell.command("copycell");
    cmd.args(["up", "--config"]).arg(&cell.config_path).args(["--once", "--once-timeout-s", "120"]);
    if robot == Robot::UrSim {
        cmd.args(["--robot", "ur-sim"]);
    }
    cmd.arg("--scene");
    let out = std::fs::File::create(log).unwrap();
    cmd.arg(scene).stderr(out.try_clone().unwrap()).stdout(out).stdin(Stdio::null());
    cmd.spawn().unwrap()
}

fn table(sub: &Subscriber<SupervisorMsg>, last: &mut Vec<ProcessStatus>) -> Vec<ProcessStatus> {
    if let Ok(Some(m)) = sub.latest()
        && let Ok(t) = m.to_domain()
    {
        *last = t.processes;
    }
    last.clone()
}

/// Waits for the supervisor to exit; its exit code and output.
fn finish(mut sup: Child, log: &Path) -> (i32, String) {
    let deadline = Instant::now() + Duration::from_secs(150);
    let status = loop {
        if let Some(s) = sup.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = sup.kill();
            panic!("the cell did not finish: {}", std::fs::read_to_string(log).unwrap_or_default());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code().unwrap_or(-1), std::fs::read_to_string(log).unwrap_or_default())
}

/// The invariants of a finished build.
fn check_build(cell: &TestCell, what: &str) {
    let state = cell.config.state_dir();
    let (plan, _) = BuildStore::new(&state).read().unwrap();
    let id = plan.id().to_string();
    let world = World::load(&cell.config.mock_world_file()).unwrap();
    let report = BuildReport::compare(&plan, &world, cell.config.build_area.offset());
    assert_eq!(report.faults(), Vec::<String>::new(), "{what}");
    let max = report.max_error_m().unwrap();
    assert!(max < 0.002, "{what}: a primitive ends {:.1} mm from its place", max * 1e3);
    let journal = std::fs::read_to_string(state.join("journal")).unwrap();
    let lines: Vec<&str> = journal.lines().filter(|l| l.starts_with(&id)).collect();
    for k in 0..plan.steps.len() {
        for phase in Phase::ALL {
            let line = format!("{id} {k} {}", phase.name());
            let n = lines.iter().filter(|l| **l == line).count();
            assert_eq!(n, 1, "{what}: `{line}` journalled {n} times:\n{journal}");
        }
    }
    assert_eq!(lines.iter().filter(|l| **l == format!("{id} done")).count(), 1, "{what}: done once:\n{journal}");
    assert!(cell.shm_files().is_empty(), "{what}: shared memory left: {:#?}", cell.shm_files());
}

/// How many phases the journal holds.
fn journalled(cell: &TestCell) -> usize {
    std::fs::read_to_string(cell.config.state_dir().join("journal")).map(|j| j.lines().count()).unwrap_or(0)
}

/// One build of `scene` (`None`: A) with `victim` killed once the journal holds `phases`
/// phases, `delay` s later; `ur-bridge` is killed in a ur-sim cell, the others in a mock one.
fn build_killing(scene: Option<&Path>, victim: &str, phases: usize, delay: f64) {
    let robot = Robot::of(victim);
    let cell = robot.cell();
    let scene = scene.map_or_else(|| scene_file(&cell), Path::to_path_buf);
    let log = cell.dir.join("up.log");
    let sup = up_with(&cell, &scene, &log, robot);
    let what = format!("{victim} killed after {phases} phases and {delay:.3} s");
    let reached = std::panic::catch_unwind(|| {
        wait_for(Duration::from_secs(60), "the moment", || (journalled(&cell) >= phases).then_some(()))
    });
    if let Err(failure) = reached {
        println!("{what}: the cell's output:\n{}", std::fs::read_to_string(&log).unwrap_or_default());
        std::panic::resume_unwind(failure);
    }
    std::thread::sleep(Duration::from_secs_f64(delay));
    {
        // The test's node lives only while it looks up the victim: the cell's own clean-up at
        // the end must find no node but its own.
        let node = cell.node("test");
        let sub = node.subscriber(&SUPERVISOR).unwrap();
        let mut last = Vec::new();
        let pid = wait_for(Duration::from_secs(20), "the victim running", || {
            table(&sub, &mut last).into_iter().find(|p| p.name == victim && p.alive).and_then(|p| p.pid)
        });
        let ended = std::fs::read_to_string(cell.config.state_dir().join("journal")).unwrap_or_default();
        assert!(!ended.contains(" done"), "{what}: the build ended before the kill");
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    }
    let (code, text) = finish(sup, &log);
    assert_eq!(code, 0, "{what}: {text}");
    let checked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check_build(&cell, &what)));
    if let Err(failure) = checked {
        println!("{what}: the cell's output:\n{text}");
        std::panic::resume_unwind(failure);
    }
}

#[test]
fn killing_any_one_process_at_a_random_moment_never_loses_or_repeats_a_step() {
    for (seed, victim) in
        [1u64, 2].iter().flat_map(|s| ["perception", "planner", "motion", "mock-robot", "ur-bridge"].map(|v| (*s, v)))
    {
        let mut moments = Moments(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ victim.len() as u64);
        // Any of A's 40 phases (5 steps of 8), and a moment into it.
        let phases = (moments.next() * 40.0) as usize;
        build_killing(None, victim, phases, 0.05 * moments.next());
    }
}

/// The long version, for the issue notes, not the README's test command:
/// `COPYCELL_CHAOS_SEEDS=N cargo test --release -p copycell-cell-tests --test crash -- --ignored`
/// builds the 11-primitive demo N times per process (default 5), each with one kill.
#[test]
#[ignore = "long: the chaos run on the demo scene"]
fn chaos_on_the_demo() {
    let seeds: u64 = std::env::var("COPYCELL_CHAOS_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(5);
    let demo = cell_harness::repo().join("config/demo");
    for seed in 0..seeds {
        let victims =
            std::env::var("COPYCELL_CHAOS_VICTIMS").unwrap_or("perception,planner,motion,mock-robot,ur-bridge".into());
        for victim in victims.split(',') {
            let mut moments = Moments((seed + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ victim.len() as u64);
            // The demo has 11 steps: 88 phases.
            let phases = (moments.next() * 88.0) as usize;
            let started = Instant::now();
            build_killing(Some(&demo), victim, phases, 0.05 * moments.next());
            println!(
                "seed {seed}: {victim} killed after {phases} phases: built in {:.1} s",
                started.elapsed().as_secs_f64()
            );
        }
    }
}

#[test]
fn killing_the_whole_cell_mid_build_and_starting_it_again_resumes_the_build() {
    let cell = TestCell::new();
    let scene = scene_file(&cell);
    let log = cell.dir.join("up.log");
    let mut sup = up(&cell, &scene, &log);
    let node = cell.node("test");
    let sub = node.subscriber(&SUPERVISOR).unwrap();
    let mut last = Vec::new();
    // Mid-build: two steps and a half journalled.
    wait_for(Duration::from_secs(30), "a step journalled", || (journalled(&cell) >= 20).then_some(()));
    let pids: Vec<u32> = table(&sub, &mut last).iter().filter_map(|p| p.pid).collect();
    unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGKILL) };
    for pid in &pids {
        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGKILL) };
    }
    sup.wait().unwrap();
    wait_for(Duration::from_secs(5), "every process gone", || pids.iter().all(|p| !is_alive(*p)).then_some(()));
    drop(sub);
    drop(node);
    let again = up(&cell, &scene, &log);
    let (code, text) = finish(again, &log);
    assert_eq!(code, 0, "{text}");
    check_build(&cell, "the whole cell killed and started again");
}

#[test]
fn bad_files_dropped_during_a_build_are_rejected_and_the_build_goes_on() {
    let cell = TestCell::new();
    let scene = scene_file(&cell);
    let log = cell.dir.join("up.log");
    let sup = up(&cell, &scene, &log);
    wait_for(Duration::from_secs(60), "the build under way", || (journalled(&cell) >= 2).then_some(()));
    let good = std::fs::read_to_string(&scene).unwrap();
    // A folder whose target.csv is not a BOP CSV.
    let staging = cell.dir.join(".bad-csv");
    std::fs::create_dir_all(&staging).unwrap();
    std::fs::write(staging.join("target.csv"), "scene_id,im_id,obj_id\n1,2,three,four\n").unwrap();
    std::fs::write(staging.join("layout.csv"), "not,a,layout\n").unwrap();
    std::fs::rename(&staging, cell.config.inbox_dir().join("bad-csv")).unwrap();
    // A scene cut in half, one that names an object its library lacks, and 100 MB.
    cell.drop_into_inbox("truncated.json", &good.as_bytes()[..good.len() / 2]);
    let mut unknown: serde_json::Value = serde_json::from_str(&good).unwrap();
    unknown["layout"][0]["type"] = "no-such-object".into();
    let unknown = unknown.to_string();
    cell.drop_into_inbox("unknown.json", unknown.as_bytes());
    cell.drop_into_inbox("huge.json", &vec![b' '; 100 << 20]);
    // The files came while the build ran, not after it (how soon perception then rejects
    // them, against how soon the build ends, is not what this checks).
    let journal = std::fs::read_to_string(cell.config.state_dir().join("journal")).unwrap_or_default();
    assert!(!journal.contains(" done"), "the files came while the build ran, not after it");
    let rejected = cell.config.rejected_dir();
    // Generous: the other crash tests kill and restart whole cells beside this one, on two
    // cores, while 100 MB are written and the inbox waits for them to settle.
    for name in ["bad-csv", "truncated.json", "unknown.json", "huge.json"] {
        let error = wait_for(Duration::from_secs(60), &format!("the rejection of {name}"), || {
            std::fs::read_to_string(rejected.join(format!("{name}.error"))).ok()
        });
        assert!(!error.trim().is_empty(), "{name}: the .error file says why");
        assert!(rejected.join(name).exists(), "{name} moved to rejected/");
    }
    let (code, text) = finish(sup, &log);
    assert_eq!(code, 0, "{text}");
    check_build(&cell, "bad files dropped during the build");
}

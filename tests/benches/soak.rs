//! The soak run: `cargo bench -p copycell-cell-tests --bench soak`. One cell (`copycell up`,
//! the mock robot at 50× real time, the inbox polled as `config/cell.toml` polls it, an
//! isolated prefix) stays up while 20 different scenes
//! are dropped into its inbox one after the other: the 11-primitive demo, the paper's A, B
//! and C, then generated scenes that the planner solves and motion plans whole. For each
//! build it prints the pipeline's latency from the scene file landing in the inbox (to the
//! scene on `cell/scene`, the plan on `cell/plan`, and motion's first robot command, from the
//! channels' header stamps), the build time, the build summary's final error and standing,
//! and the resident memory of every process. It fails if a build fails, does not stand, or
//! ends 2 mm or more from its plan, if any process's resident memory grows by 10 % or more
//! from the 2nd build to the 20th, or if shared memory is left after the cell stops.
//!
//! `COPYCELL_SOAK_BUILDS=N` runs N builds instead of 20; `COPYCELL_SOAK_ROBOT=ur-sim` runs
//! the robot side as `ur-bridge` and `mock-ur`.
#![allow(clippy::unwrap_used)] // a benchmark that cannot unwrap has failed

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use cell_harness::{TestCell, Tweaks, wait_for};
use copycell_messages::{Message, SupervisorMsg, monotonic_ns};
use copycell_model::{ContentId, Outcome, Scene};
use copycell_motion::build::{Cell, plan_build};
use copycell_planner::{Settings, solve, suite};
use copycell_transport::Subscriber;
use copycell_transport::channels::{EXECUTION, PLAN, SCENE, SUPERVISOR};

/// A scene to build: the demo's folder, or a scene file.
enum Input {
    Folder(std::path::PathBuf),
    File(Box<Scene>),
}

struct Build {
    name: String,
    primitives: usize,
    /// From the file landing in the inbox (ms): the scene published, the plan, the first command.
    scene_ms: f64,
    plan_ms: f64,
    command_ms: f64,
    build_s: f64,
    summary: String,
    rss_kb: BTreeMap<String, u64>,
}

fn main() {
    let builds: usize = std::env::var("COPYCELL_SOAK_BUILDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let ur_sim = std::env::var("COPYCELL_SOAK_ROBOT").is_ok_and(|r| r == "ur-sim");
    let tweaks = if ur_sim { vec!["watchdog_hz = 5.0".to_string()] } else { vec![] };
    // The inbox as `config/cell.toml` polls it, so the latency is the production cell's.
    let perception = vec!["inbox_poll_ms = 200".to_string(), "inbox_settle_ms = 300".to_string()];
    let cell = TestCell::with(Tweaks { robot: tweaks, perception, ..Default::default() });
    let scenes = scenes(&cell, builds);
    println!(
        "soak: {} builds on one cell (prefix {}, robot {})",
        scenes.len(),
        cell.prefix,
        if ur_sim { "ur-sim" } else { "mock" }
    );

    let log = cell.dir.join("up.log");
    let mut up = Up(up(&cell, &log, ur_sim));
    let sup = &mut up.0;
    let node = cell.node("soak");
    let executions = node.subscriber(&EXECUTION).unwrap();
    let scene_sub = node.subscriber(&SCENE).unwrap();
    let plan_sub = node.subscriber(&PLAN).unwrap();
    let table = node.subscriber(&SUPERVISOR).unwrap();
    let mut processes = BTreeMap::new();
    wait_for(Duration::from_secs(30), "the cell up", || {
        processes = pids(&table, sup);
        (processes.len() >= 5).then_some(())
    });

    let mut done = Vec::new();
    let mut failed = Vec::new();
    for (k, (name, input)) in scenes.iter().enumerate() {
        let landed = monotonic_ns();
        let started = Instant::now();
        let primitives = match input {
            Input::Folder(dir) => {
                drop_folder(&cell, dir, &format!("{k:02}-{name}"));
                11
            }
            Input::File(scene) => {
                cell.drop_into_inbox(&format!("{k:02}-{name}.json"), scene.to_json_string().as_bytes());
                scene.layout.len()
            }
        };
        let (mut scene_ns, mut plan_ns, mut command_ns) = (None, None, None);
        let mut plan_id: Option<ContentId> = None;
        let mut scene_id: Option<ContentId> = None;
        let outcome = wait_for(Duration::from_secs(300), "the build's end", || {
            while let Some(m) = scene_sub.receive().unwrap() {
                if m.header().stamp_ns > landed && scene_ns.is_none() {
                    scene_ns = Some(m.header().stamp_ns);
                    scene_id = Some(m.scene_id());
                }
            }
            while let Some(m) = plan_sub.receive().unwrap() {
                let p = m.to_domain().unwrap();
                if scene_id.is_some() && p.scene_id == scene_id && plan_ns.is_none() {
                    plan_ns = Some(m.header().stamp_ns);
                    plan_id = Some(m.plan_id());
                }
            }
            while let Some(m) = executions.receive().unwrap() {
                let e = m.to_domain().unwrap();
                if Some(e.plan_id) != plan_id {
                    continue;
                }
                match e.outcome {
                    Outcome::Started if command_ns.is_none() => command_ns = Some(m.header().stamp_ns),
                    Outcome::BuildDone | Outcome::Failed | Outcome::Rejected | Outcome::Cancelled => {
                        return Some(e);
                    }
                    _ => {}
                }
            }
            std::thread::sleep(Duration::from_millis(5));
            None
        });
        let build_s = started.elapsed().as_secs_f64();
        if outcome.outcome != Outcome::BuildDone {
            failed.push(format!("build {} ({name}): {outcome}", k + 1));
            cancel(&cell);
            continue;
        }
        // The summary is printed right after the build's end.
        let summary = std::panic::catch_unwind(|| {
            wait_for(Duration::from_secs(10), "the build summary", || summary_of(&log, outcome.plan_id))
        });
        let summary = summary.unwrap_or_else(|failure| {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(30).collect();
            println!("the cell's last lines:\n{}", tail.into_iter().rev().collect::<Vec<_>>().join("\n"));
            std::panic::resume_unwind(failure)
        });
        processes = pids(&table, sup);
        let rss_kb = processes.iter().filter_map(|(n, pid)| Some((n.clone(), rss_kb(*pid)?))).collect();
        let ms = |t: Option<u64>| t.map_or(f64::NAN, |t| t.saturating_sub(landed) as f64 / 1e6);
        let b = Build {
            name: name.clone(),
            primitives,
            scene_ms: ms(scene_ns),
            plan_ms: ms(plan_ns),
            command_ms: ms(command_ns),
            build_s,
            summary,
            rss_kb,
        };
        println!(
            "build {:>2} {:<14} {:>2} primitives: first command {:>6.1} ms after landing, built in {:>5.1} s; {}",
            k + 1,
            b.name,
            b.primitives,
            b.command_ms,
            b.build_s,
            b.summary
        );
        if !b.summary.contains("stands: yes") || max_error_mm(&b.summary).is_none_or(|e| e >= 2.0) {
            failed.push(format!("build {} ({name}): {}", k + 1, b.summary));
        }
        done.push(b);
    }

    // The soak's own node goes first: the cell removes its shared memory only when no other
    // node of its prefix is alive. Then Ctrl-C, as an operator stops the cell.
    drop((executions, scene_sub, plan_sub, table));
    drop(node);
    unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGINT) };
    let status = wait_for(Duration::from_secs(30), "the cell stopped", || sup.try_wait().unwrap());
    drop(up);
    let kept = std::env::temp_dir().join("copycell-soak-up.log");
    if std::fs::copy(&log, &kept).is_ok() {
        println!("the cell's whole output: {}", kept.display());
    }
    report(&done);
    let mut problems = failed;
    if !status.success() {
        problems.push(format!("copycell up ended with {status}"));
    }
    let left = cell.shm_files();
    if !left.is_empty() {
        problems.push(format!("shared memory left: {left:?}"));
    }
    if let (Some(second), Some(last)) = (done.get(1), done.last()) {
        for (name, before) in &second.rss_kb {
            let Some(after) = last.rss_kb.get(name) else { continue };
            let growth = (*after as f64 - *before as f64) / *before as f64;
            if growth >= 0.10 {
                problems.push(format!("{name}: resident memory grew {:.1} % from build 2 to the last", growth * 100.0));
            }
        }
    }
    if problems.is_empty() {
        println!("\nsoak passed: {} builds, no failure, memory growth under 10 %, no shared memory left", done.len());
    } else {
        for p in &problems {
            println!("soak FAILED: {p}");
        }
        std::process::exit(1);
    }
}

/// The demo, A, B and C, then generated scenes the planner solves and motion plans whole,
/// `n` in all.
fn scenes(cell: &TestCell, n: usize) -> Vec<(String, Input)> {
    let mut out = vec![("demo".to_string(), Input::Folder(cell_harness::repo().join("config/demo")))];
    for s in suite::paper_structures() {
        out.push((s.name, Input::File(Box::new(s.synth.scene))));
    }
    let settings = Settings::from_config(&cell.config);
    let motion = Cell::from_config(&cell.config).unwrap();
    for k in 0..suite::GENERATED {
        if out.len() >= n {
            break;
        }
        let g = suite::generated(k);
        let buildable = solve(&g.synth.scene, &settings, &mut || false)
            .is_ok_and(|(plan, _)| plan_build(&motion, &g.synth.scene, &plan, &motion.home).is_ok());
        if buildable {
            out.push((g.name, Input::File(Box::new(g.synth.scene))));
        }
    }
    out.truncate(n);
    out
}

/// `copycell up`, stopped with Ctrl-C (SIGINT) if the run ends early: it stops its processes.
struct Up(Child);

impl Drop for Up {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGINT) };
            let deadline = Instant::now() + Duration::from_secs(15);
            while Instant::now() < deadline && matches!(self.0.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.0.kill();
        }
    }
}

fn up(cell: &TestCell, log: &Path, ur_sim: bool) -> Child {
    let mut cmd = cell.command("copycell");
    cmd.args(["up", "--config"]).arg(&cell.config_path);
    if ur_sim {
        cmd.args(["--robot", "ur-sim"]);
    }
    let out = std::fs::File::create(log).unwrap();
    cmd.stderr(out.try_clone().unwrap()).stdout(out).stdin(Stdio::null());
    cmd.spawn().unwrap()
}

/// Every process of the cell by name, the supervisor (`copycell`) included.
fn pids(table: &Subscriber<SupervisorMsg>, sup: &Child) -> BTreeMap<String, u32> {
    let mut out = BTreeMap::from([("copycell".to_string(), sup.id())]);
    if let Ok(Some(m)) = table.latest()
        && let Ok(t) = m.to_domain()
    {
        out.extend(t.processes.into_iter().filter(|p| p.alive).filter_map(|p| Some((p.name, p.pid?))));
    }
    out
}

/// `VmRSS` of `pid` (kB).
fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The build summary of `plan` in the cell's output, as one line: its final error and standing.
fn summary_of(log: &Path, plan: ContentId) -> Option<String> {
    let text = String::from_utf8_lossy(&std::fs::read(log).ok()?).into_owned();
    let block = text
        .split(&format!("build summary of plan {plan}"))
        .last()
        .filter(|_| text.contains(&format!("build summary of plan {plan}")))?;
    let block = block.split("build summary of plan").next()?;
    let stands = block.lines().find(|l| l.contains("stands:"))?;
    let error = block.lines().find(|l| l.contains("final error against the plan"))?;
    let error = error.split("final error against the plan: ").nth(1)?;
    Some(format!("{}; {}", error.trim(), stands.trim_start_matches("[copycell]").trim()))
}

/// The largest error of a summary line (`max X mm, …`).
fn max_error_mm(summary: &str) -> Option<f64> {
    summary.strip_prefix("max ")?.split(" mm").next()?.parse().ok()
}

/// A scene folder dropped into the inbox at once (copied beside it, then renamed).
fn drop_folder(cell: &TestCell, from: &Path, name: &str) {
    let inbox = cell.config.inbox_dir();
    let staging = inbox.join(format!(".{name}.tmp"));
    std::fs::create_dir_all(&staging).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.path().is_file() {
            std::fs::copy(entry.path(), staging.join(entry.file_name())).unwrap();
        }
    }
    std::fs::rename(&staging, inbox.join(name)).unwrap();
}

/// Cancels a build that did not end well, so that the next scene's can start.
fn cancel(cell: &TestCell) {
    let mut cmd = cell.command("copycell");
    cmd.args(["cancel", "--config"]).arg(&cell.config_path).stdout(Stdio::null()).stderr(Stdio::null());
    let _ = cmd.status();
}

fn report(done: &[Build]) {
    let names: Vec<&String> = done.first().map(|b| b.rss_kb.keys().collect()).unwrap_or_default();
    let rss_heads: String = names.iter().map(|n| format!(" {n} RSS (kB) |")).collect();
    println!(
        "\n| build | scene | primitives | landing → scene (ms) | → plan (ms) | → first command (ms) | build (s) |{rss_heads}"
    );
    println!("|---|---|---|---|---|---|---|{}", "---|".repeat(names.len()));
    for (k, b) in done.iter().enumerate() {
        let rss: String = names.iter().map(|n| format!(" {} |", b.rss_kb.get(*n).copied().unwrap_or(0))).collect();
        println!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |{rss}",
            k + 1,
            b.name,
            b.primitives,
            b.scene_ms,
            b.plan_ms,
            b.command_ms,
            b.build_s
        );
    }
    let (Some(second), Some(last)) = (done.get(1), done.last()) else { return };
    println!(
        "\n| process | RSS after build 1 (kB) | after build 2 | after build {} | growth 2 → {} |",
        done.len(),
        done.len()
    );
    println!("|---|---|---|---|---|");
    for (name, before) in &second.rss_kb {
        let first = done[0].rss_kb.get(name).copied().unwrap_or(0);
        let after = last.rss_kb.get(name).copied().unwrap_or(0);
        println!(
            "| {name} | {first} | {before} | {after} | {:+.1} % |",
            (after as f64 - *before as f64) / *before as f64 * 100.0
        );
    }
}

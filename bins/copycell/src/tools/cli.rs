//! The tools' command lines and exit codes: 0 done, 1 a failure at run time (or, for
//! `record --check`, a lost message), 2 bad input (a file, a flag), 3 no cell running
//! (`status`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Args;
use copycell_config::{Backend, CellConfig};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_transport::channels::NAMES;
use copycell_transport::{CellNode, IceoryxConfig, SignalHandling, cleanup, iceoryx2_config};

use super::channels::AnyTap;
use super::observer::Observer;
use super::recording::{self, Recorder, RecordingError};
use super::replay::{self, ReplayError, ReplaySettings};
use super::{export, top};

#[derive(Args)]
pub struct StatusArgs {
    #[arg(long, default_value_os_t = default_config_path())]
    pub config: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Measure rates and latencies over this long (ms).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(100..=60_000))]
    pub window_ms: u64,
}

#[derive(Args)]
pub struct TopArgs {
    #[arg(long, default_value_os_t = default_config_path())]
    pub config: PathBuf,
}

#[derive(Args)]
pub struct RecordArgs {
    #[arg(long, default_value_os_t = default_config_path())]
    pub config: PathBuf,
    /// Record every channel into this MCAP file, until Ctrl-C (or --duration-s).
    #[arg(long, required_unless_present = "check", conflicts_with = "check")]
    pub out: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Check a recording instead: exit 1 if its sequence numbers show a lost message.
    #[arg(long, value_name = "RECORDING")]
    pub check: Option<PathBuf>,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The MCAP recording.
    pub recording: PathBuf,
    #[arg(long, default_value_os_t = default_config_path())]
    pub config: PathBuf,
    /// Replay only these channels (comma-separated), e.g. cell/scene,cell/robot/state.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Run this many times faster than recorded.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Keep the publishers (and each channel's latest message) this long after the last one.
    #[arg(long, default_value_t = 2.0)]
    pub hold_s: f64,
    /// Replay what moves an arm: cell/robot/command (name it in --only; never with a real
    /// robot), and cell/scene or cell/plan while motion runs.
    #[arg(long)]
    pub allow_motion: bool,
}

#[derive(Args)]
pub struct ExportArgs {
    /// The MCAP recording.
    pub recording: PathBuf,
    /// The channel to export, e.g. cell/robot/state.
    #[arg(long)]
    pub channel: String,
    /// Write CSV (the one format so far).
    #[arg(long, required = true)]
    pub csv: bool,
    /// Write the table here instead of to stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The cell's configuration and its iceoryx2 configuration, or exit 2.
fn configs(path: &Path) -> Result<(CellConfig, IceoryxConfig), ExitCode> {
    let config = load_config(path)?;
    let ice = iceoryx2_config(&config).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(exit::BAD_INPUT)
    })?;
    Ok((config, ice))
}

/// How often `status` and `record` read the taps (the latency they measure is at most this
/// much high).
const POLL: Duration = Duration::from_millis(1);

/// Prints `text` to stdout; a closed pipe (`| head`) is not an error.
fn say(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

/// A tool's node, or exit 1.
fn tool_node(name: &str, ice: &IceoryxConfig) -> Result<CellNode, ExitCode> {
    CellNode::new(name, ice, SignalHandling::Own).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(exit::FAILED)
    })
}

/// Ctrl-C (and SIGTERM) set the returned flag.
fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        tracing::warn!("cannot handle Ctrl-C: {e}");
    }
    stop
}

/// Whether nothing of the cell instance runs (no node of its prefix is alive).
fn instance_down(ice: &IceoryxConfig) -> bool {
    cleanup::alive_nodes(ice).is_empty()
}

/// Drops a tool's node. If nothing of the instance ran when the tool started (`was_down`),
/// the shared memory the tool made is removed too, unless something started since; a tool
/// never removes a running cell's files.
fn leave<T>(node: T, ice: &IceoryxConfig, was_down: bool) {
    drop(node);
    if was_down {
        let _ = cleanup::remove_if_unused(ice);
    }
}

pub fn status(args: &StatusArgs) -> ExitCode {
    init_logging("copycell", "warn");
    let (config, ice) = match configs(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let was_down = instance_down(&ice);
    let mut observer = match Observer::open(&ice, config.prefix.as_str(), "copycell-status") {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::FAILED);
        }
    };
    let window = Duration::from_millis(args.window_ms);
    let end = Instant::now() + window;
    while Instant::now() < end {
        observer.poll(window);
        std::thread::sleep(POLL);
    }
    let status = observer.snapshot(window);
    leave(observer, &ice, was_down);
    if args.json {
        say(&(serde_json::to_string_pretty(&status).unwrap_or_default() + "\n"));
    } else {
        say(&status.text());
    }
    ExitCode::from(if status.cell_running { exit::OK } else { exit::NOT_RUNNING })
}

pub fn top(args: &TopArgs) -> ExitCode {
    init_logging("copycell", "error");
    let (config, ice) = match configs(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let was_down = instance_down(&ice);
    let result = Observer::open(&ice, config.prefix.as_str(), "copycell-top")
        .map_err(|e| e.to_string())
        .and_then(|mut o| top::run(&mut o).map(|()| o).map_err(|e| format!("the terminal: {e}")));
    match result {
        Ok(observer) => {
            leave(observer, &ice, was_down);
            ExitCode::from(exit::OK)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

pub fn record(args: &RecordArgs) -> ExitCode {
    init_logging("copycell", "warn");
    if let Some(path) = &args.check {
        return check(path);
    }
    let Some(out) = &args.out else { return ExitCode::from(exit::BAD_INPUT) };
    if let Some(d) = args.duration_s.filter(|d| !(*d > 0.0 && *d <= 1e7)) {
        eprintln!("error: --duration-s {d} must lie in (0, 10 000 000]");
        return ExitCode::from(exit::BAD_INPUT);
    }
    let (_, ice) = match configs(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let mut recorder = match Recorder::create(out) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let was_down = instance_down(&ice);
    let node = match tool_node("copycell-record", &ice) {
        Ok(n) => n,
        Err(code) => return code,
    };
    let stop = stop_flag();
    let until = args.duration_s.map(|d| Instant::now() + Duration::from_secs_f64(d));
    eprintln!("recording every channel into {} (Ctrl-C stops)", out.display());
    let taped =
        tape(&node, &mut recorder, &|| stop.load(Ordering::SeqCst) || until.is_some_and(|u| Instant::now() >= u));
    leave(node, &ice, was_down);
    let non_finite: u64 = recorder.non_finite().values().sum();
    if non_finite > 0 {
        eprintln!("warning: {non_finite} messages held a NaN or an infinity, written as null (replay refuses them)");
    }
    let result = taped.and_then(|()| recorder.finish());
    match result {
        Ok(counts) => {
            let total: u64 = counts.values().sum();
            eprintln!("{}: {total} messages", out.display());
            for (channel, n) in counts {
                eprintln!("  {channel}: {n}");
            }
            ExitCode::from(exit::OK)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// Writes every message of every channel into `recorder` until `stop`; channels that the
/// cell opens later are tapped when they appear.
fn tape(node: &CellNode, recorder: &mut Recorder, stop: &dyn Fn() -> bool) -> Result<(), RecordingError> {
    let mut taps: Vec<(&str, Option<AnyTap>)> = NAMES.iter().map(|n| (*n, None)).collect();
    let mut retried: Option<Instant> = None;
    loop {
        // One more pass after the stop, for what is still in the taps' buffers.
        let stopping = stop();
        // A channel the cell has not opened yet is looked for often: a build can start
        // within a second of the cell.
        if taps.iter().any(|(_, t)| t.is_none()) && retried.is_none_or(|t| t.elapsed() >= Duration::from_millis(20)) {
            for (name, tap) in taps.iter_mut().filter(|(_, t)| t.is_none()) {
                match AnyTap::open(node, name) {
                    Some(Ok(t)) => {
                        eprintln!("recording {name}");
                        *tap = Some(t);
                    }
                    Some(Err(e)) if retried.is_none() => eprintln!("{e}; waiting for it"),
                    _ => {}
                }
            }
            retried = Some(Instant::now());
        }
        for tap in taps.iter_mut().filter_map(|(_, t)| t.as_mut()) {
            let mut failed = None;
            if let Err(e) = tap.drain(&mut |a| {
                if failed.is_none() {
                    failed = recorder.write(&a).err();
                }
            }) {
                tracing::warn!("{e}");
            }
            if let Some(e) = failed {
                return Err(e);
            }
        }
        if stopping {
            return Ok(());
        }
        std::thread::sleep(POLL);
    }
}

fn check(path: &Path) -> ExitCode {
    let report = match recording::check(path) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let lost: u64 = report.values().map(|c| c.lost).sum();
    let mut text = format!("{}:\n", path.display());
    for (channel, c) in &report {
        text += &format!(
            "  {channel:<20} {:>8} messages from {} sender(s): {} lost, {} out of order\n",
            c.messages, c.senders, c.lost, c.out_of_order
        );
    }
    text += &if lost == 0 { "no message lost\n".to_string() } else { format!("{lost} messages lost\n") };
    say(&text);
    ExitCode::from(if lost == 0 { exit::OK } else { exit::FAILED })
}

pub fn replay(args: &ReplayArgs) -> ExitCode {
    init_logging("copycell", "info");
    let (config, ice) = match configs(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let settings = ReplaySettings {
        only: args.only.clone(),
        speed: args.speed,
        hold_s: args.hold_s,
        allow_motion: args.allow_motion,
        real_robot: config.robot.backend == Backend::Ur,
    };
    let messages = match replay::select(&args.recording, &settings) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let was_down = instance_down(&ice);
    let node = match tool_node("copycell-replay", &ice) {
        Ok(n) => n,
        Err(code) => return code,
    };
    let stop = stop_flag();
    eprintln!("replaying {} messages of {} at {}× speed", messages.len(), args.recording.display(), args.speed);
    let result = replay::replay(&node, &args.recording, &messages, &settings, &|| stop.load(Ordering::SeqCst));
    leave(node, &ice, was_down);
    match result {
        Ok(done) => {
            for (channel, n) in &done.published {
                eprintln!("  {channel}: {n} published");
            }
            if done.refused > 0 {
                eprintln!("  {} recorded messages could not be published (logged above)", done.refused);
            }
            ExitCode::from(exit::OK)
        }
        Err(
            e @ (ReplayError::Transport(_)
            | ReplayError::Live { .. }
            | ReplayError::Unknown { .. }
            | ReplayError::BridgeRunning),
        ) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::BAD_INPUT)
        }
    }
}

pub fn export(args: &ExportArgs) -> ExitCode {
    init_logging("copycell", "warn");
    let written = match &args.out {
        Some(path) => std::fs::File::create(path)
            .map_err(|e| export::ExportError::Write(std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))))
            .and_then(|f| {
                let mut w = std::io::BufWriter::new(f);
                let n = export::csv(&args.recording, &args.channel, &mut w)?;
                std::io::Write::flush(&mut w)?;
                Ok(n)
            }),
        None => {
            let mut w = std::io::BufWriter::new(std::io::stdout().lock());
            export::csv(&args.recording, &args.channel, &mut w)
                .and_then(|n| Ok(std::io::Write::flush(&mut w).map(|()| n)?))
        }
    };
    match written {
        Ok(rows) => {
            eprintln!("{rows} rows of {}", args.channel);
            ExitCode::from(exit::OK)
        }
        // A reader that stops early (`| head`) is not an error.
        Err(export::ExportError::Write(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::from(exit::OK),
        Err(e @ export::ExportError::Write(_)) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::BAD_INPUT)
        }
    }
}

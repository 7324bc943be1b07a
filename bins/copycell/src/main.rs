//! `copycell up` supervises the cell; `copycell pause|resume|cancel|recover|stop` send
//! operator commands on `cell/control` and print every process's reply; `status`, `top`,
//! `record`, `replay` and `export` are the tools of `copycell_supervisor::tools`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::{Args, Parser, Subcommand};
use copycell_config::{CellConfig, Overrides};
use copycell_messages::{ExecutionMsg, Message, PlanMsg, RobotStateMsg, SceneMsg, SupervisorMsg, monotonic_ns};
use copycell_model::{ContentId, ControlCommand, Outcome};
use copycell_process::{default_config_path, exit, init_logging};
use copycell_supervisor::build_summary::{self, Recent};
use copycell_supervisor::once::{Finish, LastStage, OnceWatch};
use copycell_supervisor::operator;
use copycell_supervisor::process_spec::{binary_dir, cell_processes, runnable};
use copycell_supervisor::restart_policy::RestartPolicy;
use copycell_supervisor::scene_input::{self, SceneInputError};
use copycell_supervisor::supervisor::{Event, LaunchSettings, Supervisor};
use copycell_supervisor::tools;
use copycell_transport::channels::{EXECUTION, PLAN, ROBOT_STATE, SCENE, SUPERVISOR};
use copycell_transport::waitset::CallbackProgression;
use copycell_transport::{
    CellNode, IceoryxConfig, SignalHandling, Subscriber, TransportError, cleanup, iceoryx2_config,
};

#[derive(Parser)]
#[command(name = "copycell", about = "The copycell supervisor and operator tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start the cell: spawn, supervise and (on Ctrl-C) stop its processes.
    Up(UpArgs),
    /// Pause the build after the current motion segment.
    Pause(ControlArgs),
    /// Resume a paused build.
    Resume(ControlArgs),
    /// Cancel the current build.
    Cancel(ControlArgs),
    /// Recover the robot from a protective stop (robot side).
    Recover(ControlArgs),
    /// Stop the arm now.
    Stop(ControlArgs),
    /// Print one snapshot of the cell (exit 3 if no cell is running).
    Status(tools::cli::StatusArgs),
    /// Show the cell live in the terminal (q quits).
    Top(tools::cli::TopArgs),
    /// Record every channel into an MCAP file, or check a recording for lost messages.
    Record(tools::cli::RecordArgs),
    /// Publish a recording's channels again, with their original timing.
    Replay(tools::cli::ReplayArgs),
    /// Write one channel of a recording as a table.
    Export(tools::cli::ExportArgs),
}

#[derive(Args)]
struct UpArgs {
    #[arg(long, default_value_os_t = default_config_path())]
    config: PathBuf,
    /// Robot backend, over cell.toml's `[robot] backend`.
    #[arg(long, value_parser = ["mock", "ur", "ur-sim"])]
    robot: Option<String>,
    /// Robot controller host, over cell.toml's `[robot] host`.
    #[arg(long)]
    robot_host: Option<String>,
    /// A scene to build: a scene.json, or a folder with target.csv, layout.csv and cameras.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Exit when the scene is built: 0 built, 1 failed or not solved, 2 bad input or config.
    #[arg(long, requires = "scene")]
    once: bool,
    /// With --once, give up after this many seconds.
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u64).range(1..=604_800))]
    once_timeout_s: u64,
    /// Do not echo the processes' output to the terminal (it still goes to their logs).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct ControlArgs {
    #[arg(long, default_value_os_t = default_config_path())]
    config: PathBuf,
    /// How long to wait for the replies.
    #[arg(long, default_value_t = 2000)]
    timeout_ms: u64,
}

// The supervisor's node name; operator commands and tools use other names.
use tools::observer::SUPERVISOR_NODE;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let (command, args) = match cli.command {
        Command::Up(args) => return up(args),
        Command::Pause(a) => (ControlCommand::Pause, a),
        Command::Resume(a) => (ControlCommand::Resume, a),
        Command::Cancel(a) => (ControlCommand::Cancel, a),
        Command::Recover(a) => (ControlCommand::Recover, a),
        Command::Stop(a) => (ControlCommand::Stop, a),
        Command::Status(a) => return tools::cli::status(&a),
        Command::Top(a) => return tools::cli::top(&a),
        Command::Record(a) => return tools::cli::record(&a),
        Command::Replay(a) => return tools::cli::replay(&a),
        Command::Export(a) => return tools::cli::export(&a),
    };
    control(command, &args)
}

/// Prints one of the supervisor's own lines; a closed terminal is not an error.
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "[copycell] {line}");
}

fn load(path: &Path, overrides: &Overrides) -> Result<(CellConfig, IceoryxConfig), ExitCode> {
    let config = std::fs::read_to_string(path)
        .map_err(|e| copycell_model::FileError::io(path, &e))
        .and_then(|text| CellConfig::from_str(&text, path, overrides));
    let config = config.map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(exit::BAD_INPUT)
    })?;
    let ice = iceoryx2_config(&config).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(exit::BAD_INPUT)
    })?;
    Ok((config, ice))
}

fn control(command: ControlCommand, args: &ControlArgs) -> ExitCode {
    init_logging("copycell", "warn");
    let Ok((_, ice)) = load(&args.config, &Overrides::from_env()) else {
        return ExitCode::from(exit::BAD_INPUT);
    };
    let run = || -> Result<(String, u8), TransportError> {
        let node = CellNode::new(&format!("copycell-{command}"), &ice, SignalHandling::Own)?;
        let table = node.subscriber(&SUPERVISOR)?;
        let mut client = node.control_client()?;
        let (replies, _reached) = client.send(command, Duration::from_millis(args.timeout_ms))?;
        // A running supervisor hands its table (channel history) to a new reader within
        // its 100 ms tick; wait for it as long as for the replies.
        let deadline = Instant::now() + Duration::from_millis(args.timeout_ms);
        let mut latest = None;
        while latest.is_none() && Instant::now() < deadline {
            latest = table.latest()?.and_then(|m| m.to_domain().ok());
            if latest.is_none() {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Ok(operator::report(command, &replies, latest.as_ref()))
    };
    match run() {
        Ok((text, code)) => {
            println!("{text}");
            ExitCode::from(code)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

fn up(args: UpArgs) -> ExitCode {
    let mut overrides = Overrides::from_env();
    if let Some(robot) = &args.robot {
        overrides.robot_backend = Some(robot.clone());
    }
    if let Some(host) = &args.robot_host {
        overrides.robot_host = Some(host.clone());
    }
    let config_path = std::fs::canonicalize(&args.config).unwrap_or_else(|_| args.config.clone());
    let (config, ice) = match load(&config_path, &overrides) {
        Ok(v) => v,
        Err(code) => return code,
    };
    init_logging("copycell", &config.log.level);
    // One supervisor per instance: a second would start a second copy of every process.
    if let Some((_, pid)) = cleanup::alive_nodes(&ice).into_iter().find(|(name, _)| name == SUPERVISOR_NODE) {
        eprintln!("error: a cell is already running under prefix `{}` (copycell up, pid {pid})", config.prefix);
        return ExitCode::from(exit::FAILED);
    }
    if let Err(e) =
        copycell_config::durable::create_dirs(&[&config.inbox_dir(), &config.log_dir(), &config.state_dir()])
    {
        eprintln!("error: {}: {e}", config.instance_dir().display());
        return ExitCode::from(exit::FAILED);
    }
    let bin_dir = binary_dir();
    say(&format!(
        "cell `{}` with robot backend `{}`; state in {}",
        config.prefix,
        config.robot.backend.name(),
        config.instance_dir().display()
    ));

    // The scene goes into the inbox before anything starts, so bad input stops us here.
    let prepared = match args.scene.as_deref().map(|s| scene_input::prepare(s, &config, &bin_dir)).transpose() {
        Ok(p) => p,
        Err(SceneInputError::Bad(e)) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
        Err(SceneInputError::Failed(e)) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::FAILED);
        }
    };
    let queued_ns = monotonic_ns();
    if let Some(p) = &prepared {
        say(&format!(
            "scene `{}` ({}): {} layout primitives, {} detections, queued in the inbox",
            p.scene.name,
            p.id,
            p.scene.layout.len(),
            p.scene.target.len()
        ));
    }

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        eprintln!("error: cannot handle Ctrl-C: {e}");
        return ExitCode::from(exit::FAILED);
    }

    let mut env = vec![];
    if let Some(b) = &overrides.robot_backend {
        env.push((copycell_config::BACKEND_ENV.to_owned(), b.clone()));
    }
    if let Some(h) = &overrides.robot_host {
        env.push((copycell_config::HOST_ENV.to_owned(), h.clone()));
    }
    let launch = LaunchSettings {
        config_path: config_path.clone(),
        prefix: config.prefix.to_string(),
        log_dir: config.log_dir(),
        log_max_bytes: config.log.max_bytes,
        log_keep: config.log.keep,
        echo: !args.quiet,
        env,
    };
    let specs = runnable(cell_processes(config.robot.backend), &bin_dir);
    let motion_dry_run = specs.iter().any(|s| s.name == "motion" && s.args.contains(&"--dry-run"));
    let mut sup = Supervisor::new(specs, &bin_dir, RestartPolicy::from_config(&config.restart), launch);
    for (name, why) in sup.not_built() {
        say(&format!("{name}: {why}"));
    }
    let last_stage = if sup.is_built("motion") && !motion_dry_run {
        LastStage::Build
    } else if sup.is_built("motion") {
        say(
            "motion: no robot side is built yet (issue 5), so it runs --dry-run: it plans and checks every motion and commands nothing",
        );
        LastStage::Check
    } else if sup.is_built("planner") {
        LastStage::Plan
    } else {
        LastStage::Scene
    };
    let once = prepared.as_ref().filter(|_| args.once).map(|p| {
        let rejected = config.rejected_dir().join(format!("{}.error", p.file_name));
        OnceWatch::new(p.id, last_stage, rejected, Instant::now() + Duration::from_secs(args.once_timeout_s))
    });

    let mut recent = Recent::default();
    if let Some(p) = &prepared {
        recent.queued(p.id, queued_ns);
    }
    let finish = supervise(&mut sup, &ice, &stop, once, Summaries { config: &config, recent: recent.into() });
    say("stopping the cell");
    sup.stop_all(
        Duration::from_millis(config.restart.stop_grace_ms),
        Duration::from_millis(config.restart.term_grace_ms),
    );
    drop(sup);
    match cleanup::remove_if_unused(&ice) {
        Some(_) => say(&format!("stopped; no shared memory of `{}` is left", config.prefix)),
        None => {
            say(&format!("stopped; another process of `{}` is still running, its shared memory stays", config.prefix))
        }
    }
    match finish {
        Ok(Some(f)) => {
            say(&f.message);
            ExitCode::from(f.code)
        }
        Ok(None) => ExitCode::from(exit::OK),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// The supervisor's loop, until Ctrl-C or (with `--once`) the end of the build.
fn supervise(
    sup: &mut Supervisor,
    ice: &IceoryxConfig,
    stop: &AtomicBool,
    mut once: Option<OnceWatch>,
    summaries: Summaries,
) -> Result<Option<Finish>, TransportError> {
    let node = CellNode::new(SUPERVISOR_NODE, ice, SignalHandling::Own)?;
    let mut table = node.publisher(&SUPERVISOR)?;
    let pipeline = Pipeline {
        scenes: node.subscriber(&SCENE)?,
        plans: node.subscriber(&PLAN)?,
        executions: node.subscriber(&EXECUTION)?,
        // Read only when a build ends, for the robot side's command delivery figures.
        states: node.subscriber(&ROBOT_STATE)?,
        seen_scene: std::cell::Cell::new(None),
        summaries,
    };
    let waitset = node.waitset()?;
    let _g = [
        waitset.attach_notification(pipeline.scenes.listener())?,
        waitset.attach_notification(pipeline.plans.listener())?,
        waitset.attach_notification(pipeline.executions.listener())?,
    ];
    let _tick = waitset.attach_interval(Duration::from_millis(100))?;
    let mut last_table = Instant::now() - Duration::from_secs(10);
    // A peer killed mid-connection can make one receive fail; the supervisor must outlive
    // that, and gives up only if the transport keeps failing.
    let mut failures = 0u32;
    loop {
        waitset.wait_and_process_once(|_| CallbackProgression::Continue)?;
        if stop.load(Ordering::SeqCst) {
            return Ok(None);
        }
        let now = Instant::now();
        for event in sup.tick(now) {
            match event {
                Event::Started { name, pid } => say(&format!("{name} started (pid {pid})")),
                Event::Exited { name, exit } => say(&format!("{name} exited: {exit}")),
                Event::GaveUp { name, reason, exit_code } => {
                    say(&format!("{name}: {reason}"));
                    if let Some(w) = &once {
                        return Ok(Some(w.on_gave_up(name, &reason, exit_code)));
                    }
                }
            }
        }
        if sup.take_changed() || now.duration_since(last_table) >= Duration::from_secs(1) {
            let t = sup.table();
            if let Err(e) = table.publish(|m: &mut SupervisorMsg| m.fill(&t)) {
                tracing::error!("cannot publish the process table: {e}");
            }
            last_table = now;
        }
        match table.maintain().and_then(|()| pipeline.follow(&mut once)) {
            Ok(Some(finish)) => return Ok(Some(finish)),
            Ok(None) => failures = 0,
            Err(e) => {
                failures += 1;
                tracing::warn!("transport: {e} ({failures} in a row)");
                if failures >= 100 {
                    return Err(e);
                }
            }
        }
        if let Some(f) = once.as_ref().and_then(|w| w.check(now)) {
            return Ok(Some(f));
        }
    }
}

/// What the supervisor follows of the pipeline, to print progress and end `--once` runs.
struct Pipeline<'a> {
    scenes: Subscriber<SceneMsg>,
    plans: Subscriber<PlanMsg>,
    executions: Subscriber<ExecutionMsg>,
    states: Subscriber<RobotStateMsg>,
    seen_scene: std::cell::Cell<Option<ContentId>>,
    summaries: Summaries<'a>,
}

/// What the build summaries need.
struct Summaries<'a> {
    config: &'a CellConfig,
    recent: std::cell::RefCell<Recent>,
}

impl Summaries<'_> {
    /// Prints the summary of the build of `plan_id`, which just ended, and writes its pictures.
    fn print(&self, plan_id: ContentId, states: &Subscriber<RobotStateMsg>) {
        let delivery = states.latest().ok().flatten().map(|m| m.command_delivery);
        match build_summary::summarise(self.config, plan_id, &self.recent.borrow(), delivery) {
            Ok(summary) => summary.lines().iter().for_each(|l| say(l)),
            Err(e) => say(&format!("no build summary: {e}")),
        }
    }
}

impl Pipeline<'_> {
    fn follow(&self, once: &mut Option<OnceWatch>) -> Result<Option<Finish>, TransportError> {
        while let Some(m) = self.scenes.receive()? {
            let id = m.scene_id();
            if self.seen_scene.replace(Some(id)) == Some(id) {
                continue;
            }
            let Ok(s) = m.to_domain() else { continue };
            self.summaries.recent.borrow_mut().scene(s.clone(), m.header().stamp_ns);
            say(&format!(
                "scene `{}` ({id}) on cell/scene: {} layout primitives, {} detections",
                s.name,
                s.layout.len(),
                s.target.len()
            ));
            if let Some(f) = once.as_mut().and_then(|w| w.on_scene(id, &s.name)) {
                return Ok(Some(f));
            }
        }
        while let Some(m) = self.plans.receive()? {
            let Ok(plan) = m.to_domain() else { continue };
            self.summaries.recent.borrow_mut().plan(m.plan_id(), plan.clone(), m.header().stamp_ns);
            say(&format!(
                "plan {} for scene {}: {:?}, {} steps, {} rollouts, {:.1} ms",
                m.plan_id(),
                plan.scene_id.map(|s| s.to_string()).unwrap_or_default(),
                plan.status,
                plan.steps.len(),
                plan.rollouts,
                plan.elapsed_ms
            ));
            if let Some(f) = once.as_mut().and_then(|w| w.on_plan(m.plan_id(), &plan)) {
                return Ok(Some(f));
            }
        }
        while let Some(m) = self.executions.receive()? {
            let Ok(e) = m.to_domain() else { continue };
            self.summaries.recent.borrow_mut().execution(&e, m.header().stamp_ns);
            match e.outcome {
                Outcome::Started => {}
                Outcome::BuildDone => {
                    say(&e.to_string());
                    self.summaries.print(e.plan_id, &self.states);
                }
                _ => say(&e.to_string()),
            }
            if let Some(f) = once.as_mut().and_then(|w| w.on_execution(&e)) {
                return Ok(Some(f));
            }
        }
        Ok(None)
    }
}

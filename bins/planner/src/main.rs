//! `planner`: `solve` plans one scene file, `render` draws a plan, `synth` writes synthetic
//! scenes, `bench` prints the paper's tables for the suite, and `run` is the cell process
//! that plans each scene of `cell/scene` and publishes it on `cell/plan`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use copycell_config::durable::write_atomic;
use copycell_messages::{PlanMsg, SceneMsg};
use copycell_model::{FileError, InputError, Plan, Scene};
use copycell_planner::bench::{BenchOptions, bench};
use copycell_planner::service::{Planned, Planner, control_reply};
use copycell_planner::synth::{self, SynthSettings};
use copycell_planner::{QpForm, Reward, Search, Settings, render, solve, suite, synth_files};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_transport::channels::{PLAN, SCENE};
use copycell_transport::waitset::{self, CallbackProgression};
use copycell_transport::{
    CellNode, IceoryxConfig, Publisher, SignalHandling, Subscriber, TransportError, iceoryx2_config,
};

/// The largest scene or plan file read (bytes).
const MAX_FILE_BYTES: u64 = 64 << 20;

#[derive(Parser)]
#[command(name = "planner", about = "Assembly planning from observations: STRIPS + MCTS + convex optimisation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SearchArg {
    Mcts,
    Random,
}

#[derive(Clone, Copy, ValueEnum)]
enum RewardArg {
    Dense,
    Sparse,
}

#[derive(Clone, Copy, ValueEnum)]
enum QpArg {
    /// x and y apart, per group of primitives, exact dual active-set solver.
    Decoupled,
    /// The same problems, solved by clarabel.
    DecoupledClarabel,
    /// The paper's single problem over x, y and z, solved by clarabel.
    Coupled,
}

#[derive(clap::Args)]
struct SearchArgs {
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long)]
    max_rollouts: Option<u64>,
    /// A wall-clock limit (interactive use only: the plan is then not reproducible).
    #[arg(long)]
    time_limit_ms: Option<u64>,
    #[arg(long, value_enum)]
    search: Option<SearchArg>,
    #[arg(long, value_enum)]
    reward: Option<RewardArg>,
    /// Do not favour operators on detected primitives.
    #[arg(long)]
    unguided: bool,
    #[arg(long)]
    no_penetration_removal: bool,
    /// Check only the finished structure, not every intermediate one.
    #[arg(long)]
    no_prefix_check: bool,
    /// Let the open fingers touch primitives already placed.
    #[arg(long)]
    no_gripper_clearance: bool,
    /// Keep the fingers clear of what is built, but not the palm above them.
    #[arg(long)]
    no_palm_clearance: bool,
    /// The stability margin (m).
    #[arg(long)]
    margin: Option<f64>,
    #[arg(long, value_enum)]
    qp: Option<QpArg>,
    /// The cell.toml whose [planner] and [gripper] are the defaults (default: config/cell.toml if present).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Plan one scene; writes assembly-plan/1 to stdout or --out.
    Solve {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        search: SearchArgs,
    },
    /// Draw front, side and top views of a plan as SVG.
    Render {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        plan: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a synthetic scene folder: scene.json, target.csv, target-camera.json, truth.json.
    Synth {
        #[arg(long)]
        out: PathBuf,
        /// One of the suite's structures: a, b, c, or gen-K (K in 0..30).
        #[arg(long, conflicts_with = "n")]
        structure: Option<String>,
        /// A random structure of this many primitives.
        #[arg(long)]
        n: Option<usize>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 0)]
        false_positives: usize,
        #[arg(long, default_value_t = 0)]
        outliers: usize,
    },
    /// Print the paper's tables for the suite.
    Bench {
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// How many of the generated scenes to run.
        #[arg(long, default_value_t = suite::GENERATED)]
        generated: usize,
        /// Skip the ablation tables.
        #[arg(long)]
        no_ablations: bool,
        /// Measure the generated suite's copy over this many planner seeds (the configured
        /// one and those after it), not only the configured one.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        suite_seeds: u64,
        #[command(flatten)]
        search: SearchArgs,
    },
    /// Run as the cell's planner process.
    Run {
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Solve { scene, out, search } => {
            init_logging("planner", "warn");
            let settings = match settings(&search) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let scene = match read_scene(&scene) {
                Ok(s) => s,
                Err(e) => return bad_input(&e),
            };
            match solve(&scene, &settings, &mut || false) {
                Ok((plan, outcome)) => {
                    eprintln!(
                        "plan {} ({:?}): reward {:.3}, {} rollouts, {:.1} ms, stopped: {:?}",
                        plan.id(),
                        plan.status,
                        plan.reward,
                        plan.rollouts,
                        plan.elapsed_ms,
                        outcome.stop
                    );
                    let s = &outcome.stats;
                    eprintln!(
                        "  {} infeasible, {} interpenetrating, {} stability checks, {} visibility checks, {} fell ({} repaired), {} solves, {} tree nodes; polish: {} builds placed, {} steps taken",
                        s.infeasible,
                        s.penetrating,
                        s.stability_checks,
                        s.visibility_checks,
                        s.fell,
                        s.repaired,
                        s.solves,
                        s.tree_nodes,
                        s.polish_moves,
                        s.polished
                    );
                    write_text(&(plan.to_json_string() + "\n"), out.as_deref())
                }
                Err(e) => {
                    eprintln!("error: {}: {e}", scene_name(&scene));
                    ExitCode::from(exit::BAD_INPUT)
                }
            }
        }
        Command::Render { scene, plan, out } => {
            let scene = match read_scene(&scene) {
                Ok(s) => s,
                Err(e) => return bad_input(&e),
            };
            let plan = match read_file(&plan).and_then(|(p, t)| Plan::from_json_str(&t).map_err(|e| e.in_file(p))) {
                Ok(p) => p,
                Err(e) => return bad_input(&e),
            };
            write_text(&render::render(&scene, &plan), Some(&out))
        }
        Command::Synth { out, structure, n, seed, false_positives, outliers } => {
            let library = suite::library();
            let settings = SynthSettings { false_positives, outliers, ..SynthSettings::default() };
            let made = match (structure.as_deref(), n) {
                (Some(s), _) => {
                    let s = s.to_ascii_lowercase();
                    let paper = suite::paper_structures();
                    match s.as_str() {
                        "a" => Some(paper[0].synth.clone()),
                        "b" => Some(paper[1].synth.clone()),
                        "c" => Some(paper[2].synth.clone()),
                        other => other
                            .strip_prefix("gen-")
                            .and_then(|k| k.parse::<usize>().ok())
                            .filter(|&k| k < suite::GENERATED)
                            .map(|k| suite::generated(k).synth),
                    }
                }
                (None, Some(n)) if (1..=64).contains(&n) => {
                    let mut rng = synth::rng(seed);
                    synth::random_truth(&library, n, &mut rng, &Settings::default()).map(|truth| {
                        let name = format!("synth-n{n}-s{seed}");
                        synth::observe_at_random(&name, &library, &truth, &settings, &mut rng)
                    })
                }
                _ => None,
            };
            let Some(made) = made else {
                eprintln!("error: give --structure a|b|c|gen-K (K < {}), or --n N with N in 1..=64", suite::GENERATED);
                return ExitCode::from(exit::BAD_INPUT);
            };
            match synth_files::write_folder(&out, &made) {
                Ok(()) => {
                    eprintln!(
                        "{}: {} primitives, {} detections -> {}",
                        made.scene.name,
                        made.truth.prims.len(),
                        made.scene.target.len(),
                        out.display()
                    );
                    ExitCode::from(exit::OK)
                }
                Err(e) => {
                    eprintln!("error: {}: cannot write: {e}", out.display());
                    ExitCode::from(exit::FAILED)
                }
            }
        }
        Command::Bench { seeds, generated, no_ablations, suite_seeds, search } => {
            init_logging("planner", "warn");
            let settings = match settings(&search) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let options = BenchOptions {
                seeds,
                generated: generated.min(suite::GENERATED),
                ablations: !no_ablations,
                suite_seeds,
            };
            print!("{}", bench(&options, &settings));
            ExitCode::from(exit::OK)
        }
        Command::Run { config } => run(&config),
    }
}

fn scene_name(scene: &Scene) -> String {
    format!("scene `{}`", scene.name)
}

fn bad_input(e: &FileError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(exit::BAD_INPUT)
}

fn read_file(path: &Path) -> Result<(PathBuf, String), FileError> {
    let size = std::fs::metadata(path).map_err(|e| FileError::io(path, &e))?.len();
    if size > MAX_FILE_BYTES {
        return Err(InputError::whole(format!("{size} bytes is more than the {MAX_FILE_BYTES} read")).in_file(path));
    }
    let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
    Ok((path.to_path_buf(), text))
}

fn read_scene(path: &Path) -> Result<Scene, FileError> {
    let (path, text) = read_file(path)?;
    Scene::from_json_str(&text).map_err(|e| e.in_file(path))
}

fn write_text(text: &str, out: Option<&Path>) -> ExitCode {
    match out {
        Some(path) => match write_atomic(path, text.as_bytes()) {
            Ok(()) => ExitCode::from(exit::OK),
            Err(e) => {
                eprintln!("error: {}: cannot write: {e}", path.display());
                ExitCode::from(exit::FAILED)
            }
        },
        None => {
            print!("{text}");
            ExitCode::from(exit::OK)
        }
    }
}

/// The search settings: cell.toml's (or the built-in defaults), then the flags.
fn settings(args: &SearchArgs) -> Result<Settings, ExitCode> {
    let path = args.config.clone().or_else(|| Some(default_config_path()).filter(|p| p.is_file()));
    let mut s = match path {
        Some(path) => Settings::from_config(&load_config(&path)?),
        None => Settings::default(),
    };
    if let Some(seed) = args.seed {
        s.planner.seed = seed;
    }
    if let Some(n) = args.max_rollouts {
        if n == 0 {
            eprintln!("error: --max-rollouts must be at least 1");
            return Err(ExitCode::from(exit::BAD_INPUT));
        }
        s.planner.max_rollouts = n;
    }
    s.time_limit = args.time_limit_ms.map(Duration::from_millis);
    if let Some(search) = args.search {
        s.planner.search = match search {
            SearchArg::Mcts => Search::Mcts,
            SearchArg::Random => Search::Random,
        };
    }
    if let Some(reward) = args.reward {
        s.planner.reward = match reward {
            RewardArg::Dense => Reward::Dense,
            RewardArg::Sparse => Reward::Sparse,
        };
    }
    if let Some(qp) = args.qp {
        s.qp = match qp {
            QpArg::Decoupled => QpForm::Decoupled,
            QpArg::DecoupledClarabel => QpForm::DecoupledClarabel,
            QpArg::Coupled => QpForm::Coupled,
        };
    }
    if let Some(m) = args.margin {
        if !(m.is_finite() && m >= 0.0) {
            eprintln!("error: --margin {m} must be zero or a positive length");
            return Err(ExitCode::from(exit::BAD_INPUT));
        }
        s.planner.stability_margin_m = m;
    }
    s.planner.guided &= !args.unguided;
    s.planner.penetration_removal &= !args.no_penetration_removal;
    s.planner.check_prefixes &= !args.no_prefix_check;
    s.planner.gripper_clearance &= !args.no_gripper_clearance;
    s.planner.palm_clearance &= !args.no_palm_clearance;
    Ok(s)
}

/// The cell process: wires [`Planner`] to `cell/scene`, `cell/plan` and `cell/control`.
fn run(config_path: &Path) -> ExitCode {
    let config = match load_config(config_path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("planner", &config.log.level);
    let ice = match iceoryx2_config(&config) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let mut planner = Planner::new(&config);
    match serve(&mut planner, &ice) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// How often the search looks for a newer scene (rollouts).
const CANCEL_POLL_ROLLOUTS: u32 = 32;

fn serve(planner: &mut Planner, ice: &IceoryxConfig) -> Result<(), TransportError> {
    let node = CellNode::new("planner", ice, SignalHandling::Iceoryx2)?;
    let scenes = node.subscriber(&SCENE)?;
    let mut plans = node.publisher(&PLAN)?;
    let control = node.control_server()?;
    let waitset = node.waitset()?;
    let scene_guard = waitset.attach_notification(scenes.listener())?;
    let control_guard = waitset.attach_notification(control.listener())?;
    let tick = waitset.attach_interval(Duration::from_millis(100))?;
    tracing::info!("waiting for scenes on {}", SCENE.name);
    let mut failure = None;
    let mut pending: Option<Scene> = None;
    // The history sample of a restarted planner arrives without a fresh notification.
    let mut first = true;
    let result = waitset.wait_and_process(|id| {
        if id.has_event_from(&control_guard)
            && let Err(e) = control.serve(control_reply)
        {
            tracing::error!("{e}");
        }
        if first || id.has_event_from(&scene_guard) {
            first = false;
            if let Some(scene) = newest_scene(&scenes) {
                pending = Some(scene);
            }
        }
        while let Some(scene) = pending.take() {
            let mut polls = 0u32;
            let mut newer: Option<Scene> = None;
            let mut cancel = || {
                polls += 1;
                if !polls.is_multiple_of(CANCEL_POLL_ROLLOUTS) {
                    return false;
                }
                match newest_scene(&scenes) {
                    Some(s) if s.id() != scene.id() => {
                        newer = Some(s);
                        true
                    }
                    _ => false,
                }
            };
            match planner.handle(&scene, &mut cancel) {
                Planned::Plan(plan) => publish(&mut plans, &plan),
                Planned::AlreadyPlanned => tracing::info!("scene `{}` ({}) is planned already", scene.name, scene.id()),
                Planned::Cancelled => tracing::info!("a newer scene arrived: dropped the search for `{}`", scene.name),
            }
            pending = newer;
        }
        if id.has_event_from(&tick)
            && let Err(e) = plans.maintain()
        {
            failure = Some(e);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    })?;
    waitset::finish(result, failure)
}

/// The newest valid scene waiting on the channel, if any; bad messages are logged and dropped.
fn newest_scene(scenes: &Subscriber<SceneMsg>) -> Option<Scene> {
    let mut newest = None;
    loop {
        match scenes.receive() {
            Ok(Some(msg)) => match msg.to_domain() {
                Ok(scene) => newest = Some(scene),
                Err(e) => tracing::error!("rejecting a cell/scene message: {e}"),
            },
            Ok(None) => return newest,
            Err(e) => {
                tracing::error!("{e}");
                return newest;
            }
        }
    }
}

fn publish(plans: &mut Publisher<PlanMsg>, plan: &Plan) {
    let id = plan.id();
    match plans.publish(|m: &mut PlanMsg| m.fill(plan, id)) {
        Ok(reached) => tracing::info!(
            "published plan {id} ({:?}, {} steps, {} rollouts, {:.1} ms) to {reached} subscriber(s)",
            plan.status,
            plan.steps.len(),
            plan.rollouts,
            plan.elapsed_ms
        ),
        Err(e) => tracing::error!("cannot publish plan {id}: {e}"),
    }
    // The search's tree and solver workspaces are gone: the process shrinks back, once the
    // plan is out.
    copycell_process::memory::release_free_memory();
}

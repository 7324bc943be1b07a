//! `motion`: `run` is the cell's executive process; `ik` and `fk` check the kinematics;
//! `check` plans and checks every motion of a plan file without a robot.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::{Parser, Subcommand};
use copycell_config::CellConfig;
use copycell_messages::{ExecutionMsg, PlanMsg, RobotCommandMsg, SceneMsg};
use copycell_model::{ContentId, Plan, Scene};
use copycell_motion::build::{Cell, Motion, plan_build};
use copycell_motion::executive::{BuildStore, Executive, Outbox, Settings};
use copycell_motion::journal::Journal;
use copycell_motion::kinematics_cli::{fk_json, ik_json, parse_joints, parse_pose, robot};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_transport::channels::{EXECUTION, PLAN, ROBOT_COMMAND, ROBOT_STATE, SCENE};
use copycell_transport::waitset::{self, CallbackProgression};
use copycell_transport::{
    CellNode, IceoryxConfig, Publisher, SignalHandling, Subscriber, TransportError, iceoryx2_config,
};

#[derive(Parser)]
#[command(name = "motion", about = "The executive: plans every motion of a plan and runs it on the robot")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run as the cell's motion process.
    Run {
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
        /// Plan and check every motion of each plan, and report, without sending a command.
        #[arg(long)]
        dry_run: bool,
        /// Slow every path (0 < s ≤ 1), on top of cell.toml's motion.speed_scale.
        #[arg(long)]
        speed_scale: Option<f64>,
    },
    /// Every IK solution of a flange pose (world frame) as a JSON array of 6-angle arrays.
    Ik {
        #[arg(long, default_value = "ur5")]
        robot: String,
        /// "x y z qx qy qz qw" (m, unit quaternion).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
    },
    /// The flange pose of six joint angles, as a formats.md Pose.
    Fk {
        #[arg(long, default_value = "ur5")]
        robot: String,
        /// "q1 q2 q3 q4 q5 q6" (rad).
        #[arg(long, allow_hyphen_values = true)]
        q: String,
    },
    /// Plan and check every motion of a plan from the home pose, and report (a dry run).
    Check {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        plan: PathBuf,
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Ik { robot: name, pose } => match (robot(&name), parse_pose(&pose)) {
            (Ok(model), Ok(pose)) => {
                println!("{}", ik_json(model, &pose));
                ExitCode::from(exit::OK)
            }
            (Err(e), _) | (_, Err(e)) => bad_input(&e),
        },
        Command::Fk { robot: name, q } => match (robot(&name), parse_joints(&q)) {
            (Ok(model), Ok(q)) => {
                println!("{}", fk_json(model, &q));
                ExitCode::from(exit::OK)
            }
            (Err(e), _) | (_, Err(e)) => bad_input(&e),
        },
        Command::Check { scene, plan, config } => check(&scene, &plan, &config),
        Command::Run { config, dry_run, speed_scale } => run(&config, dry_run, speed_scale),
    }
}

fn bad_input(e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(exit::BAD_INPUT)
}

/// The cell's geometry from `config`, with `--speed-scale` applied.
fn cell_of(config: &mut CellConfig, speed_scale: Option<f64>) -> Result<Cell, ExitCode> {
    if let Some(s) = speed_scale {
        if !(s.is_finite() && s > 0.0 && s <= 1.0) {
            return Err(bad_input(&format!("--speed-scale {s} must lie in (0, 1]")));
        }
        config.motion.speed_scale *= s;
    }
    Cell::from_config(config).map_err(|e| bad_input(&e))
}

fn check(scene: &std::path::Path, plan: &std::path::Path, config: &std::path::Path) -> ExitCode {
    init_logging("motion", "warn");
    let mut config = match load_config(config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let read = |path: &std::path::Path| std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()));
    let scene = match read(scene).and_then(|t| Scene::from_json_str(&t).map_err(|e| e.in_file(scene).to_string())) {
        Ok(s) => s,
        Err(e) => return bad_input(&e),
    };
    let plan = match read(plan).and_then(|t| Plan::from_json_str(&t).map_err(|e| e.in_file(plan).to_string())) {
        Ok(p) => p,
        Err(e) => return bad_input(&e),
    };
    let cell = match cell_of(&mut config, None) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let started = Instant::now();
    match plan_build(&cell, &scene, &plan, &cell.home) {
        Ok(build) => {
            let ms = started.elapsed().as_secs_f64() * 1e3;
            let mut total = 0.0;
            for s in &build.steps {
                let secs: f64 = s
                    .motions
                    .iter()
                    .map(|m| match m {
                        Motion::Path { path, .. } => path.duration(),
                        Motion::Gripper { .. } => config.motion.gripper_time_s,
                    })
                    .sum();
                total += secs;
                println!("step {} `{}`: {} motions, {secs:.1} s", s.step, s.object, s.motions.len());
            }
            if let Motion::Path { path, .. } = &build.home {
                total += path.duration();
            }
            println!("plan {}: every motion planned and checked in {ms:.0} ms; {total:.1} s of motion", plan.id());
            ExitCode::from(exit::OK)
        }
        Err(e) => {
            println!("plan {} rejected: {e}", plan.id());
            ExitCode::from(exit::FAILED)
        }
    }
}

fn run(config_path: &std::path::Path, dry_run: bool, speed_scale: Option<f64>) -> ExitCode {
    let mut config = match load_config(config_path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("motion", &config.log.level);
    let ice = match iceoryx2_config(&config) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let cell = match cell_of(&mut config, speed_scale) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let journal = match Journal::open(&config.state_dir().join("journal")) {
        Ok(j) => j,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::FAILED);
        }
    };
    // Ids unique across restarts: the robot side acks by id, and must never mistake a new
    // command for one an earlier run sent.
    let first_id = SystemTime::now().duration_since(UNIX_EPOCH).map_or(1, |d| d.as_nanos() as u64);
    let settings = Settings::from_config(&config.motion, dry_run);
    let mut exec = Executive::new(cell, settings, journal, BuildStore::new(&config.state_dir()), first_id);
    if dry_run {
        tracing::info!("dry run: plans are planned and checked, and no command is sent");
    }
    match serve(&mut exec, &ice) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// How many recent scenes are kept to pair with plans.
const SCENES_KEPT: usize = 4;

struct Ports {
    commands: Publisher<RobotCommandMsg>,
    progress: Publisher<ExecutionMsg>,
}

impl Ports {
    fn send(&mut self, out: Outbox) {
        for e in out.progress {
            tracing::info!("plan {} {e}", e.plan_id);
            if let Err(err) = self.progress.publish(|m: &mut ExecutionMsg| {
                m.fill(&e);
                Ok::<_, copycell_messages::MessageError>(())
            }) {
                tracing::error!("{err}");
            }
        }
        for c in out.commands {
            if let Err(err) = self.commands.publish(|m: &mut RobotCommandMsg| m.fill(&c)) {
                tracing::error!("cannot send command {}: {err}", c.id.0);
            }
        }
    }
}

#[derive(Debug, thiserror::Error)]
enum ServeError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The journal cannot be written: nothing may move without it.
    #[error("{0}; stopping, as nothing may move without the journal")]
    Executive(#[from] copycell_motion::executive::ExecutiveError),
}

fn serve(exec: &mut Executive, ice: &IceoryxConfig) -> Result<(), ServeError> {
    let node = CellNode::new("motion", ice, SignalHandling::Iceoryx2)?;
    let plans = node.subscriber(&PLAN)?;
    let scenes = node.subscriber(&SCENE)?;
    let states = node.subscriber(&ROBOT_STATE)?;
    let mut ports = Ports { commands: node.publisher(&ROBOT_COMMAND)?, progress: node.publisher(&EXECUTION)? };
    let control = node.control_server()?;
    let waitset = node.waitset()?;
    let plan_guard = waitset.attach_notification(plans.listener()).map_err(TransportError::from)?;
    let _scene_guard = waitset.attach_notification(scenes.listener()).map_err(TransportError::from)?;
    let _state_guard = waitset.attach_notification(states.listener()).map_err(TransportError::from)?;
    let control_guard = waitset.attach_notification(control.listener()).map_err(TransportError::from)?;
    let tick = waitset.attach_interval(Duration::from_millis(20)).map_err(TransportError::from)?;
    tracing::info!("waiting for plans on {} and robot state on {}", PLAN.name, ROBOT_STATE.name);
    let mut recent: VecDeque<Scene> = VecDeque::new();
    // The newest plan whose scene has not arrived yet.
    let mut unpaired: Option<Plan> = None;
    let mut failure = None;
    // History samples of a restarted process arrive without a fresh notification.
    let mut first = true;
    let result = waitset.wait_and_process(|id| {
        let now = Instant::now();
        let mut out = Outbox::default();
        let step = (|| -> Result<(), copycell_motion::executive::ExecutiveError> {
            // Scenes are read on every wake-up: a late subscriber's history sample arrives
            // without a notification.
            {
                for scene in drain(&scenes, |m: &SceneMsg| m.to_domain().map_err(|e| e.to_string())) {
                    recent.retain(|s| s.id() != scene.id());
                    recent.push_back(scene);
                    if recent.len() > SCENES_KEPT {
                        recent.pop_front();
                    }
                }
            }
            // Robot states on every wake-up too: the callback runs once per attachment that
            // fired, and a tick handled before the states' own turn must not find them stale
            // (after a long planning of the build's motions, say).
            {
                let (mut newest, mut restarted) = (None, false);
                loop {
                    match states.receive() {
                        Ok(Some(m)) => {
                            restarted |= m.sender_restarted;
                            match m.to_domain() {
                                Ok(state) => newest = Some(state),
                                Err(e) => tracing::error!("rejecting a {} message: {e}", states.channel()),
                            }
                        }
                        Ok(None) => break,
                        Err(e) => {
                            tracing::error!("{e}");
                            break;
                        }
                    }
                }
                if restarted {
                    exec.on_robot_restarted();
                }
                if let Some(state) = newest {
                    exec.on_robot_state(state, now, &mut out)?;
                }
            }
            if first || id.has_event_from(&plan_guard) {
                for plan in drain(&plans, |m: &PlanMsg| m.to_domain().map_err(|e| e.to_string())) {
                    if scene_of(&plan, &recent).is_none() {
                        tracing::info!(
                            "plan {} is for scene {}, not seen yet; it waits for its scene",
                            plan.id(),
                            plan.scene_id.map_or("(none)".to_string(), |s| s.to_string())
                        );
                    }
                    unpaired = Some(plan);
                }
            }
            if let Some(plan) = unpaired.take() {
                match scene_of(&plan, &recent) {
                    Some(scene) => exec.on_plan(plan, scene.clone(), now, &mut out)?,
                    None => unpaired = Some(plan),
                }
            }
            if id.has_event_from(&control_guard) {
                let mut failed = None;
                let served = control.serve(|command| match exec.on_control(command, now, &mut out) {
                    Ok(reply) => reply,
                    Err(e) => {
                        let text = e.to_string();
                        failed = Some(e);
                        (copycell_model::ControlOutcome::Refused, text)
                    }
                });
                if let Err(e) = served {
                    tracing::error!("{e}");
                }
                if let Some(e) = failed {
                    return Err(e);
                }
            }
            if id.has_event_from(&tick) {
                exec.on_tick(now, &mut out)?;
            }
            Ok(())
        })();
        first = false;
        ports.send(out);
        if let Err(e) = step {
            failure = Some(ServeError::from(e));
            return CallbackProgression::Stop;
        }
        if id.has_event_from(&tick)
            && let Err(e) = ports.progress.maintain().and_then(|()| ports.commands.maintain())
        {
            failure = Some(e.into());
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    let result = result.map_err(TransportError::from)?;
    match failure {
        Some(e) => Err(e),
        None => Ok(waitset::finish(result, None)?),
    }
}

/// Every valid message waiting on `sub`, oldest first; bad ones are logged and dropped.
fn drain<M: copycell_messages::Message, T>(sub: &Subscriber<M>, decode: impl Fn(&M) -> Result<T, String>) -> Vec<T> {
    let mut out = Vec::new();
    loop {
        match sub.receive() {
            Ok(Some(msg)) => match decode(&msg) {
                Ok(v) => out.push(v),
                Err(e) => tracing::error!("rejecting a {} message: {e}", sub.channel()),
            },
            Ok(None) => return out,
            Err(e) => {
                tracing::error!("{e}");
                return out;
            }
        }
    }
}

fn scene_of<'s>(plan: &Plan, recent: &'s VecDeque<Scene>) -> Option<&'s Scene> {
    let wanted: Option<ContentId> = plan.scene_id;
    recent.iter().rev().find(|s| Some(s.id()) == wanted)
}

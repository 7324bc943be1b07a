//! `mock-robot run`: the cell's robot side without a robot. It reads commands on
//! `cell/robot/command`, runs the simulation at `[robot] time_scale` times real time, and
//! publishes `cell/robot/state` at 125 Hz (`--state-hz`). Before each build's first command it lays out the
//! primitives of the build motion stored, as the cell's operator would.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use copycell_config::{BuildStore, CellConfig};
use copycell_kinematics::{Arm, Joints};
use copycell_messages::{CommandDelivery, Message, RobotCommandMsg, RobotStateMsg};
use copycell_mock_robot::sim::{Event, Faults, Settings, Sim};
use copycell_mock_robot::state_faults::StateFaults;
use copycell_model::{ControlCommand, ControlOutcome};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_sim_world::{BuildLayout, World};
use copycell_transport::channels::{ROBOT_COMMAND, ROBOT_STATE};
use copycell_transport::waitset::{self, CallbackProgression};
use copycell_transport::{CellNode, IceoryxConfig, SignalHandling, TransportError, iceoryx2_config};

#[derive(Parser)]
#[command(name = "mock-robot", about = "A simulated UR5, gripper and primitives on the cell's robot channels")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run as the cell's robot side.
    Run {
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
        /// Run the clock this many times faster than real time (default: [robot] time_scale).
        #[arg(long)]
        time_scale: Option<f64>,
        /// Inject a protective stop this many simulated seconds after the start.
        #[arg(long)]
        protective_stop_at: Option<f64>,
        /// Drop this fraction (0–1) of the state messages.
        #[arg(long, default_value_t = 0.0)]
        drop_state: f64,
        /// Publish every state message this many milliseconds late.
        #[arg(long, default_value_t = 0)]
        delay_state_ms: u64,
        /// Publish the state this often (Hz): 125 as a CB3, 500 as an e-Series.
        #[arg(long, default_value_t = 125.0)]
        state_hz: f64,
    },
}

/// While the arm moves, the world file (with the arm's state) is written this often (s of
/// simulated time).
const ARM_SAVE_S: f64 = 0.05;

fn main() -> ExitCode {
    let Command::Run { config, time_scale, protective_stop_at, drop_state, delay_state_ms, state_hz } =
        Cli::parse().command;
    if !(0.0..=1.0).contains(&drop_state) {
        eprintln!("error: --drop-state {drop_state} must lie in [0, 1]");
        return ExitCode::from(exit::BAD_INPUT);
    }
    if !(1.0..=1000.0).contains(&state_hz) {
        eprintln!("error: --state-hz {state_hz} must lie in [1, 1000]");
        return ExitCode::from(exit::BAD_INPUT);
    }
    let state_period = Duration::from_secs_f64(1.0 / state_hz);
    let state_faults = StateFaults::new(drop_state, Duration::from_millis(delay_state_ms));
    let config = match load_config(&config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("mock-robot", &config.log.level);
    let scale = time_scale.unwrap_or(config.robot.time_scale);
    if !(scale.is_finite() && scale > 0.0) {
        eprintln!("error: --time-scale {scale} must be greater than 0");
        return ExitCode::from(exit::BAD_INPUT);
    }
    let ice = match iceoryx2_config(&config) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let world_file = config.mock_world_file();
    let layout = BuildLayout::new(BuildStore::new(&config.state_dir()));
    let world = World::load(&world_file).unwrap_or_default();
    let mut sim = Sim::new(
        Arm::of(config.robot.model),
        settings(&config, Faults { protective_stop_at_s: protective_stop_at }),
        Joints::from(config.motion.home_q_rad),
        world,
    );
    tracing::info!(
        "simulating a {:?} at {scale}× real time; the world is kept in {}",
        config.robot.model,
        world_file.display()
    );
    match serve(&mut sim, layout, state_faults, &ice, scale, state_period, &world_file) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

fn settings(config: &CellConfig, faults: Faults) -> Settings {
    Settings {
        limits: config.robot.joint_limits.path_limits(),
        tcp_offset_m: config.motion.tcp_offset_m,
        stroke_m: config.gripper.stroke_m,
        gripper_speed_m_s: 0.1,
        faults,
    }
}

fn serve(
    sim: &mut Sim,
    mut layout: BuildLayout,
    mut faults: StateFaults,
    ice: &IceoryxConfig,
    scale: f64,
    state_period: Duration,
    world_file: &std::path::Path,
) -> Result<(), TransportError> {
    let node = CellNode::new("mock-robot", ice, SignalHandling::Iceoryx2)?;
    let commands = node.subscriber(&ROBOT_COMMAND)?;
    let mut states = node.publisher(&ROBOT_STATE)?;
    let control = node.control_server()?;
    let waitset = node.waitset()?;
    let _command_guard = waitset.attach_notification(commands.listener())?;
    let control_guard = waitset.attach_notification(control.listener())?;
    let tick = waitset.attach_interval(state_period)?;
    let mut last = Instant::now();
    // The simulated time of the last save of the world.
    let mut saved = 0.0;
    let mut failure = None;
    // How fast the commands reached the mock, reported with the state.
    let mut delivery = CommandDelivery::default();
    let result = waitset.wait_and_process(|id| {
        let mut changed = false;
        loop {
            match commands.receive() {
                Ok(Some(m)) => {
                    delivery.record(m.latency_ns);
                    match m.to_domain() {
                        Ok(command) => {
                            // A new build's first command finds its primitives laid out.
                            if let Some(l) = layout.follow(&mut sim.world) {
                                tracing::info!("{l}");
                                changed = true;
                            }
                            sim.command(command);
                        }
                        Err(e) => tracing::error!("rejecting a {} message: {e}", RobotCommandMsg::KIND),
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::error!("{e}");
                    break;
                }
            }
        }
        if id.has_event_from(&control_guard)
            && let Err(e) = control.serve(|command| match command {
                ControlCommand::Recover => match sim.recover() {
                    Ok(done) => (ControlOutcome::Done, done),
                    Err(why) => (ControlOutcome::Refused, why),
                },
                _ => (ControlOutcome::NotHandled, format!("the robot side acts on recover; {command} is motion's")),
            })
        {
            tracing::error!("{e}");
        }
        let now = Instant::now();
        let was_moving = sim.moving();
        for event in sim.advance(now.duration_since(last).as_secs_f64() * scale) {
            match &event {
                Event::Hand(h) => h.log(),
                Event::ProtectiveStop => tracing::warn!("injected protective stop"),
            }
            changed |= matches!(event, Event::Hand(_));
        }
        last = now;
        // On every change, when a command ends, and while moving every ARM_SAVE of simulated
        // time: a restarted mock finds the arm where it stopped.
        let ended = was_moving && !sim.moving();
        if changed || ended || (sim.moving() && sim.clock() - saved >= ARM_SAVE_S) {
            saved = sim.clock();
            if let Err(e) = sim.world_to_save().save(world_file) {
                tracing::error!("{}: cannot write the world: {e}", world_file.display());
            }
        }
        if id.has_event_from(&tick) {
            faults.push(now, sim.state());
            for state in faults.due(now) {
                if let Err(e) = states.publish(|m: &mut RobotStateMsg| {
                    m.fill(&state);
                    m.command_delivery = delivery;
                    Ok::<_, copycell_messages::MessageError>(())
                }) {
                    tracing::error!("{e}");
                }
            }
            if let Err(e) = states.maintain() {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })?;
    waitset::finish(result, failure)
}

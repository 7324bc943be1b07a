//! `ur-bridge run`: the cell's robot side on a real UR5 (or `mock-ur`). It keeps one RTDE
//! connection to the controller, reconnecting with backoff; each data package the
//! controller streams (125 Hz on a CB3, 500 Hz on e-Series) is one turn of the loop: the
//! bridge's frame goes back, commands from `cell/robot/command` are taken, and the state is
//! published on `cell/robot/state`. The operator's `recover` (on `cell/control`) goes to the
//! dashboard. The loop is paced by the controller's stream, so it sleeps in the socket, not
//! on a WaitSet.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use copycell_config::{CellConfig, GripperIo};
use copycell_messages::{CommandDelivery, Message, MessageError, RobotCommandMsg, RobotStateMsg};
use copycell_model::{ControlCommand, ControlOutcome};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_transport::channels::{ROBOT_COMMAND, ROBOT_STATE};
use copycell_transport::control::ControlServer;
use copycell_transport::{CellNode, Publisher, SignalHandling, Subscriber, TransportError, iceoryx2_config};
use copycell_ur_bridge::bridge::{Bridge, Recovery, Settings};
use copycell_ur_bridge::control_program::{ControlProgram, ProgramSettings};
use copycell_ur_bridge::controller_link::{Link, LinkError};
use copycell_ur_bridge::dashboard_client::Dashboard;
use copycell_ur_bridge::gripper::{Gripper, GripperReading, Robotiq, ToolOutputs};
use copycell_ur_bridge::rtde_client::ClientError;
use copycell_ur_bridge::streamer::Servo;

#[derive(Parser)]
#[command(name = "ur-bridge", about = "The cell's robot side on a UR5, over RTDE")]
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
        /// The controller's address (default: [robot] host).
        #[arg(long)]
        host: Option<String>,
        /// The RTDE port (default: [robot] rtde_port).
        #[arg(long)]
        rtde_port: Option<u16>,
        /// The dashboard port (default: [robot] dashboard_port).
        #[arg(long)]
        dashboard_port: Option<u16>,
        /// The secondary (script) port (default: [robot] script_port).
        #[arg(long)]
        script_port: Option<u16>,
        /// The Robotiq socket (default: [robot] gripper_port).
        #[arg(long)]
        gripper_port: Option<u16>,
        /// The RTDE rate (Hz; default: the controller's, 500 on e-Series, 125 on a CB3).
        #[arg(long)]
        frequency: Option<f64>,
    },
}

/// Socket timeouts: a controller silent this long is gone.
const IO_TIMEOUT: Duration = Duration::from_millis(500);
/// Reconnection backoff.
const FIRST_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_secs(5);
/// While disconnected, the loop turns (and the last state is republished) this often.
const IDLE: Duration = Duration::from_millis(20);
/// Publishers look for new subscribers this often.
const MAINTAIN: Duration = Duration::from_millis(100);
/// The script's largest servo step: the fastest joint's speed for this long (s).
const MAX_STEP_S: f64 = 0.1;
/// The control loop's SCHED_FIFO priority, where the process may have one.
const REALTIME_PRIORITY: i32 = 50;
/// How long a stopping bridge brakes the arm at most.
const BRAKE_LIMIT: Duration = Duration::from_secs(2);

struct Addresses {
    rtde: String,
    dashboard: String,
    script: String,
}

fn main() -> ExitCode {
    let Command::Run { config, host, rtde_port, dashboard_port, script_port, gripper_port, frequency } =
        Cli::parse().command;
    let config = match load_config(&config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("ur-bridge", &config.log.level);
    // Before any thread starts, so the gripper's thread has it too.
    copycell_process::realtime::realtime_or_warn("ur-bridge", REALTIME_PRIORITY);
    let r = &config.robot;
    let settings = settings(&config);
    let program_settings = ProgramSettings {
        payload_kg: r.payload_kg,
        payload_cog_z_m: r.payload_cog_z_m,
        watchdog_hz: r.watchdog_hz,
        stop_deceleration: settings.stop_deceleration,
        // Far beyond a period's step at the fastest joint, yet no jump across the workspace.
        max_step_rad: MAX_STEP_S * settings.limits.velocity.max(),
    };
    let program = match ControlProgram::load(&r.control_script, &program_settings) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: robot.control_script: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    if frequency.is_some_and(|f| !(f.is_finite() && f >= 2.0 * r.watchdog_hz && f <= 500.0)) {
        eprintln!(
            "error: --frequency must lie in [2 × robot.watchdog_hz, 500] Hz, so that the heartbeat keeps the watchdog fed"
        );
        return ExitCode::from(exit::BAD_INPUT);
    }
    let host = host.unwrap_or(r.host.clone());
    let at = |port: Option<u16>, default: u16| format!("{host}:{}", port.unwrap_or(default));
    let addresses = Addresses {
        rtde: at(rtde_port, r.rtde_port),
        dashboard: at(dashboard_port, r.dashboard_port),
        script: at(script_port, r.script_port),
    };
    let mut gripper: Box<dyn Gripper> = match r.gripper_io {
        GripperIo::Robotiq => Box::new(Robotiq::start(at(gripper_port, r.gripper_port))),
        GripperIo::ToolOutputs => {
            Box::new(ToolOutputs::new(r.tool_output, config.gripper.stroke_m, config.motion.gripper_time_s / 2.0))
        }
    };
    let ice = match iceoryx2_config(&config) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        tracing::error!("cannot handle Ctrl-C: {e}");
        return ExitCode::from(exit::FAILED);
    }
    // Program ids differ between runs: a program left by an earlier bridge is never taken for ours.
    let first_id = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| (d.as_millis() % (i32::MAX as u128 / 2)) as i32)
        .unwrap_or(1);
    let mut bridge = Bridge::new(settings, 1.0 / 125.0, first_id);
    tracing::info!("driving the UR at {} (gripper: {:?})", addresses.rtde, r.gripper_io);
    let tool_outputs = r.gripper_io == GripperIo::ToolOutputs;
    let result = (|| {
        let node = CellNode::new("ur-bridge", &ice, SignalHandling::Own)?;
        let mut ports = Ports {
            commands: node.subscriber(&ROBOT_COMMAND)?,
            states: node.publisher(&ROBOT_STATE)?,
            control: node.control_server()?,
            maintained: Instant::now(),
            delivery: CommandDelivery::default(),
        };
        let mut link: Option<Link> = None;
        let (mut backoff, mut next_try) = (FIRST_BACKOFF, Instant::now());
        while !stop.load(Ordering::SeqCst) {
            let Some(l) = &mut link else {
                if Instant::now() >= next_try {
                    match Link::connect(&addresses.rtde, frequency, tool_outputs, IO_TIMEOUT) {
                        Ok(l) => {
                            let (v, f) = (l.connected.controller_version, l.connected.frequency);
                            tracing::info!("connected: controller {}.{}.{}.{}, {f} Hz", v.0, v.1, v.2, v.3);
                            // Streaming: silence for a few periods, or the watchdog's time, is a lost link.
                            let silence = Duration::from_secs_f64((10.0 / f).max(2.0 / r.watchdog_hz));
                            if let Err(e) = l.set_timeout(silence) {
                                tracing::error!("{e}");
                                continue;
                            }
                            link = Some(l);
                            backoff = FIRST_BACKOFF;
                            continue;
                        }
                        Err(e) => {
                            tracing::warn!("{e}; trying again in {backoff:?}");
                            next_try = Instant::now() + backoff;
                            backoff = (backoff * 2).min(MAX_BACKOFF);
                        }
                    }
                }
                let reading = gripper.reading(None);
                ports.turn(&mut bridge, gripper.as_mut(), &reading, &addresses)?;
                std::thread::sleep(IDLE);
                continue;
            };
            let sample = match l.read() {
                Ok(s) => s,
                Err(_) if stop.load(Ordering::SeqCst) => break,
                Err(LinkError::Rtde(ClientError::Interrupted)) => continue,
                Err(e) => {
                    tracing::error!("the controller connection: {e}; reconnecting");
                    bridge.lost_connection();
                    link = None;
                    next_try = Instant::now();
                    continue;
                }
            };
            let reading = gripper.reading(Some(&sample));
            let frame = bridge.tick(&sample, &reading);
            if let Err(e) = l.write(&frame, gripper.tool_output()) {
                tracing::error!("the controller connection: {e}; reconnecting");
                bridge.lost_connection();
                link = None;
                continue;
            }
            ports.turn(&mut bridge, gripper.as_mut(), &reading, &addresses)?;
            if let Some(id) = bridge.wants_program(&reading) {
                match program.upload(id, &addresses.script, IO_TIMEOUT) {
                    Ok(()) => tracing::info!("control program {id} uploaded to {}", addresses.script),
                    Err(e) => tracing::error!("{e}"),
                }
            }
        }
        if let Some(l) = &mut link {
            brake(l, &mut bridge);
        }
        tracing::info!("stopping on request");
        Ok::<_, TransportError>(())
    })();
    match result {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// Before the bridge goes: stop frames until the arm rests (at most `BRAKE_LIMIT`), so that it
/// brakes at the configured deceleration rather than at the watchdog's stop.
fn brake(link: &mut Link, bridge: &mut Bridge) {
    let started = Instant::now();
    while started.elapsed() < BRAKE_LIMIT {
        let Ok(sample) = link.read() else { return };
        if link.write(&bridge.stop_frame(), None).is_err() || (sample.qd.amax() < 1e-3 && started.elapsed() > MAINTAIN)
        {
            return;
        }
    }
}

fn settings(config: &CellConfig) -> Settings {
    let r = &config.robot;
    Settings {
        limits: r.joint_limits.path_limits(),
        servo: Servo { lookahead: r.servo_lookahead_s, gain: r.servo_gain },
        stop_deceleration: r.joint_limits.acceleration_rad_s2.iter().copied().fold(f64::INFINITY, f64::min),
        start_tolerance_rad: 2e-3,
        arrival_rad: 1e-3,
        rest_rad_s: 0.01,
        settle_timeout_s: 2.0,
        ack_timeout_s: 0.25,
        stroke_m: config.gripper.stroke_m,
        squeeze_m: r.grip_squeeze_m,
        gripper_timeout_s: 3.0 * config.motion.gripper_time_s,
        upload_retry_s: 2.0,
    }
}

struct Ports {
    commands: Subscriber<RobotCommandMsg>,
    states: Publisher<RobotStateMsg>,
    control: ControlServer,
    maintained: Instant,
    /// How fast the commands reached the bridge, reported with the state.
    delivery: CommandDelivery,
}

impl Ports {
    /// Commands in, the operator's recover, the state out.
    fn turn(
        &mut self,
        bridge: &mut Bridge,
        gripper: &mut dyn Gripper,
        reading: &GripperReading,
        addresses: &Addresses,
    ) -> Result<(), TransportError> {
        while let Some(m) = self.commands.receive()? {
            self.delivery.record(m.latency_ns);
            match m.to_domain() {
                Ok(command) => {
                    if let Some(request) = bridge.command(command, reading) {
                        gripper.request(request);
                    }
                }
                Err(e) => tracing::error!("rejecting a {} message: {e}", RobotCommandMsg::KIND),
            }
        }
        self.control.serve(|command| match command {
            ControlCommand::Recover => recover(bridge, &addresses.dashboard),
            _ => (ControlOutcome::NotHandled, format!("the robot side acts on recover; {command} is motion's")),
        })?;
        if let Some(state) = bridge.state(reading)
            && let Err(e) = self.states.publish(|m: &mut RobotStateMsg| {
                m.fill(&state);
                m.command_delivery = self.delivery;
                Ok::<_, MessageError>(())
            })
        {
            tracing::error!("{e}");
        }
        if self.maintained.elapsed() >= MAINTAIN {
            self.maintained = Instant::now();
            self.states.maintain()?;
        }
        Ok(())
    }
}

/// The operator's `recover`: what the robot's state calls for, and nothing if it calls for
/// nothing.
fn recover(bridge: &mut Bridge, dashboard: &str) -> (ControlOutcome, String) {
    match bridge.recovery() {
        Recovery::NotConnected => (ControlOutcome::Refused, "not connected to the controller".into()),
        Recovery::Nothing => (ControlOutcome::Refused, "nothing to recover: the program runs normally".into()),
        Recovery::AtTheRobot(why) => (ControlOutcome::Refused, why),
        Recovery::RestartProgram => {
            bridge.recovered();
            (ControlOutcome::Done, "the control program is uploaded again".into())
        }
        Recovery::UnlockProtectiveStop => {
            match Dashboard::connect(dashboard, IO_TIMEOUT).and_then(|mut d| d.unlock_protective_stop()) {
                Ok(done) => {
                    bridge.recovered();
                    (ControlOutcome::Done, format!("{done}; the control program is uploaded again"))
                }
                Err(e) => (ControlOutcome::Refused, e.to_string()),
            }
        }
    }
}

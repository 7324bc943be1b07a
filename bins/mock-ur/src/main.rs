//! `mock-ur run`: a stand-in UR controller on loopback. So far it serves RTDE (every client
//! its own session, on one controller state) and the script port: a program uploaded there
//! that defines `copycell_control` starts the emulation of `ur5_control.script` on the
//! register frames clients write, with its heartbeat watchdog. The dashboard and gripper
//! sockets come next (issue 5).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use copycell_mock_ur::controller::ControllerState;
use copycell_mock_ur::rtde_session::Session;
use copycell_mock_ur::script_emulation::{Limits, ScriptEmulation};
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_rtde::registers::{Frame, INPUTS};
use copycell_rtde::{Framer, ToController};

#[derive(Parser)]
#[command(name = "mock-ur", about = "A stand-in UR controller on loopback")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve as the cell's UR controller.
    Run {
        #[arg(long, default_value_os_t = default_config_path())]
        config: PathBuf,
        /// The address to serve on (default: [robot] host).
        #[arg(long)]
        host: Option<String>,
        /// The RTDE port (default: [robot] rtde_port).
        #[arg(long)]
        rtde_port: Option<u16>,
        /// The secondary (script) port (default: [robot] script_port).
        #[arg(long)]
        script_port: Option<u16>,
        /// Run the controller's clock this many times faster (default: [robot] time_scale).
        #[arg(long)]
        time_scale: Option<f64>,
        /// The highest RTDE output rate (Hz): 125 for a CB3, 500 for an e-Series.
        #[arg(long, default_value_t = 125.0)]
        max_frequency: f64,
        /// The watchdog's minimum heartbeat frequency (Hz).
        #[arg(long, default_value_t = 20.0)]
        watchdog_hz: f64,
    },
}

/// The control period of the emulated controller (real time).
const PERIOD: Duration = Duration::from_millis(2);

struct Shared {
    controller: ControllerState,
    /// The control program, once uploaded.
    script: Option<ScriptEmulation>,
    limits: Limits,
    watchdog_hz: f64,
}

fn main() -> ExitCode {
    let Command::Run { config, host, rtde_port, script_port, time_scale, max_frequency, watchdog_hz } =
        Cli::parse().command;
    let config = match load_config(&config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("mock-ur", &config.log.level);
    let scale = time_scale.unwrap_or(config.robot.time_scale);
    if !(scale > 0.0 && max_frequency > 0.0 && watchdog_hz > 0.0) {
        eprintln!("error: --time-scale, --max-frequency and --watchdog-hz must be greater than 0");
        return ExitCode::from(exit::BAD_INPUT);
    }
    let host = host.unwrap_or(config.robot.host.clone());
    let address = (host.clone(), rtde_port.unwrap_or(config.robot.rtde_port));
    let script_address = (host, script_port.unwrap_or(config.robot.script_port));
    let bind = |(h, p): &(String, u16), what: &str| {
        let l = TcpListener::bind((h.as_str(), *p)).and_then(|l| l.set_nonblocking(true).map(|()| l));
        l.map_err(|e| tracing::error!("cannot serve {what} on {h}:{p}: {e}")).ok()
    };
    let (Some(listener), Some(script_listener)) = (bind(&address, "RTDE"), bind(&script_address, "scripts")) else {
        return ExitCode::from(exit::FAILED);
    };
    let l = &config.robot.joint_limits;
    let controller = ControllerState::running_at(config.motion.home_q_rad);
    let limits = Limits { velocity: l.velocity_rad_s, acceleration: l.acceleration_rad_s2 };
    let shared = Arc::new(Mutex::new(Shared { controller, script: None, limits, watchdog_hz }));
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        tracing::error!("cannot handle Ctrl-C: {e}");
        return ExitCode::from(exit::FAILED);
    }
    tracing::info!("serving RTDE on {}:{} at {scale}× real time", address.0, address.1);
    let emulation = shared.clone();
    let running = stop.clone();
    std::thread::spawn(move || control_loop(&emulation, &running, scale));
    while !stop.load(Ordering::SeqCst) {
        let mut idle = true;
        match listener.accept() {
            Ok((stream, peer)) => {
                idle = false;
                tracing::info!("RTDE client {peer} connected");
                let shared = shared.clone();
                std::thread::spawn(move || serve_client(stream, &shared, max_frequency));
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => tracing::error!("accept: {e}"),
        }
        match script_listener.accept() {
            Ok((stream, peer)) => {
                idle = false;
                let shared = shared.clone();
                std::thread::spawn(move || receive_program(stream, peer, &shared));
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => tracing::error!("accept: {e}"),
        }
        if idle {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    tracing::info!("stopping on request");
    ExitCode::from(exit::OK)
}

/// The controller's clock: every period, the script emulation on the newest register frame.
fn control_loop(shared: &Mutex<Shared>, stop: &AtomicBool, scale: f64) {
    let mut next = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        next += PERIOD;
        if let Ok(mut s) = shared.lock() {
            let values: Option<Vec<_>> = INPUTS.iter().map(|(n, _)| s.controller.inputs.get(*n).copied()).collect();
            let frame = values.and_then(|v| Frame::from_values(&v).ok());
            let Shared { controller, script, .. } = &mut *s;
            match script {
                Some(script) => script.tick(controller, frame.as_ref(), PERIOD.as_secs_f64() * scale),
                None => controller.timestamp += PERIOD.as_secs_f64() * scale,
            }
        }
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
}

/// The longest program accepted on the script port (bytes).
const MAX_PROGRAM: usize = 1 << 20;

/// A program sent to the script port: one that defines `copycell_control` (re)starts the
/// emulated control program, as the controller runs what it is sent.
fn receive_program(mut stream: TcpStream, peer: std::net::SocketAddr, shared: &Mutex<Shared>) {
    let mut text = Vec::new();
    let _ = stream.set_read_timeout(Some(Duration::from_millis(500)));
    let mut buf = [0u8; 4096];
    // Until the sender closes, or half a second of silence.
    while let Ok(n) = stream.read(&mut buf) {
        if n == 0 || text.len() + n > MAX_PROGRAM {
            break;
        }
        text.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&text);
    if !text.contains("def copycell_control():") {
        tracing::warn!("a program from {peer} without `def copycell_control():` ({} bytes): not run", text.len());
        return;
    }
    if let Ok(mut s) = shared.lock() {
        let (limits, hz) = (s.limits.clone(), s.watchdog_hz);
        let emulation = ScriptEmulation::start(&mut s.controller, limits, hz);
        s.script = Some(emulation);
        tracing::info!("program copycell_control from {peer} started");
    }
}

/// One RTDE client until it leaves or breaks the protocol; its inputs are freed after.
fn serve_client(mut stream: TcpStream, shared: &Mutex<Shared>, max_frequency: f64) {
    let mut session = Session::new(max_frequency);
    if stream.set_read_timeout(Some(Duration::from_millis(1))).is_err() {
        return;
    }
    let mut framer = Framer::default();
    let mut buf = [0u8; 4096];
    let mut last_sample = Instant::now();
    let why = loop {
        match stream.read(&mut buf) {
            Ok(0) => break "the client closed the connection".to_string(),
            Ok(n) => framer.push(&buf[..n]),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => break e.to_string(),
        }
        let mut failed = None;
        loop {
            let package = match framer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => {
                    failed = Some(e.to_string());
                    break;
                }
            };
            let answer = match ToController::from_package(&package) {
                Ok(request) => match shared.lock() {
                    Ok(mut s) => session.handle(request, &mut s.controller).map_err(|e| e.to_string()),
                    Err(_) => Err("the controller state is poisoned".to_string()),
                },
                Err(e) => Err(e.to_string()),
            };
            match answer.map(|a| a.map(|a| a.to_package().and_then(|p| p.encode()))) {
                Ok(Some(Ok(bytes))) => {
                    if let Err(e) = stream.write_all(&bytes) {
                        failed = Some(e.to_string());
                        break;
                    }
                }
                Ok(Some(Err(e))) => failed = Some(e.to_string()),
                Ok(None) => {}
                Err(e) => failed = Some(e),
            }
        }
        if let Some(e) = failed {
            break e;
        }
        if let Some(period) = session.period()
            && last_sample.elapsed() >= period
        {
            last_sample += period;
            if last_sample.elapsed() > period {
                last_sample = Instant::now();
            }
            let sample = shared.lock().ok().and_then(|s| session.sample(&s.controller));
            if let Some(bytes) = sample.and_then(|d| d.to_package().and_then(|p| p.encode()).ok())
                && let Err(e) = stream.write_all(&bytes)
            {
                break e.to_string();
            }
        }
    };
    tracing::info!("RTDE client gone: {why}");
    if let Ok(mut s) = shared.lock() {
        s.controller.release_inputs(&session.input_names());
    }
}

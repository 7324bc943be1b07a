//! `mock-ur run`: a stand-in UR controller on loopback. It serves, on one emulated controller
//! (`copycell_mock_ur::emulator`): RTDE (every client its own session), the script port (a
//! program that defines `copycell_control` starts the emulation of `ur5_control.script` on
//! the register frames clients write, with its heartbeat watchdog), the dashboard (with the
//! protective-stop recovery) and the Robotiq socket (an emulated 2F-85). The control loop
//! ticks the controller every 2 ms of real time, times `--time-scale`, except while mock-ur
//! itself is behind (`copycell_mock_ur::pace`: the machine stalled it, as a real controller
//! is never stalled): then the controller's clock stands still. The fault options
//! (`--protective-stop-at`, `--drop-connections-at`, `--slow-ms`) inject faults at set
//! controller times. This file only wires the library to sockets and to the clock.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use copycell_kinematics::Arm;
use copycell_mock_ur::dashboard_server::{GREETING, respond};
use copycell_mock_ur::emulator::{Emulator, Setup};
use copycell_mock_ur::faults::{FaultPlan, Slow};
use copycell_mock_ur::lines::LineBuffer;
use copycell_mock_ur::pace::{Lag, Paces, Schedule, SessionPace};
use copycell_mock_ur::rtde_session::{CONTROLLER_VERSION, E_SERIES_VERSION, Session};
use copycell_mock_ur::script_emulation::Limits;
use copycell_mock_ur::workcell::Workcell;
use copycell_process::{default_config_path, exit, init_logging, load_config};
use copycell_rtde::{Framer, ToController};
use copycell_ur_text::MAX_LINE;

#[derive(Parser)]
#[command(name = "mock-ur", about = "A stand-in UR controller on loopback")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve as the cell's UR controller.
    Run(Run),
}

#[derive(clap::Args)]
struct Run {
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
    /// The dashboard server's port (default: [robot] dashboard_port).
    #[arg(long)]
    dashboard_port: Option<u16>,
    /// The Robotiq gripper socket's port (default: [robot] gripper_port).
    #[arg(long)]
    gripper_port: Option<u16>,
    /// Run the controller's clock this many times faster (default: [robot] time_scale).
    #[arg(long)]
    time_scale: Option<f64>,
    /// Be an e-Series controller: version 5.15 and up to 500 Hz of RTDE output.
    #[arg(long)]
    e_series: bool,
    /// The highest RTDE output rate (Hz) (default: 125 for a CB3, 500 with --e-series).
    #[arg(long)]
    max_frequency: Option<f64>,
    /// The watchdog's minimum heartbeat frequency (Hz) (default: [robot] watchdog_hz).
    #[arg(long)]
    watchdog_hz: Option<f64>,
    /// An object this wide (m) between the gripper's fingers: closing stalls on it.
    #[arg(long, conflicts_with = "primitives")]
    grip_object_width_m: Option<f64>,
    /// Simulate the primitives on the table: each build's laid out from the build motion
    /// stored in var/<prefix>/state/, and the world kept in state/mock-world.json, as
    /// mock-robot does. For whole builds through the mock.
    #[arg(long)]
    primitives: bool,
    /// A protective stop at this controller time (s since start).
    #[arg(long)]
    protective_stop_at: Option<f64>,
    /// Every RTDE connection closed at this controller time (s since start), once.
    #[arg(long)]
    drop_connections_at: Option<f64>,
    /// Hold each RTDE data package back this long (ms): a slow controller.
    #[arg(long)]
    slow_ms: Option<u64>,
    /// The slow controller from this controller time on (s).
    #[arg(long, requires = "slow_ms", default_value_t = 0.0)]
    slow_at: f64,
    /// The slow controller for this long (controller s; default: for good).
    #[arg(long, requires = "slow_ms")]
    slow_for_s: Option<f64>,
}

/// The control period of the emulated controller (real time).
const PERIOD: Duration = Duration::from_millis(2);

/// The emulated controller and the pace of the RTDE sessions serving it.
struct Shared {
    emulator: Mutex<Emulator>,
    paces: Paces,
}

fn main() -> ExitCode {
    let Command::Run(run) = Cli::parse().command;
    let config = match load_config(&run.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    init_logging("mock-ur", &config.log.level);
    // A controller is real-time: its threads (the clock, the RTDE streams) get it too.
    copycell_process::realtime::realtime_or_warn("mock-ur", 40);
    let r = &config.robot;
    let scale = run.time_scale.unwrap_or(r.time_scale);
    let max_frequency = run.max_frequency.unwrap_or(if run.e_series { 500.0 } else { 125.0 });
    if !([scale, max_frequency].iter().all(|x| x.is_finite() && *x > 0.0)) {
        eprintln!("error: --time-scale and --max-frequency must be finite and greater than 0");
        return ExitCode::from(exit::BAD_INPUT);
    }
    let version = if run.e_series { E_SERIES_VERSION } else { CONTROLLER_VERSION };
    let l = &r.joint_limits;
    let setup = Setup {
        q: config.motion.home_q_rad,
        arm: Arm::of(r.model),
        limits: Limits { velocity: l.velocity_rad_s, acceleration: l.acceleration_rad_s2 },
        // The watchdog guards the link, whose heartbeats come in real time: in the scaled
        // clock its timeout is `scale` times longer.
        watchdog_hz: run.watchdog_hz.unwrap_or(r.watchdog_hz) / scale,
        version,
        faults: FaultPlan {
            protective_stop_at: run.protective_stop_at,
            drop_connections_at: run.drop_connections_at,
            slow: run.slow_ms.map(|ms| Slow {
                delay: Duration::from_millis(ms),
                from: run.slow_at,
                duration: run.slow_for_s,
            }),
        },
        grip_object_width_m: run.grip_object_width_m,
        time_scale: scale,
    };
    let watchdog = Duration::from_secs_f64(1.0 / (setup.watchdog_hz * scale));
    let shared = match Emulator::new(setup) {
        Ok(mut e) => {
            if run.primitives {
                e.workcell = Some(Workcell::new(&config.state_dir(), config.motion.tcp_offset_m));
            }
            Arc::new(Shared { emulator: Mutex::new(e), paces: Paces::default() })
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    let host = run.host.unwrap_or(r.host.clone());
    let bind = |port: u16, what: &str| {
        let l = TcpListener::bind((host.as_str(), port)).and_then(|l| l.set_nonblocking(true).map(|()| l));
        l.map_err(|e| tracing::error!("cannot serve {what} on {host}:{port}: {e}")).ok()
    };
    let (Some(rtde), Some(script), Some(dashboard), Some(gripper)) = (
        bind(run.rtde_port.unwrap_or(r.rtde_port), "RTDE"),
        bind(run.script_port.unwrap_or(r.script_port), "scripts"),
        bind(run.dashboard_port.unwrap_or(r.dashboard_port), "the dashboard"),
        bind(run.gripper_port.unwrap_or(r.gripper_port), "the gripper"),
    ) else {
        return ExitCode::from(exit::FAILED);
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        tracing::error!("cannot handle Ctrl-C: {e}");
        return ExitCode::from(exit::FAILED);
    }
    let ports = [&rtde, &script, &dashboard, &gripper].map(|l| l.local_addr().map(|a| a.port()).unwrap_or(0));
    tracing::info!(
        "serving on {host} (RTDE {}, scripts {}, dashboard {}, gripper {}) at {scale}× real time",
        ports[0],
        ports[1],
        ports[2],
        ports[3]
    );
    let clock = shared.clone();
    let running = stop.clone();
    std::thread::spawn(move || control_loop(&clock, &running, scale, watchdog));
    type Serve = fn(TcpStream, SocketAddr, &Shared, f64);
    let servers: [(&TcpListener, Serve); 4] = [
        (&rtde, serve_rtde),
        (&script, |s, peer, c, _| receive_program(s, peer, &c.emulator)),
        (&dashboard, |s, peer, c, _| serve_dashboard(s, peer, &c.emulator)),
        (&gripper, |s, peer, c, _| serve_gripper(s, peer, &c.emulator)),
    ];
    while !stop.load(Ordering::SeqCst) {
        let mut idle = true;
        for (listener, serve) in &servers {
            match listener.accept() {
                Ok((stream, peer)) => {
                    idle = false;
                    let shared = shared.clone();
                    let serve = *serve;
                    std::thread::spawn(move || {
                        if stream.set_nonblocking(false).is_ok() {
                            serve(stream, peer, &shared, max_frequency);
                        }
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => tracing::error!("accept: {e}"),
            }
        }
        if idle {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    tracing::info!("stopping on request");
    ExitCode::from(exit::OK)
}

/// The controller's clock: every period, one tick of the emulated controller, unless mock-ur
/// itself is behind (see `copycell_mock_ur::pace`). Then the controller waits, and time this
/// loop lost is skipped rather than replayed: either way the watchdog never counts mock-ur's
/// own stall as the client's silence. `watchdog` (real time) sets how loudly a stall is told.
fn control_loop(shared: &Shared, stop: &AtomicBool, scale: f64, watchdog: Duration) {
    let mut schedule = Schedule::new(Instant::now(), PERIOD);
    // While the controller waits for a session of mock-ur's: the furthest it has fallen behind.
    let mut waiting: Option<Lag> = None;
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if let Some(late) = schedule.wake(now) {
            told(Lag::Clock(late), watchdog);
        }
        match (shared.paces.lag(now), waiting) {
            (Some(lag), None) => waiting = Some(lag),
            (Some(lag), Some(worst)) if lag.duration() > worst.duration() => waiting = Some(lag),
            (Some(_), Some(_)) | (None, None) => {}
            (None, Some(worst)) => {
                told(worst, watchdog);
                waiting = None;
            }
        }
        if waiting.is_none()
            && let Ok(mut e) = shared.emulator.lock()
        {
            e.tick(PERIOD.as_secs_f64() * scale);
            let unsaved = e.workcell.as_mut().and_then(|w| w.take_unsaved());
            drop(e);
            // Written outside the lock: the RTDE threads go on meanwhile.
            if let Some((path, world)) = unsaved
                && let Err(e) = world.save(&path)
            {
                tracing::error!("{}: cannot write the world: {e}", path.display());
            }
        }
        let next = schedule.advance();
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
}

/// A stall of mock-ur's own, over. One as long as the watchdog's timeout (which it would have
/// tripped on) is logged at info, shorter ones at debug.
fn told(lag: Lag, watchdog: Duration) {
    let ms = lag.duration().as_secs_f64() * 1e3;
    if lag.duration() >= watchdog {
        tracing::info!(
            "mock-ur itself was held up: {} {ms:.0} ms behind (the machine stalled it); the controller's clock \
             stood still meanwhile, so the watchdog does not count it against the client",
            lag.what()
        );
    } else {
        tracing::debug!("mock-ur itself was held up: {} {ms:.1} ms behind", lag.what());
    }
}

/// The longest program accepted on the script port (bytes).
const MAX_PROGRAM: usize = 1 << 20;

/// A program sent to the script port, run as the controller runs what it is sent.
fn receive_program(mut stream: TcpStream, peer: SocketAddr, emulator: &Mutex<Emulator>) {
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
    if let Ok(mut e) = emulator.lock() {
        match e.upload(&text) {
            Ok(()) => tracing::info!("program copycell_control from {peer} started"),
            Err(why) => tracing::warn!("a program from {peer} not run: {why}"),
        }
    }
}

/// One text connection: each line answered by `answer`, until the client leaves or
/// `answer` says to close.
fn serve_lines(
    mut stream: TcpStream,
    peer: SocketAddr,
    what: &str,
    greeting: &str,
    mut answer: impl FnMut(&copycell_mock_ur::lines::Line) -> Option<(String, bool)>,
) {
    tracing::info!("{what} client {peer} connected");
    if stream.write_all(greeting.as_bytes()).is_err() {
        return;
    }
    let mut lines = LineBuffer::new(MAX_LINE);
    let mut buf = [0u8; 1024];
    loop {
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => lines.push(&buf[..n]),
        }
        while let Some(line) = lines.next_line() {
            let Some((text, close)) = answer(&line) else { return };
            if stream.write_all(text.as_bytes()).is_err() || close {
                return;
            }
        }
    }
    tracing::info!("{what} client {peer} gone");
}

fn serve_dashboard(stream: TcpStream, peer: SocketAddr, emulator: &Mutex<Emulator>) {
    serve_lines(stream, peer, "dashboard", GREETING, |line| {
        let reply = respond(&mut *emulator.lock().ok()?, line);
        Some((reply.line, reply.close))
    });
}

fn serve_gripper(stream: TcpStream, peer: SocketAddr, emulator: &Mutex<Emulator>) {
    serve_lines(stream, peer, "gripper", "", |line| Some((emulator.lock().ok()?.gripper.answer_to(line), false)));
}

/// One RTDE client until it leaves, breaks the protocol or every connection is dropped (an
/// injected fault); its inputs are freed after. This thread reads and answers requests; a
/// second one streams the data packages on its own clock (a socket read timeout is a whole
/// kernel tick, too coarse for 500 Hz).
fn serve_rtde(stream: TcpStream, peer: SocketAddr, shared: &Shared, max_frequency: f64) {
    tracing::info!("RTDE client {peer} connected");
    let emulator = &shared.emulator;
    let Ok((version, epoch)) = emulator.lock().map(|e| (e.version(), e.rtde_epoch())) else { return };
    let (Ok(writer), Ok(socket)) = (stream.try_clone(), stream.try_clone()) else { return };
    // The control loop sees whether this client's input waits unread.
    let registration = shared.paces.register(Box::new(move || unread(&socket)));
    let pace = &*registration.pace;
    let session = Mutex::new(Session::new(max_frequency).with_version(version));
    let writer = Mutex::new(writer);
    let done = AtomicBool::new(false);
    let why = std::thread::scope(|scope| {
        let streamer = scope.spawn(|| stream_samples(&session, &writer, emulator, pace, &done, epoch));
        let why = answer_requests(stream, &session, &writer, emulator, pace);
        done.store(true, Ordering::SeqCst);
        // Either side ending ends the other: the streamer stops writing, the reader's read fails.
        if let Ok(w) = writer.lock() {
            let _ = w.shutdown(std::net::Shutdown::Both);
        }
        let streamed = streamer.join().ok().flatten();
        streamed.unwrap_or(why)
    });
    tracing::info!("RTDE client {peer} gone: {why}");
    drop(registration);
    let names = session.lock().map(|s| s.input_names()).unwrap_or_default();
    if let Ok(mut e) = emulator.lock() {
        e.controller.release_inputs(&names);
    }
}

/// Whether bytes the client sent wait in `socket`, not read yet.
fn unread(socket: &TcpStream) -> bool {
    let mut n: libc::c_int = 0;
    // SAFETY: FIONREAD stores one int through the pointer, which is valid for the call; the
    // descriptor stays open while `socket` lives.
    let r = unsafe { libc::ioctl(socket.as_raw_fd(), libc::FIONREAD, &mut n) };
    r == 0 && n > 0
}

/// Reads requests and writes their answers until the connection ends; why it ended.
fn answer_requests(
    mut stream: TcpStream,
    session: &Mutex<Session>,
    writer: &Mutex<TcpStream>,
    emulator: &Mutex<Emulator>,
    pace: &SessionPace,
) -> String {
    let mut framer = Framer::default();
    let mut buf = [0u8; 4096];
    loop {
        let read = stream.read(&mut buf);
        pace.read();
        match read {
            Ok(0) => return "the connection was closed".to_string(),
            Ok(n) => framer.push(&buf[..n]),
            Err(e) => return e.to_string(),
        }
        loop {
            let package = match framer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => return e.to_string(),
            };
            let request = match ToController::from_package(&package) {
                Ok(r) => r,
                Err(e) => return e.to_string(),
            };
            let answer = match (session.lock(), emulator.lock()) {
                (Ok(mut s), Ok(mut e)) => s.handle(request, &mut e.controller),
                _ => return "the controller state is poisoned".to_string(),
            };
            let bytes = match answer.map(|a| a.map(|a| a.to_package().and_then(|p| p.encode()))) {
                Ok(Some(Ok(bytes))) => bytes,
                Ok(None) => continue,
                Ok(Some(Err(e))) => return e.to_string(),
                Err(e) => return e.to_string(),
            };
            let written = writer.lock().map(|mut w| w.write_all(&bytes));
            match written {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return e.to_string(),
                Err(_) => return "the connection is poisoned".to_string(),
            }
        }
    }
}

/// Writes a data package every output period while the session streams, held back while
/// the controller is slow; ends the connection when every connection is to drop. Why it
/// ended the connection, if it did.
fn stream_samples(
    session: &Mutex<Session>,
    writer: &Mutex<TcpStream>,
    emulator: &Mutex<Emulator>,
    pace: &SessionPace,
    done: &AtomicBool,
    epoch: u64,
) -> Option<String> {
    /// How often an idle connection looks for a drop or a start.
    const POLL: Duration = Duration::from_millis(2);
    let mut next: Option<Instant> = None;
    let end = |why: String| {
        if let Ok(w) = writer.lock() {
            let _ = w.shutdown(std::net::Shutdown::Both);
        }
        Some(why)
    };
    while !done.load(Ordering::SeqCst) {
        let Ok(period) = session.lock().map(|s| s.period()) else { return end("poisoned".into()) };
        let now = Instant::now();
        let due = match (period, next) {
            (None, _) => {
                next = None;
                false
            }
            (Some(_), None) => true,
            (Some(_), Some(at)) => now >= at,
        };
        let (sample, hold_back, dropped) = match (session.lock(), emulator.lock()) {
            (Ok(s), Ok(e)) => {
                let sample = if due { s.sample(&e.controller) } else { None };
                (sample, e.hold_back(), e.rtde_epoch() != epoch)
            }
            _ => return end("the controller state is poisoned".into()),
        };
        if dropped {
            return end("dropped (an injected fault)".into());
        }
        if let (Some(sample), Some(period)) = (sample, period) {
            if let Some(delay) = hold_back {
                // A slow controller: the package goes out late, and the stream thins out.
                std::thread::sleep(delay);
            }
            let bytes = sample.to_package().and_then(|p| p.encode());
            match (bytes, writer.lock()) {
                (Ok(bytes), Ok(mut w)) => {
                    if let Err(e) = w.write_all(&bytes) {
                        return end(e.to_string());
                    }
                }
                (Err(e), _) => return end(e.to_string()),
                (_, Err(_)) => return end("the connection is poisoned".into()),
            }
            // On the period's cadence; after a late package, a period from now.
            let at = next.unwrap_or(now) + period;
            let late = hold_back.is_some() || at < Instant::now();
            next = Some(if late { Instant::now() + period } else { at });
        }
        let wait = next.map_or(POLL, |at| at.saturating_duration_since(Instant::now()).min(POLL));
        // Only this sleep tells whether mock-ur is behind: overslept, the thread was held up.
        pace.sleeping_until(Some(Instant::now() + wait));
        std::thread::sleep(wait);
        pace.sleeping_until(None);
    }
    None
}

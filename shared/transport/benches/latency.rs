//! One-way latency of a scene and a plan between two real processes: iceoryx2 shared memory
//! (event wake-up and busy-poll) against serde_json over a Unix stream socket (blocking
//! read and busy-poll).
//!
//! The bench re-executes itself as the sender (`COPYCELL_LATENCY_ROLE=sender`); the parent
//! is the receiver. Latency is end to end, from domain value to domain value:
//!
//! - the sender takes `t0 = CLOCK_MONOTONIC` just before converting (iceoryx2: before
//!   `publish`, so loan + zeroing + `fill` + send + notify are inside; JSON: before
//!   `to_json` + serialisation + write), and keeps `t0` in its own process;
//! - the receiver takes `t1 = CLOCK_MONOTONIC` right after the message is converted back to
//!   the domain value (`to_domain`, or `from_slice` + `from_json`);
//! - after the run the sender hands its `t0` list to the parent over its stdout pipe, and the
//!   parent pairs them by sequence number: latency = `t1 − t0`. CLOCK_MONOTONIC is one clock
//!   for all processes of a machine, so no round trip (and no halving) is needed.
//!
//! Pacing: one message in flight. After each message the receiver writes one ack byte to
//! the sender's stdin (after `t1`, outside the measured interval); the sender waits for it,
//! then sleeps ~100 µs so that the receiver is back asleep (or spinning) before the next
//! `t0`. The "wire" column is the transport alone: from just before sending (after
//! conversion) to just after receiving (before conversion back).
//!
//! `cargo bench` passes `--bench` and gets the full run; without it (e.g. under
//! `cargo test --benches`) a short smoke run is made.

use std::error::Error;
use std::fmt;
use std::io::{BufRead, BufReader, BufWriter, ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use copycell_messages::{
    MAX_DETECTIONS, MAX_LAYOUT, MAX_STEPS, Message, MessageError, PlanMsg, SceneMsg, monotonic_ns,
};
use copycell_model::plan::PlanJson;
use copycell_model::scene::SceneJson;
use copycell_model::{ContentId, Plan, Scene};
use copycell_transport::channels::{self, Channel};
use copycell_transport::testing::IsolatedPrefix;
use copycell_transport::waitset::CallbackProgression;
use copycell_transport::{CellNode, Received, SignalHandling};
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

type Res<T> = Result<T, Box<dyn Error>>;

const ROLE_ENV: &str = "COPYCELL_LATENCY_ROLE";
/// Pause of the sender between an ack and the next message.
const GAP: Duration = Duration::from_micros(100);
/// A run that takes longer than this has gone wrong.
const RUN_TIMEOUT: Duration = Duration::from_secs(30);
/// Bytes before the JSON body of a socket frame: body length (u32 LE), send stamp (u64 LE).
const FRAME_HEADER: usize = 12;

// ---------------------------------------------------------------------------------------
// Payloads

/// A domain value that travels both ways: as a message and as JSON.
trait Payload: Sized + PartialEq + 'static {
    type Msg: Message;
    const NAME: &'static str;
    fn channel() -> &'static Channel<Self::Msg>;
    fn build() -> Self;
    /// Writes the value and its (precomputed) content id into a zeroed message.
    fn fill(&self, id: ContentId, msg: &mut Self::Msg) -> Result<(), MessageError>;
    fn from_msg(msg: &Self::Msg) -> Result<Self, MessageError>;
    /// Appends the value's JSON (`to_json` + serde_json) to `out`.
    fn encode(&self, out: &mut Vec<u8>) -> Res<()>;
    /// Parses JSON and validates it into the domain value (`from_slice` + `from_json`).
    fn decode(bytes: &[u8]) -> Res<Self>;
    /// What a JSON round trip keeps exactly (it renormalises quaternions).
    fn shape(&self) -> Vec<String>;
    fn content_id(&self) -> ContentId;
}

impl Payload for Scene {
    type Msg = SceneMsg;
    const NAME: &'static str = "scene";

    fn channel() -> &'static Channel<SceneMsg> {
        &channels::SCENE
    }

    /// 64 layout primitives and 64 detections (the message's capacity), with a camera.
    fn build() -> Scene {
        copycell_model::samples::scene(MAX_LAYOUT.min(MAX_DETECTIONS), true)
    }

    fn fill(&self, id: ContentId, msg: &mut SceneMsg) -> Result<(), MessageError> {
        msg.fill(self, id)
    }

    fn from_msg(msg: &SceneMsg) -> Result<Scene, MessageError> {
        msg.to_domain()
    }

    fn encode(&self, out: &mut Vec<u8>) -> Res<()> {
        Ok(serde_json::to_writer(out, &self.to_json())?)
    }

    fn decode(bytes: &[u8]) -> Res<Scene> {
        let json: SceneJson = serde_json::from_slice(bytes)?;
        Ok(Scene::from_json(&json)?)
    }

    fn shape(&self) -> Vec<String> {
        let mut s = vec![self.name.clone()];
        s.extend(self.layout.iter().map(|p| format!("{}:{}", p.id, p.type_name)));
        s.extend(self.target.iter().map(|d| format!("{}:{}", d.type_name, d.score)));
        s
    }

    fn content_id(&self) -> ContentId {
        self.id()
    }
}

impl Payload for Plan {
    type Msg = PlanMsg;
    const NAME: &'static str = "plan";

    fn channel() -> &'static Channel<PlanMsg> {
        &channels::PLAN
    }

    /// 64 steps (the message's capacity).
    fn build() -> Plan {
        copycell_model::samples::plan(MAX_STEPS)
    }

    fn fill(&self, id: ContentId, msg: &mut PlanMsg) -> Result<(), MessageError> {
        msg.fill(self, id)
    }

    fn from_msg(msg: &PlanMsg) -> Result<Plan, MessageError> {
        msg.to_domain()
    }

    fn encode(&self, out: &mut Vec<u8>) -> Res<()> {
        Ok(serde_json::to_writer(out, &self.to_json())?)
    }

    fn decode(bytes: &[u8]) -> Res<Plan> {
        let json: PlanJson = serde_json::from_slice(bytes)?;
        Ok(Plan::from_json(&json)?)
    }

    fn shape(&self) -> Vec<String> {
        let mut s = vec![format!("{:?} {} {}", self.status, self.seed, self.rollouts)];
        s.extend(
            self.steps.iter().map(|st| format!("{}:{:?}:{:?}:{:?}", st.object, st.operator, st.supports, st.detection)),
        );
        s
    }

    fn content_id(&self) -> ContentId {
        self.id()
    }
}

// ---------------------------------------------------------------------------------------
// Modes and command line of the sender

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    IoxEvent,
    IoxPoll,
    JsonBlocking,
    JsonPoll,
}

impl Mode {
    const ALL: [Mode; 4] = [Mode::IoxEvent, Mode::IoxPoll, Mode::JsonBlocking, Mode::JsonPoll];

    fn arg(self) -> &'static str {
        match self {
            Mode::IoxEvent => "iox-event",
            Mode::IoxPoll => "iox-poll",
            Mode::JsonBlocking => "json-blocking",
            Mode::JsonPoll => "json-poll",
        }
    }

    fn parse(s: &str) -> Res<Mode> {
        Mode::ALL.into_iter().find(|m| m.arg() == s).ok_or_else(|| format!("unknown mode `{s}`").into())
    }

    fn is_iceoryx2(self) -> bool {
        matches!(self, Mode::IoxEvent | Mode::IoxPoll)
    }

    fn polls(self) -> bool {
        matches!(self, Mode::IoxPoll | Mode::JsonPoll)
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::IoxEvent => "iceoryx2, WaitSet wake-up",
            Mode::IoxPoll => "iceoryx2, busy-poll",
            Mode::JsonBlocking => "socket+JSON, blocking read",
            Mode::JsonPoll => "socket+JSON, busy-poll",
        })
    }
}

fn main() {
    let result =
        if std::env::var_os(ROLE_ENV).is_some_and(|r| r == "sender") { sender_main() } else { receiver_main() };
    if let Err(e) = result {
        eprintln!("latency bench ({}): {e}", if std::env::var_os(ROLE_ENV).is_some() { "sender" } else { "receiver" });
        std::process::exit(1);
    }
}

// ---------------------------------------------------------------------------------------
// Sender (child process)

/// `<payload> <mode> <count> <iceoryx2 prefix | socket path>`; writes its `t0` stamps, one
/// per line, to stdout when done.
fn sender_main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [payload, mode, count, target] = args.as_slice() else {
        return Err(format!("expected <payload> <mode> <count> <target>, got {args:?}").into());
    };
    let mode = Mode::parse(mode)?;
    let count: usize = count.parse()?;
    let stamps = match payload.as_str() {
        "scene" => send::<Scene>(mode, count, target)?,
        "plan" => send::<Plan>(mode, count, target)?,
        other => return Err(format!("unknown payload `{other}`").into()),
    };
    let mut out = BufWriter::new(std::io::stdout().lock());
    for t in stamps {
        writeln!(out, "{t}")?;
    }
    out.flush()?;
    Ok(())
}

fn send<P: Payload>(mode: Mode, count: usize, target: &str) -> Res<Vec<u64>> {
    let value = P::build();
    // The content id is computed once per value, as the cell's publishers do.
    let id = value.content_id();
    let mut acks = std::io::stdin().lock();
    let mut stamps = Vec::with_capacity(count);
    if mode.is_iceoryx2() {
        let mut config = Config::default();
        config.global.prefix = FileName::new(target.as_bytes()).map_err(|e| format!("prefix `{target}`: {e:?}"))?;
        let node = CellNode::new("latency-sender", &config, SignalHandling::Own)?;
        let mut publisher = node.publisher(P::channel())?;
        let deadline = Instant::now() + Duration::from_secs(10);
        while publisher.subscriber_count() == 0 {
            if Instant::now() > deadline {
                return Err("no subscriber appeared".into());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        publisher.maintain()?;
        for _ in 0..count {
            std::thread::sleep(GAP);
            let t0 = monotonic_ns();
            let reached = publisher.publish(|m| value.fill(id, m)).map_err(|e| e.to_string())?;
            stamps.push(t0);
            if reached == 0 {
                return Err("the message reached no subscriber".into());
            }
            wait_ack(&mut acks)?;
        }
    } else {
        let mut stream = UnixStream::connect(target)?;
        let mut frame = Vec::with_capacity(64 * 1024);
        for _ in 0..count {
            std::thread::sleep(GAP);
            let t0 = monotonic_ns();
            frame.clear();
            frame.extend_from_slice(&[0; FRAME_HEADER]);
            value.encode(&mut frame)?;
            let len = u32::try_from(frame.len() - FRAME_HEADER)?;
            frame[..4].copy_from_slice(&len.to_le_bytes());
            frame[4..FRAME_HEADER].copy_from_slice(&monotonic_ns().to_le_bytes());
            stream.write_all(&frame)?;
            stamps.push(t0);
            wait_ack(&mut acks)?;
        }
    }
    Ok(stamps)
}

fn wait_ack(acks: &mut impl Read) -> Res<()> {
    let mut byte = [0u8; 1];
    acks.read_exact(&mut byte).map_err(|e| format!("waiting for the receiver's ack: {e}"))?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Receiver (this process)

/// One message as the receiver saw it.
struct Arrival {
    /// 0-based index of the message in the sender's sequence.
    index: usize,
    /// CLOCK_MONOTONIC after conversion back to the domain value.
    t1: u64,
    /// Transport alone: sent (after conversion) → received (before conversion back).
    wire_ns: u64,
}

/// The sender process; killed (by its own handle) if the run fails half-way.
struct Sender {
    child: Child,
    acks: Option<ChildStdin>,
    stamps: Option<ChildStdout>,
    deadline: Instant,
}

impl Sender {
    fn spawn(payload: &str, mode: Mode, count: usize, target: &str) -> Res<Sender> {
        let mut child = Command::new(std::env::current_exe()?)
            .env(ROLE_ENV, "sender")
            .args([payload, mode.arg(), &count.to_string(), target])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()?;
        let acks = child.stdin.take();
        let stamps = child.stdout.take();
        Ok(Sender { child, acks, stamps, deadline: Instant::now() + RUN_TIMEOUT })
    }

    fn ack(&mut self) -> Res<()> {
        self.acks.as_mut().ok_or("no ack pipe")?.write_all(b"a")?;
        Ok(())
    }

    /// Fails if the sender died or the run is overdue.
    fn check(&mut self) -> Res<()> {
        if let Some(status) = self.child.try_wait()? {
            return Err(format!("the sender exited early ({status})").into());
        }
        if Instant::now() > self.deadline {
            return Err(format!("the run took longer than {RUN_TIMEOUT:?}").into());
        }
        Ok(())
    }

    /// Reads the sender's `t0` stamps and waits for it to exit.
    fn finish(mut self) -> Res<Vec<u64>> {
        drop(self.acks.take());
        let out = self.stamps.take().ok_or("no stamp pipe")?;
        let mut stamps = Vec::new();
        for line in BufReader::new(out).lines() {
            stamps.push(line?.trim().parse::<u64>()?);
        }
        let status = self.child.wait()?;
        if !status.success() {
            return Err(format!("the sender failed ({status})").into());
        }
        Ok(stamps)
    }
}

impl Drop for Sender {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn receive_iceoryx2<P: Payload>(mode: Mode, count: usize, expected: &P) -> Res<(Vec<Arrival>, Vec<u64>)> {
    let iso = IsolatedPrefix::new();
    // Everything of the node is dropped before `iso` removes the prefix's files.
    let result = (|| {
        let node = CellNode::new("latency-receiver", &iso.config, SignalHandling::Own)?;
        let subscriber = node.subscriber(P::channel())?;
        let mut sender = Sender::spawn(P::NAME, mode, count, &iso.prefix)?;
        let mut arrivals = Vec::with_capacity(count);
        if mode == Mode::IoxEvent {
            let waitset = node.waitset()?;
            let guard = waitset.attach_notification(subscriber.listener()).map_err(|e| format!("attach: {e:?}"))?;
            while arrivals.len() < count {
                let before = arrivals.len();
                let mut failure: Option<Box<dyn Error>> = None;
                waitset
                    .wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(&guard) {
                                loop {
                                    match subscriber.receive() {
                                        Ok(Some(m)) => match arrive(m, expected) {
                                            Ok(a) => arrivals.push(a),
                                            Err(e) => failure = Some(e),
                                        },
                                        Ok(None) => break,
                                        Err(e) => failure = Some(e.into()),
                                    }
                                    if failure.is_some() {
                                        break;
                                    }
                                }
                            }
                            CallbackProgression::Continue
                        },
                        Duration::from_millis(100),
                    )
                    .map_err(|e| format!("wait: {e:?}"))?;
                if let Some(e) = failure {
                    return Err(e);
                }
                for _ in before..arrivals.len() {
                    sender.ack()?;
                }
                if arrivals.len() == before {
                    sender.check()?;
                }
            }
        } else {
            let mut idle: u32 = 0;
            while arrivals.len() < count {
                match subscriber.poll()? {
                    Some(m) => {
                        arrivals.push(arrive(m, expected)?);
                        sender.ack()?;
                    }
                    None => {
                        idle = idle.wrapping_add(1);
                        if idle.is_multiple_of(1 << 16) {
                            sender.check()?;
                        }
                        std::hint::spin_loop();
                    }
                }
            }
        }
        let stamps = sender.finish()?;
        Ok((arrivals, stamps))
    })();
    drop(iso);
    result
}

/// Converts a received message back and stamps it; checks it afterwards.
fn arrive<P: Payload>(m: Received<P::Msg>, expected: &P) -> Res<Arrival> {
    let value = P::from_msg(&m)?;
    let t1 = monotonic_ns();
    let sequence = m.header().sequence;
    let wire_ns = m.latency_ns;
    drop(m);
    if value != *expected {
        return Err("the received value differs from the one sent".into());
    }
    let index = usize::try_from(sequence.checked_sub(1).ok_or("sequence 0")?)?;
    Ok(Arrival { index, t1, wire_ns })
}

/// A private folder for the socket, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Res<TempDir> {
        let path = std::env::temp_dir().join(format!("copycell-latency-{}-{}", std::process::id(), monotonic_ns()));
        std::fs::create_dir(&path)?;
        Ok(TempDir(path))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn receive_socket<P: Payload>(mode: Mode, count: usize, expected: &P) -> Res<(Vec<Arrival>, Vec<u64>)> {
    let dir = TempDir::new()?;
    let path = dir.path().join("latency.sock");
    let listener = UnixListener::bind(&path)?;
    listener.set_nonblocking(true)?;
    let target = path.to_str().ok_or("temp path is not UTF-8")?;
    let mut sender = Sender::spawn(P::NAME, mode, count, target)?;
    let mut stream = loop {
        match listener.accept() {
            Ok((stream, _)) => break stream,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                sender.check()?;
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(e.into()),
        }
    };
    stream.set_nonblocking(mode.polls())?;
    let expected_shape = expected.shape();
    let mut header = [0u8; FRAME_HEADER];
    let mut body = Vec::with_capacity(64 * 1024);
    let mut arrivals = Vec::with_capacity(count);
    for index in 0..count {
        read_full(&mut stream, &mut header)?;
        let len = u32::from_le_bytes(header[..4].try_into()?) as usize;
        let sent = u64::from_le_bytes(header[4..].try_into()?);
        body.resize(len, 0);
        read_full(&mut stream, &mut body)?;
        let wire_ns = monotonic_ns().saturating_sub(sent);
        let value = P::decode(&body)?;
        let t1 = monotonic_ns();
        if value.shape() != expected_shape {
            return Err("the received value differs from the one sent".into());
        }
        drop(value);
        arrivals.push(Arrival { index, t1, wire_ns });
        sender.ack()?;
    }
    let stamps = sender.finish()?;
    drop(dir);
    Ok((arrivals, stamps))
}

/// `read_exact` that spins on a non-blocking socket (and just blocks on a blocking one).
fn read_full(stream: &mut UnixStream, out: &mut [u8]) -> Res<()> {
    let mut done = 0;
    while done < out.len() {
        match stream.read(&mut out[done..]) {
            Ok(0) => return Err("the sender closed the socket".into()),
            Ok(n) => done += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Runs and report

struct Row {
    payload: &'static str,
    mode: Mode,
    messages: usize,
    p50_us: f64,
    p99_us: f64,
    wire_p50_us: f64,
}

/// Nearest-rank percentile of sorted nanoseconds, in µs.
fn percentile_us(sorted: &[u64], p: usize) -> f64 {
    let i = (sorted.len() * p / 100).min(sorted.len().saturating_sub(1));
    sorted.get(i).copied().unwrap_or(0) as f64 / 1000.0
}

fn run<P: Payload>(mode: Mode, warmup: usize, measured: usize) -> Res<Row> {
    let expected = P::build();
    let count = warmup + measured;
    let (arrivals, stamps) = if mode.is_iceoryx2() {
        receive_iceoryx2::<P>(mode, count, &expected)?
    } else {
        receive_socket::<P>(mode, count, &expected)?
    };
    if stamps.len() != count || arrivals.len() != count {
        return Err(format!(
            "{} {mode}: {} stamps, {} arrivals, expected {count}",
            P::NAME,
            stamps.len(),
            arrivals.len()
        )
        .into());
    }
    let mut latency = Vec::with_capacity(measured);
    let mut wire = Vec::with_capacity(measured);
    for a in arrivals.iter().filter(|a| a.index >= warmup) {
        let t0 = *stamps.get(a.index).ok_or("arrival without a stamp")?;
        latency.push(a.t1.checked_sub(t0).ok_or("a message arrived before it was sent")?);
        wire.push(a.wire_ns);
    }
    latency.sort_unstable();
    wire.sort_unstable();
    Ok(Row {
        payload: P::NAME,
        mode,
        messages: latency.len(),
        p50_us: percentile_us(&latency, 50),
        p99_us: percentile_us(&latency, 99),
        wire_p50_us: percentile_us(&wire, 50),
    })
}

/// Median of `iterations` timings of `f`, in µs.
fn median_us(iterations: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<u64> = (0..iterations)
        .map(|_| {
            let start = monotonic_ns();
            f();
            monotonic_ns() - start
        })
        .collect();
    t.sort_unstable();
    percentile_us(&t, 50)
}

/// In-process cost of each conversion step (one thread, no transport), to explain the table.
fn breakdown<P: Payload>(iterations: usize) -> Res<String> {
    let value = P::build();
    let mut msg: Box<P::Msg> = bytemuck::zeroed_box();
    let content_id = value.content_id();
    value.fill(content_id, &mut msg)?;
    let mut json = Vec::new();
    value.encode(&mut json)?;
    let id = median_us(iterations, || {
        std::hint::black_box(std::hint::black_box(&value).content_id());
    });
    let zero = median_us(iterations, || {
        *std::hint::black_box(&mut *msg) = bytemuck::Zeroable::zeroed();
    });
    value.fill(content_id, &mut msg)?;
    let fill = median_us(iterations, || {
        let _ = std::hint::black_box(std::hint::black_box(&value).fill(content_id, &mut msg));
    });
    let to_domain = median_us(iterations, || {
        let _ = std::hint::black_box(P::from_msg(std::hint::black_box(&msg)));
    });
    let mut buf = Vec::with_capacity(json.len() * 2);
    let encode = median_us(iterations, || {
        buf.clear();
        let _ = std::hint::black_box(&value).encode(&mut buf);
        std::hint::black_box(&buf);
    });
    let decode = median_us(iterations, || {
        let _ = std::hint::black_box(P::decode(std::hint::black_box(&json)));
    });
    Ok(format!(
        "{:<6} {:>7} {:>6} | {:>9.1} {:>6.1} {:>7.1} {:>9.1} | {:>7.1} {:>7.1}",
        P::NAME,
        std::mem::size_of::<P::Msg>(),
        json.len(),
        id,
        zero,
        fill,
        to_domain,
        encode,
        decode
    ))
}

fn receiver_main() -> Res<()> {
    let full = std::env::args().any(|a| a == "--bench");
    let (warmup, measured, iterations) = if full { (500, 5000, 2000) } else { (20, 200, 50) };
    let started = Instant::now();
    println!(
        "copycell-transport latency: {} (warm-up {warmup}, then {measured} messages per mode, one in flight)",
        if full { "full run" } else { "smoke run (pass --bench, as `cargo bench` does, for the full run)" }
    );
    println!("method: one-way, end to end domain value → domain value, between two processes;");
    println!("        t0 = sender's CLOCK_MONOTONIC before conversion, kept by the sender and paired by sequence");
    println!("        after the run; t1 = receiver's CLOCK_MONOTONIC after conversion back; latency = t1 − t0.");
    println!("        wire = transport only (after conversion → before conversion back).");
    let mut rows = Vec::new();
    for mode in Mode::ALL {
        rows.push(run::<Scene>(mode, warmup, measured)?);
    }
    for mode in Mode::ALL {
        rows.push(run::<Plan>(mode, warmup, measured)?);
    }

    println!();
    println!("{:<7} {:<28} {:>8} {:>9} {:>9} {:>10}", "payload", "mode", "messages", "p50 µs", "p99 µs", "wire p50");
    for r in &rows {
        println!(
            "{:<7} {:<28} {:>8} {:>9.1} {:>9.1} {:>10.1}",
            r.payload,
            r.mode.to_string(),
            r.messages,
            r.p50_us,
            r.p99_us,
            r.wire_p50_us
        );
    }
    println!();
    let p50 = |payload: &str, mode: Mode| {
        rows.iter().find(|r| r.payload == payload && r.mode == mode).map_or(f64::NAN, |r| r.p50_us)
    };
    println!("ratio socket+JSON p50 / iceoryx2 p50 (end to end):");
    for payload in [Scene::NAME, Plan::NAME] {
        let poll = p50(payload, Mode::JsonPoll) / p50(payload, Mode::IoxPoll);
        let event = p50(payload, Mode::JsonBlocking) / p50(payload, Mode::IoxEvent);
        println!("  {payload:<6} busy-poll {poll:>5.1}×   event {event:>5.1}×");
    }
    let plan_poll = p50(Plan::NAME, Mode::JsonPoll) / p50(Plan::NAME, Mode::IoxPoll);
    println!(
        "target: plan, busy-poll, iceoryx2 ≥ 10× faster than socket+JSON at p50: {} ({plan_poll:.1}×)",
        if plan_poll >= 10.0 { "met" } else { "NOT met" }
    );

    println!();
    println!("in-process conversion costs, median µs (explains the end-to-end numbers):");
    println!(
        "{:<6} {:>7} {:>6} | {:>9} {:>6} {:>7} {:>9} | {:>7} {:>7}",
        "", "msg B", "JSON B", "id()", "zero", "fill", "to_domain", "encode", "decode"
    );
    println!("{}", breakdown::<Scene>(iterations)?);
    println!("{}", breakdown::<Plan>(iterations)?);
    println!("(id() is the content hash, computed once per scene or plan by its publisher, not per message)");
    println!();
    println!("total time {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

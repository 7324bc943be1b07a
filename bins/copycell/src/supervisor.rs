//! The supervisor: runs the cell's processes, restarts the ones that crash, and stops
//! them all in order.
//!
//! Children run in their own process groups (a terminal's Ctrl-C reaches only the
//! supervisor, which then stops them in order) and get SIGTERM if the supervisor dies.
//! A commanded stop never triggers a restart. Every child is reaped.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use copycell_model::{ExitInfo, ProcessStatus, ProcessTable};

use crate::log_sink::{LogSink, RotatingLog};
use crate::process_spec::{ProcessSpec, find_binary};
use crate::restart_policy::{Decision, RestartPolicy, RestartTracker};

/// How the children are started and logged.
#[derive(Clone, Debug)]
pub struct LaunchSettings {
    pub config_path: PathBuf,
    pub prefix: String,
    pub log_dir: PathBuf,
    pub log_max_bytes: u64,
    pub log_keep: u32,
    /// Also print each child's lines to the terminal as `[name] line`.
    pub echo: bool,
    /// Extra environment for every child.
    pub env: Vec<(String, String)>,
}

enum State {
    /// No binary: the process belongs to an issue not done yet.
    NotBuilt,
    Running {
        child: Child,
        since: Instant,
    },
    /// Crashed; starts again at `at`.
    Waiting {
        at: Instant,
    },
    /// Crashed too often, or exited with a bad-input code: not restarted.
    GivenUp,
    /// Stopped by the supervisor.
    Stopped,
}

struct Managed {
    spec: ProcessSpec,
    binary: Option<PathBuf>,
    state: State,
    tracker: RestartTracker,
    /// Runs started so far; every run after the first is a restart.
    runs: u32,
    restarts: u32,
    pid: Option<u32>,
    started_unix_ms: u64,
    last_exit: Option<ExitInfo>,
    last_error: String,
    sink: Option<LogSink>,
    /// The threads copying the current run's stdout and stderr into the log.
    pumps: Vec<std::thread::JoinHandle<()>>,
}

/// Something that happened to a child, for the terminal and for `--once`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Event {
    Started { name: &'static str, pid: u32 },
    Exited { name: &'static str, exit: ExitInfo },
    GaveUp { name: &'static str, reason: String, exit_code: Option<i32> },
}

impl Managed {
    /// Lets the log threads copy the last lines of an exited run (its pipes are closed, so
    /// they end at once; one held open by a stray grandchild is left after 200 ms).
    fn finish_pumps(&mut self) {
        let deadline = Instant::now() + Duration::from_millis(200);
        while self.pumps.iter().any(|t| !t.is_finished()) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(2));
        }
        for pump in std::mem::take(&mut self.pumps) {
            if pump.is_finished() {
                let _ = pump.join();
            }
        }
    }

    /// Stops restarting this process, for `reason`.
    fn give_up(&mut self, reason: String, exit_code: Option<i32>) -> Event {
        self.state = State::GivenUp;
        self.last_error = reason.clone();
        Event::GaveUp { name: self.spec.name, reason, exit_code }
    }
}

/// Runs the cell's processes. Use it from one long-lived thread (the main thread): its
/// children get SIGTERM when the thread that spawned them ends (`PR_SET_PDEATHSIG`).
pub struct Supervisor {
    procs: Vec<Managed>,
    policy: RestartPolicy,
    launch: LaunchSettings,
    changed: bool,
}

/// The exit code a process uses for bad input or configuration: restarting cannot help.
const BAD_INPUT_EXIT: i32 = copycell_process::exit::BAD_INPUT as i32;

impl Supervisor {
    pub fn new(specs: Vec<ProcessSpec>, bin_dir: &Path, policy: RestartPolicy, launch: LaunchSettings) -> Supervisor {
        let procs = specs
            .into_iter()
            .map(|spec| {
                let binary = find_binary(bin_dir, &spec);
                let last_error = if binary.is_none() {
                    format!(
                        "not built yet: no `{}` binary in {} (it arrives with {})",
                        spec.binary,
                        bin_dir.display(),
                        spec.arrives_with
                    )
                } else {
                    String::new()
                };
                Managed {
                    state: if binary.is_some() { State::Waiting { at: Instant::now() } } else { State::NotBuilt },
                    spec,
                    binary,
                    tracker: RestartTracker::default(),
                    runs: 0,
                    restarts: 0,
                    pid: None,
                    started_unix_ms: 0,
                    last_exit: None,
                    last_error,
                    sink: None,
                    pumps: Vec::new(),
                }
            })
            .collect();
        Supervisor { procs, policy, launch, changed: true }
    }

    /// The names of processes that are not built, with the reason.
    pub fn not_built(&self) -> Vec<(&'static str, &str)> {
        self.procs
            .iter()
            .filter(|p| matches!(p.state, State::NotBuilt))
            .map(|p| (p.spec.name, p.last_error.as_str()))
            .collect()
    }

    /// Whether `name` has a binary and is meant to run.
    pub fn is_built(&self, name: &str) -> bool {
        self.procs.iter().any(|p| p.spec.name == name && p.binary.is_some())
    }

    /// Reaps exited children, decides on restarts, starts what is due. Returns what happened.
    pub fn tick(&mut self, now: Instant) -> Vec<Event> {
        let mut events = Vec::new();
        for i in 0..self.procs.len() {
            let p = &mut self.procs[i];
            if let State::Running { child, since } = &mut p.state {
                match child.try_wait() {
                    Ok(Some(status)) => {
                        let exit = exit_info(status);
                        let ran_for = now.duration_since(*since);
                        events.push(Event::Exited { name: p.spec.name, exit });
                        p.last_exit = Some(exit);
                        p.pid = None;
                        p.finish_pumps();
                        self.changed = true;
                        if exit.code == Some(BAD_INPUT_EXIT) {
                            let reason = "exited with code 2 (bad configuration or input, see its log): not restarted";
                            events.push(p.give_up(reason.into(), exit.code));
                            continue;
                        }
                        match p.tracker.on_crash(&self.policy, now, ran_for) {
                            Decision::RestartAfter(wait) => {
                                p.last_error = format!(
                                    "{exit} after {:.1} s; restarting in {} ms",
                                    ran_for.as_secs_f64(),
                                    wait.as_millis()
                                );
                                p.state = State::Waiting { at: now + wait };
                            }
                            Decision::GiveUp(reason) => {
                                events.push(p.give_up(format!("{exit}: given up, {reason}"), exit.code))
                            }
                        }
                    }
                    Ok(None) => {}
                    Err(e) => tracing::error!("cannot check {}: {e}", p.spec.name),
                }
            }
            if let State::Waiting { at } = p.state
                && now >= at
            {
                match self.spawn(i) {
                    Ok(pid) => {
                        let p = &mut self.procs[i];
                        if p.runs > 0 {
                            p.restarts += 1;
                        }
                        p.runs += 1;
                        events.push(Event::Started { name: p.spec.name, pid });
                    }
                    Err(e) => {
                        let p = &mut self.procs[i];
                        p.last_error = format!("cannot start: {e}");
                        match p.tracker.on_crash(&self.policy, now, Duration::ZERO) {
                            Decision::RestartAfter(wait) => p.state = State::Waiting { at: now + wait },
                            Decision::GiveUp(reason) => {
                                events.push(p.give_up(format!("cannot start: {e}; given up, {reason}"), None))
                            }
                        }
                    }
                }
                self.changed = true;
            }
        }
        events
    }

    fn spawn(&mut self, i: usize) -> std::io::Result<u32> {
        let launch = self.launch.clone();
        let p = &mut self.procs[i];
        let binary = p.binary.clone().ok_or_else(|| std::io::Error::other("not built"))?;
        if p.sink.is_none() {
            let log = RotatingLog::open(
                launch.log_dir.join(format!("{}.log", p.spec.name)),
                launch.log_max_bytes,
                launch.log_keep,
            )?;
            p.sink = Some(LogSink::new(p.spec.name, log, launch.echo));
        }
        let mut cmd = Command::new(&binary);
        cmd.arg("run")
            .arg("--config")
            .arg(&launch.config_path)
            .args(&p.spec.args)
            .env(copycell_config::PREFIX_ENV, &launch.prefix)
            .envs(launch.env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0);
        // The child stops if the supervisor dies, rather than running unsupervised.
        copycell_process::child::stop_with_parent(&mut cmd);
        let mut child = cmd.spawn()?;
        let pid = child.id();
        if let Some(sink) = &p.sink {
            if let Some(out) = child.stdout.take() {
                p.pumps.push(sink.pump(out));
            }
            if let Some(err) = child.stderr.take() {
                p.pumps.push(sink.pump(err));
            }
        }
        p.pid = Some(pid);
        p.started_unix_ms = unix_ms();
        p.state = State::Running { child, since: Instant::now() };
        Ok(pid)
    }

    /// Stops every running child in reverse start order: SIGINT, `stop_grace`, SIGTERM,
    /// `term_grace`, SIGKILL. Nothing is restarted afterwards.
    pub fn stop_all(&mut self, stop_grace: Duration, term_grace: Duration) {
        for p in self.procs.iter_mut().rev() {
            match std::mem::replace(&mut p.state, State::Stopped) {
                State::Running { mut child, .. } => {
                    let exit = stop_child(p.spec.name, &mut child, stop_grace, term_grace);
                    p.last_exit = exit;
                    p.pid = None;
                    p.finish_pumps();
                    self.changed = true;
                }
                State::NotBuilt => p.state = State::NotBuilt,
                State::GivenUp => p.state = State::GivenUp,
                State::Waiting { .. } | State::Stopped => {}
            }
        }
    }

    /// The process table, as published on `cell/supervisor`.
    pub fn table(&self) -> ProcessTable {
        ProcessTable {
            processes: self
                .procs
                .iter()
                .map(|p| ProcessStatus {
                    name: p.spec.name.to_owned(),
                    alive: matches!(p.state, State::Running { .. }),
                    pid: p.pid,
                    started_unix_ms: p.started_unix_ms,
                    restarts: p.restarts,
                    last_exit: p.last_exit,
                    last_error: p.last_error.clone(),
                })
                .collect(),
        }
    }

    /// True once since the last call if the table changed.
    pub fn take_changed(&mut self) -> bool {
        std::mem::take(&mut self.changed)
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        // Never leave a child behind, even on an early return.
        self.stop_all(Duration::from_secs(2), Duration::from_secs(1));
    }
}

fn stop_child(name: &str, child: &mut Child, stop_grace: Duration, term_grace: Duration) -> Option<ExitInfo> {
    let pid = child.id() as libc::pid_t;
    for (signal, grace, label) in [(libc::SIGINT, stop_grace, "SIGINT"), (libc::SIGTERM, term_grace, "SIGTERM")] {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(exit_info(status));
        }
        tracing::debug!("stopping {name} ({pid}) with {label}");
        // SAFETY: kill has no memory effects; pid is our own unreaped child.
        unsafe { libc::kill(pid, signal) };
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            match child.try_wait() {
                Ok(Some(status)) => return Some(exit_info(status)),
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                Err(_) => break,
            }
        }
        tracing::warn!("{name} did not stop within {} ms of {label}", grace.as_millis());
    }
    let _ = child.kill();
    child.wait().ok().map(exit_info)
}

fn exit_info(status: ExitStatus) -> ExitInfo {
    ExitInfo { code: status.code(), signal: status.signal() }
}

fn unix_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_millis() as u64).unwrap_or(0)
}

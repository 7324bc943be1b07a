//! `copycell status`: one snapshot of the cell, as text or as one JSON object (the README
//! documents its fields). `copycell top` shows the same snapshot live.
//!
//! Everything comes from the cell itself: the process table from `cell/supervisor`, and
//! counts, rates, ages and latencies from the channels, read through taps ([`super::observer`]).

use std::fmt::Write;

use serde::Serialize;

/// One snapshot of the cell.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Status {
    /// The cell instance's prefix.
    pub prefix: String,
    /// Whether the cell's supervisor (`copycell up`) is alive.
    pub cell_running: bool,
    /// The supervisor's pid, if it is alive.
    pub supervisor_pid: Option<i32>,
    /// When the snapshot was taken, ms since the Unix epoch.
    pub taken_unix_ms: u64,
    /// Over how long rates and latencies were measured (ms).
    pub window_ms: u64,
    pub processes: Vec<ProcessView>,
    pub channels: Vec<ChannelView>,
    pub build: Option<BuildView>,
    pub robot: Option<RobotView>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProcessView {
    pub name: String,
    pub alive: bool,
    pub pid: Option<u32>,
    /// Since the current run started (s); none while the process is down.
    pub uptime_s: Option<f64>,
    pub restarts: u32,
    /// How it last ended (`exit code 1`, `killed by signal 9`), if it ever did.
    pub last_exit: Option<String>,
    /// The last error the supervisor knows of; empty if none.
    pub last_error: String,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelView {
    pub name: String,
    /// Whether the tool could read the channel; if not, `note` says why.
    pub tapped: bool,
    pub publishers: Option<usize>,
    /// The cell's subscribers: the tool's own tap is not counted.
    pub subscribers: Option<usize>,
    /// Messages sent during the window, per second.
    pub rate_hz: f64,
    /// How long ago the newest message was sent (ms), history included.
    pub last_age_ms: Option<f64>,
    /// One-way delivery latency from the header stamps of the window's messages (µs).
    pub latency_p50_us: Option<f64>,
    pub latency_p99_us: Option<f64>,
    pub note: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BuildView {
    pub scene_id: Option<String>,
    pub scene_name: Option<String>,
    pub plan_id: Option<String>,
    /// The plan's status (`Solved`, `Partial`, `Failed`) and step count.
    pub plan_status: Option<String>,
    pub plan_steps: Option<u32>,
    /// The step being built, 1-based, of `step_count`; from `cell/execution`.
    pub step: Option<u32>,
    pub step_count: Option<u32>,
    pub phase: Option<String>,
    pub outcome: Option<String>,
    pub detail: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobotView {
    pub mode: String,
    pub safety_mode: String,
    pub program_running: bool,
    pub q_rad: [f64; 6],
    pub gripper_width_m: f64,
    pub holding: bool,
}

impl Status {
    /// The snapshot as text, for a terminal.
    pub fn text(&self) -> String {
        let mut out = String::new();
        let _ = match (self.cell_running, self.supervisor_pid) {
            (true, Some(pid)) => writeln!(out, "cell `{}` is running (supervisor pid {pid})", self.prefix),
            _ => writeln!(out, "no cell is running under prefix `{}` (no `copycell up`)", self.prefix),
        };
        let _ = writeln!(out, "\nprocesses:");
        if self.processes.is_empty() {
            let _ = writeln!(out, "  (no process table on cell/supervisor)");
        } else {
            if !self.cell_running {
                let _ = writeln!(out, "  (the last table the supervisor published; it is not running now)");
            }
            for row in process_rows(&self.processes) {
                let _ = writeln!(out, "  {row}");
            }
        }
        let _ = writeln!(out, "\nchannels (over {:.1} s):", self.window_ms as f64 / 1000.0);
        for row in channel_rows(&self.channels) {
            let _ = writeln!(out, "  {row}");
        }
        let _ = writeln!(out, "\nbuild: {}", self.build.as_ref().map_or_else(|| "none seen".into(), build_line));
        let _ = writeln!(out, "robot: {}", self.robot.as_ref().map_or_else(|| "no state seen".into(), robot_line));
        out
    }
}

/// The process table as aligned rows, a header first.
pub fn process_rows(processes: &[ProcessView]) -> Vec<String> {
    let mut rows = vec![format!(
        "{:<12} {:<5} {:>8} {:>10} {:>8}  {}",
        "process", "state", "pid", "uptime", "restarts", "last exit / error"
    )];
    for p in processes {
        let state = if p.alive { "alive" } else { "dead" };
        let pid = p.pid.map_or("-".into(), |p| p.to_string());
        let uptime = p.uptime_s.map_or("-".into(), duration);
        let last = [p.last_exit.clone().unwrap_or_default(), p.last_error.clone()]
            .into_iter()
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join("; ");
        rows.push(format!("{:<12} {state:<5} {pid:>8} {uptime:>10} {:>8}  {last}", p.name, p.restarts));
    }
    rows
}

/// The channel table as aligned rows, a header first.
pub fn channel_rows(channels: &[ChannelView]) -> Vec<String> {
    let mut rows = vec![format!(
        "{:<20} {:>3} {:>3} {:>8} {:>10} {:>18}",
        "channel", "pub", "sub", "rate Hz", "last msg", "latency p50/p99"
    )];
    for c in channels {
        let count = |n: Option<usize>| n.map_or("-".into(), |n| n.to_string());
        let age = c.last_age_ms.map_or("-".into(), |ms| format!("{} ago", duration(ms / 1000.0)));
        let latency = match (c.latency_p50_us, c.latency_p99_us) {
            (Some(a), Some(b)) => format!("{}/{}", micros(a), micros(b)),
            _ => "-".into(),
        };
        let mut row = format!(
            "{:<20} {:>3} {:>3} {:>8.1} {age:>10} {latency:>18}",
            c.name,
            count(c.publishers),
            count(c.subscribers),
            c.rate_hz
        );
        if let Some(note) = &c.note {
            let _ = write!(row, "  ({note})");
        }
        rows.push(row);
    }
    rows
}

pub fn build_line(b: &BuildView) -> String {
    let mut line = String::new();
    match (&b.scene_name, &b.scene_id) {
        (Some(name), Some(id)) => {
            let _ = write!(line, "scene `{name}` ({id})");
        }
        (None, Some(id)) => {
            let _ = write!(line, "scene {id}");
        }
        _ => line.push_str("no scene"),
    }
    if let Some(plan) = &b.plan_id {
        let _ = write!(line, ", plan {plan}");
        if let (Some(status), Some(n)) = (&b.plan_status, b.plan_steps) {
            let _ = write!(line, " ({status}, {n} steps)");
        }
    }
    if let (Some(k), Some(n), Some(phase)) = (b.step, b.step_count, &b.phase) {
        let _ = write!(line, "; step {k} of {n}: {phase}");
        if let Some(o) = &b.outcome {
            let _ = write!(line, ", {o}");
        }
    }
    if let Some(d) = b.detail.as_ref().filter(|d| !d.is_empty()) {
        let _ = write!(line, " ({d})");
    }
    line
}

pub fn robot_line(r: &RobotView) -> String {
    let q: Vec<String> = r.q_rad.iter().map(|q| format!("{:.1}", q.to_degrees())).collect();
    format!(
        "mode {}, safety {}, program {}; q = [{}]°; gripper {:.1} mm{}",
        r.mode,
        r.safety_mode,
        if r.program_running { "running" } else { "stopped" },
        q.join(", "),
        r.gripper_width_m * 1000.0,
        if r.holding { ", holding" } else { "" }
    )
}

/// `8 ms`, `1.2 s`, `3m 04s`, `2h 05m`.
fn duration(s: f64) -> String {
    if s < 1.0 {
        format!("{:.0} ms", s * 1000.0)
    } else if s < 60.0 {
        format!("{s:.1} s")
    } else if s < 3600.0 {
        format!("{}m {:02}s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{}h {:02}m", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64)
    }
}

/// `85 µs`, `7.0 ms`.
fn micros(us: f64) -> String {
    if us < 1000.0 { format!("{us:.0} µs") } else { format!("{:.1} ms", us / 1000.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(name: &str, rate: f64) -> ChannelView {
        ChannelView {
            name: name.into(),
            tapped: true,
            publishers: Some(1),
            subscribers: Some(2),
            rate_hz: rate,
            last_age_ms: Some(8.0),
            latency_p50_us: Some(85.0),
            latency_p99_us: Some(2400.0),
            note: None,
        }
    }

    #[test]
    fn the_text_says_whether_a_cell_runs_and_lines_up_its_tables() {
        let mut s = Status { prefix: "p_".into(), window_ms: 1000, ..Status::default() };
        assert!(s.text().starts_with("no cell is running under prefix `p_`"));
        s.cell_running = true;
        s.supervisor_pid = Some(42);
        s.processes.push(ProcessView {
            name: "planner".into(),
            alive: false,
            pid: Some(7),
            uptime_s: None,
            restarts: 2,
            last_exit: Some("killed by signal 9".into()),
            last_error: String::new(),
        });
        s.channels = vec![channel("cell/robot/state", 125.0), channel("cell/scene", 0.0)];
        let text = s.text();
        assert!(text.starts_with("cell `p_` is running (supervisor pid 42)"), "{text}");
        assert!(text.contains("planner      dead         7          -        2  killed by signal 9"), "{text}");
        assert!(text.contains("85 µs/2.4 ms"), "{text}");
        let rows = channel_rows(&s.channels);
        assert!(rows.iter().all(|r| r.chars().count() == rows[0].chars().count()), "{rows:#?}");
    }

    #[test]
    fn durations_read_naturally() {
        assert_eq!(duration(0.0081), "8 ms");
        assert_eq!(duration(1.25), "1.2 s");
        assert_eq!(duration(184.0), "3m 04s");
        assert_eq!(duration(7500.0), "2h 05m");
    }
}

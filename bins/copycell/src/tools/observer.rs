//! Watches the cell for `status` and `top`: taps every channel, keeps the newest process
//! table, scene, plan, build progress and robot state, and the recent arrivals of each channel
//! for its rate and latency. It only reads; see [`copycell_transport::tap`] for why it never
//! takes what the cell needs.

use std::collections::VecDeque;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use copycell_messages::monotonic_ns;
use copycell_model::{Execution, Outcome, ProcessTable, RobotState};
use copycell_transport::channels::NAMES;
use copycell_transport::{CellNode, IceoryxConfig, SignalHandling, TapError, TransportError, cleanup};

use super::channels::{AnyMessage, AnyTap, Arrival};
use super::status::{BuildView, ChannelView, ProcessView, RobotView, Status};

/// The supervisor's node name (`copycell up`).
pub const SUPERVISOR_NODE: &str = "copycell";

/// How a channel has been doing lately.
struct Watch {
    name: &'static str,
    tap: Result<AnyTap, TapError>,
    /// Live arrivals (not history): when, and their delivery latency (ns).
    recent: VecDeque<(u64, u64)>,
    /// The header stamp of the newest message seen, history included.
    last_stamp_ns: Option<u64>,
}

/// The newest of what the channels carry.
#[derive(Default)]
struct Latest {
    table: Option<ProcessTable>,
    scene: Option<(String, String)>,
    plan: Option<PlanSeen>,
    execution: Option<Execution>,
    state: Option<RobotState>,
}

struct PlanSeen {
    id: String,
    status: String,
    steps: u32,
}

pub struct Observer {
    node: CellNode,
    ice: IceoryxConfig,
    prefix: String,
    watches: Vec<Watch>,
    latest: Latest,
    opened_ns: u64,
}

impl Observer {
    /// Opens a node called `name` and taps every channel it can.
    pub fn open(ice: &IceoryxConfig, prefix: &str, name: &str) -> Result<Observer, TransportError> {
        let node = CellNode::new(name, ice, SignalHandling::Own)?;
        let watches = NAMES
            .iter()
            .map(|name| Watch {
                name,
                tap: AnyTap::open(&node, name).unwrap_or(Err(TapError::Absent { channel: name })),
                recent: VecDeque::new(),
                last_stamp_ns: None,
            })
            .collect();
        Ok(Observer {
            node,
            ice: ice.clone(),
            prefix: prefix.into(),
            watches,
            latest: Latest::default(),
            opened_ns: monotonic_ns(),
        })
    }

    /// Taps again the channels that could not be tapped (a cell that started since).
    pub fn retry(&mut self) {
        for w in self.watches.iter_mut().filter(|w| w.tap.is_err()) {
            w.tap = AnyTap::open(&self.node, w.name).unwrap_or(Err(TapError::Absent { channel: w.name }));
        }
    }

    /// Reads everything pending; forgets arrivals older than `keep`.
    pub fn poll(&mut self, keep: Duration) {
        let now = monotonic_ns();
        let horizon = now.saturating_sub(keep.as_nanos() as u64);
        let latest = &mut self.latest;
        for w in &mut self.watches {
            let Ok(tap) = &mut w.tap else { continue };
            let (recent, last) = (&mut w.recent, &mut w.last_stamp_ns);
            let result = tap.drain(&mut |a: Arrival<'_>| {
                let stamp = a.message.header().stamp_ns;
                *last = Some(last.map_or(stamp, |l: u64| l.max(stamp)));
                if let Some(latency) = a.latency_ns {
                    recent.push_back((a.received_ns, latency));
                }
                latest.take(a.message);
            });
            if let Err(e) = result {
                tracing::warn!("{e}");
            }
            while w.recent.front().is_some_and(|(t, _)| *t < horizon) {
                w.recent.pop_front();
            }
        }
    }

    /// The snapshot, with rates and latencies over the last `window`.
    pub fn snapshot(&self, window: Duration) -> Status {
        let now = monotonic_ns();
        let unix_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
        let supervisor = cleanup::alive_nodes(&self.ice).into_iter().find(|(n, _)| n == SUPERVISOR_NODE);
        // Rates over the window, or over the time the taps have been open if that is shorter.
        let span_ns = (window.as_nanos() as u64).min(now.saturating_sub(self.opened_ns)).max(1);
        let since = now - span_ns;
        Status {
            prefix: self.prefix.clone(),
            cell_running: supervisor.is_some(),
            supervisor_pid: supervisor.map(|(_, pid)| pid),
            taken_unix_ms: unix_ms,
            window_ms: span_ns / 1_000_000,
            processes: self.latest.table.as_ref().map_or_else(Vec::new, |t| processes(t, unix_ms)),
            channels: self.watches.iter().map(|w| channel(w, now, since, span_ns)).collect(),
            build: self.latest.build(),
            robot: self.latest.state.as_ref().map(|s| RobotView {
                mode: format!("{:?}", s.robot_mode),
                safety_mode: format!("{:?}", s.safety_mode),
                program_running: s.program_running,
                q_rad: s.q.into(),
                gripper_width_m: s.gripper.width_m,
                holding: s.gripper.holding,
            }),
        }
    }
}

impl Latest {
    fn take(&mut self, message: AnyMessage<'_>) {
        match message {
            AnyMessage::Supervisor(m) => self.table = m.to_domain().ok().or(self.table.take()),
            AnyMessage::Scene(m) => self.scene = Some((m.scene_id().to_string(), m.name.lossy())),
            AnyMessage::Plan(m) => {
                let status = m.to_domain().map(|p| format!("{:?}", p.status)).unwrap_or_else(|_| "unreadable".into());
                self.plan = Some(PlanSeen { id: m.plan_id().to_string(), status, steps: m.step_count });
            }
            AnyMessage::Execution(m) => self.execution = m.to_domain().ok().or(self.execution.take()),
            AnyMessage::State(m) => self.state = m.to_domain().ok().or(self.state.take()),
            AnyMessage::Command(_) => {}
        }
    }

    fn build(&self) -> Option<BuildView> {
        if self.scene.is_none() && self.plan.is_none() && self.execution.is_none() {
            return None;
        }
        let e = self.execution.as_ref();
        Some(BuildView {
            scene_id: self.scene.as_ref().map(|s| s.0.clone()),
            scene_name: self.scene.as_ref().map(|s| s.1.clone()),
            plan_id: self.plan.as_ref().map(|p| p.id.clone()),
            plan_status: self.plan.as_ref().map(|p| p.status.clone()),
            plan_steps: self.plan.as_ref().map(|p| p.steps),
            step: e.map(|e| e.step_index.saturating_add(1)),
            step_count: e.map(|e| e.step_count),
            phase: e.map(|e| e.phase.name().into()),
            outcome: e.map(|e| outcome_name(e.outcome).into()),
            detail: e.map(|e| e.detail.clone()),
        })
    }
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Started => "started",
        Outcome::Completed => "completed",
        Outcome::Failed => "failed",
        Outcome::Paused => "paused",
        Outcome::Cancelled => "cancelled",
        Outcome::BuildDone => "build done",
        Outcome::Rejected => "rejected",
    }
}

fn processes(table: &ProcessTable, unix_ms: u64) -> Vec<ProcessView> {
    table
        .processes
        .iter()
        .map(|p| ProcessView {
            name: p.name.clone(),
            alive: p.alive,
            pid: p.pid,
            uptime_s: p.alive.then(|| unix_ms.saturating_sub(p.started_unix_ms) as f64 / 1000.0),
            restarts: p.restarts,
            last_exit: p.last_exit.map(|e| e.to_string()),
            last_error: p.last_error.clone(),
        })
        .collect()
}

fn channel(w: &Watch, now: u64, since: u64, span_ns: u64) -> ChannelView {
    let mut latencies: Vec<u64> = w.recent.iter().filter(|(t, _)| *t >= since).map(|(_, l)| *l).collect();
    latencies.sort_unstable();
    let quantile = |q: f64| {
        (!latencies.is_empty()).then(|| latencies[((latencies.len() - 1) as f64 * q).round() as usize] as f64 / 1e3)
    };
    let (publishers, subscribers, note) = match &w.tap {
        // The tap is one of the subscribers; the cell's are the others.
        Ok(t) => (Some(t.publishers()), Some(t.subscribers().saturating_sub(1)), None),
        Err(e) => (None, None, Some(short(e))),
    };
    ChannelView {
        name: w.name.into(),
        tapped: w.tap.is_ok(),
        publishers,
        subscribers,
        rate_hz: latencies.len() as f64 / (span_ns as f64 / 1e9),
        last_age_ms: w.last_stamp_ns.map(|s| now.saturating_sub(s) as f64 / 1e6),
        latency_p50_us: quantile(0.5),
        latency_p99_us: quantile(0.99),
        note,
    }
}

/// A tap's refusal, said briefly for a table.
fn short(e: &TapError) -> String {
    match e {
        TapError::Absent { .. } => "not open".into(),
        TapError::NoRoom { slot, .. } => format!("no {slot} slot to spare"),
        TapError::Failed { reason, .. } => reason.clone(),
    }
}

//! The executive: runs one build at a time, one robot command at a time, and sees each
//! through. It is a state machine fed with events (a plan, a robot state, an operator
//! command, a clock tick) that answers with the commands to send and the progress to
//! publish; `main.rs` only wires it to the channels, and tests drive it directly.
//!
//! - A plan is planned whole ([`crate::build::plan_rest`]) before the first command; a plan
//!   that cannot be built is rejected with the step and the reason, and the arm never moves.
//! - A command is done when the robot side reports it done and the arm is within
//!   `goal_tolerance_rad` of its goal (a grasp must hold, a release must not). Each
//!   completed phase is journalled ([`crate::journal`]) before the next command goes out.
//! - Whenever execution (re)starts (a new build, a resume, a restarted `motion`), the rest of
//!   the build is planned again from where the arm actually is. A phase the journal misses
//!   but the gripper shows done (a grasp that holds, a release that let go) is journalled,
//!   not repeated.
//! - A protective stop, an emergency stop, the robot program stopping, a command failing or
//!   late, or the robot side going silent pauses the build and says why. Only an operator's
//!   `resume`, with the robot back to normal, goes on; `cancel` abandons the build; `stop`
//!   stops the arm at once.
//! - A plan arriving during a build waits until the build ends (done or cancelled).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use copycell_config::MotionSection;
use copycell_model::execution::{Execution, Outcome, Phase};
use copycell_model::{
    CommandId, CommandKind, CommandState, ContentId, ControlCommand, ControlOutcome, Plan, PlanStatus, RobotCommand,
    RobotMode, RobotState, Scene,
};

use crate::build::{BuildError, BuildMotions, Cell, From, Motion, plan_rest};
use crate::journal::{Ending, Entry, Journal, JournalError};

/// How commands are judged done or late (`[motion]` of `cell.toml`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub goal_tolerance_rad: f64,
    pub timeout_margin: Duration,
    pub gripper_time: Duration,
    pub gripper_force_n: f64,
    pub state_timeout: Duration,
    /// Plan and check every motion, send nothing.
    pub dry_run: bool,
}

impl Settings {
    pub fn from_config(m: &MotionSection, dry_run: bool) -> Settings {
        Settings {
            goal_tolerance_rad: m.goal_tolerance_rad,
            timeout_margin: Duration::from_secs_f64(m.command_timeout_margin_s),
            gripper_time: Duration::from_secs_f64(m.gripper_time_s),
            gripper_force_n: m.gripper_force_n,
            state_timeout: Duration::from_secs_f64(m.state_timeout_s),
            dry_run,
        }
    }
}

/// What the executive wants sent after an event, in order.
#[derive(Debug, Default)]
pub struct Outbox {
    pub commands: Vec<RobotCommand>,
    pub progress: Vec<Execution>,
}

/// The plan and scene of the build in progress, kept in `var/<prefix>/state/` so that a
/// cell started again resumes it.
pub use copycell_config::BuildStore;

/// Why the build is not moving.
#[derive(Clone, Debug, PartialEq)]
pub enum Pause {
    /// `copycell pause`.
    Operator,
    /// `copycell stop`.
    Stopped,
    /// The robot, a command, or the executive's own checks; the text says what.
    Fault(String),
}

#[derive(Clone, Debug, PartialEq)]
enum Mode {
    Running,
    Paused(Pause),
}

/// One motion waiting to be sent: of step `step` (`None`: the way home).
#[derive(Clone, Debug)]
struct Queued {
    step: Option<usize>,
    motion: Motion,
    /// The last motion of its phase: when it is done, the phase is.
    ends_phase: bool,
}

struct InFlight {
    id: CommandId,
    queued: Queued,
    deadline: Instant,
}

struct Build {
    plan: Plan,
    plan_id: ContentId,
    scene: Scene,
    /// The motions left, planned from the arm's actual configuration; `None` until planned
    /// (and again after any interruption).
    queue: Option<VecDeque<Queued>>,
    /// Nothing has moved for this build yet (a plan that fails to plan is then rejected).
    fresh: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum ExecutiveError {
    #[error(transparent)]
    Journal(#[from] JournalError),
}

pub struct Executive {
    cell: Cell,
    settings: Settings,
    journal: Journal,
    store: BuildStore,
    build: Option<Build>,
    mode: Mode,
    pause_requested: bool,
    waiting: Option<(Plan, Scene)>,
    /// Plans refused before any motion, not to be tried again.
    rejected: Vec<ContentId>,
    /// Plans the journal says ended, whose ending this run has reported.
    told: Vec<ContentId>,
    robot: Option<(RobotState, Instant)>,
    /// The robot side has reported a robot ready to move since this process started. Until
    /// it has (a controller still booting, a bridge still uploading its program), a robot
    /// that cannot move is waited for, not a fault.
    robot_was_ready: bool,
    in_flight: Option<InFlight>,
    next_id: u64,
}

impl Executive {
    /// An executive reading `journal`, resuming the build in `store` if it is not finished.
    /// Command ids start at `first_id` (the caller makes them unique across restarts).
    pub fn new(cell: Cell, settings: Settings, journal: Journal, store: BuildStore, first_id: u64) -> Executive {
        let mut exec = Executive {
            cell,
            settings,
            journal,
            store,
            build: None,
            mode: Mode::Running,
            pause_requested: false,
            waiting: None,
            rejected: Vec::new(),
            told: Vec::new(),
            robot: None,
            robot_was_ready: false,
            in_flight: None,
            next_id: first_id.max(1),
        };
        let stored = match exec.store.read() {
            Ok(b) => Some(b),
            Err(e) if e.is_missing() => None,
            Err(e) => {
                tracing::error!("{e}; no build to resume");
                None
            }
        };
        if let Some((plan, scene)) = stored {
            let id = plan.id();
            let progress = exec.journal.progress(id);
            if progress.ended.is_none() {
                tracing::info!("resuming the build of plan {id} after {:?}", progress.last);
                exec.build = Some(Build { plan, plan_id: id, scene, queue: None, fresh: progress.last.is_none() });
            }
        }
        exec
    }

    /// The plan being built, if any.
    pub fn building(&self) -> Option<ContentId> {
        self.build.as_ref().map(|b| b.plan_id)
    }

    /// The plan waiting for the current build to end, if any.
    pub fn waiting(&self) -> Option<ContentId> {
        self.waiting.as_ref().map(|(p, _)| p.id())
    }

    pub fn pause(&self) -> Option<&Pause> {
        match &self.mode {
            Mode::Paused(p) => Some(p),
            Mode::Running => None,
        }
    }

    pub fn journal(&self) -> &Journal {
        &self.journal
    }

    /// A plan arrived on `cell/plan`, with the scene it was made for.
    pub fn on_plan(&mut self, plan: Plan, scene: Scene, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        let id = plan.id();
        if plan.status == PlanStatus::Failed || plan.steps.is_empty() {
            tracing::info!("plan {id} has no steps ({:?}): nothing to build", plan.status);
            return Ok(());
        }
        if self.building() == Some(id) || self.waiting() == Some(id) || self.rejected.contains(&id) {
            return Ok(());
        }
        if let Some(ending) = self.journal.progress(id).ended {
            // Said once per run, so that whoever waits for this plan hears how it ended.
            if !self.told.contains(&id) {
                self.told.push(id);
                tracing::info!("plan {id} was built already ({ending:?}); not building it again");
                let (outcome, detail) = match ending {
                    Ending::Done => (Outcome::BuildDone, "built already, as the journal says; not built again"),
                    Ending::Cancelled => (Outcome::Cancelled, "cancelled before, as the journal says; not built again"),
                };
                let last = plan.steps.len().saturating_sub(1);
                self.report(out, &plan, last, Phase::Retreat, outcome, detail.into());
            }
            return Ok(());
        }
        if let Some(b) = &self.build {
            tracing::info!("plan {id} waits until the build of plan {} ends (or is cancelled)", b.plan_id);
            self.waiting = Some((plan, scene));
            return Ok(());
        }
        self.start(plan, scene, now, out)
    }

    fn start(&mut self, plan: Plan, scene: Scene, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        let plan_id = plan.id();
        if !self.settings.dry_run
            && let Err(e) = self.store.save(&plan, &scene)
        {
            // Without the stored build a restarted cell could not resume: do not start.
            self.report(out, &plan, 0, Phase::ApproachPick, Outcome::Rejected, format!("cannot store the build: {e}"));
            self.rejected.push(plan_id);
            return Ok(());
        }
        let fresh = self.journal.progress(plan_id).last.is_none();
        tracing::info!("building plan {plan_id}: {} steps", plan.steps.len());
        self.build = Some(Build { plan, plan_id, scene, queue: None, fresh });
        self.mode = Mode::Running;
        self.pause_requested = false;
        self.advance(now, out)
    }

    /// The newest robot state.
    pub fn on_robot_state(&mut self, state: RobotState, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        let fault = robot_fault(&state);
        // Never reuse an id the robot side has seen (from an earlier run of this process).
        if let Some(id) = state.last_command
            && id.0 >= self.next_id
            && self.in_flight.is_none()
        {
            self.next_id = id.0 + 1;
        }
        self.robot = Some((state, now));
        if let Some(reason) = fault {
            // Whatever the build was doing, it waits for the operator now.
            let faulted = self.robot_was_ready || self.in_flight.is_some();
            if self.build.is_some() && self.mode == Mode::Running && faulted {
                self.fault(reason, out, false);
            }
            return Ok(());
        }
        self.robot_was_ready = true;
        self.check_in_flight(out)?;
        self.advance(now, out)
    }

    /// The robot side restarted (a new sender on `cell/robot/state`): it has forgotten the
    /// command in flight, and its arm was stopped when it went (the watchdog, or a mock's
    /// end). The command is dropped, not failed: the rest of the build is planned again from
    /// where the arm is and what the gripper holds, once the new robot side is ready.
    pub fn on_robot_restarted(&mut self) {
        if let Some(f) = self.in_flight.take() {
            tracing::warn!(
                "the robot side restarted during command {} ({}); planning the rest again from where the arm is",
                f.id.0,
                f.queued.motion.phase().name()
            );
        }
        self.robot_was_ready = false;
        if let Some(b) = &mut self.build {
            b.queue = None;
        }
    }

    /// Clock tick: a late command, or a silent robot side, stops the arm.
    pub fn on_tick(&mut self, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        if let Some(f) = &self.in_flight {
            if now > f.deadline {
                let reason = format!(
                    "command {} ({}) was not done in time; the arm is stopped",
                    f.id.0,
                    f.queued.motion.phase().name()
                );
                self.fault(reason, out, true);
                return Ok(());
            }
            let silent = self
                .robot
                .as_ref()
                .is_none_or(|(_, at)| now.saturating_duration_since(*at) > self.settings.state_timeout);
            if silent {
                let reason = format!(
                    "no robot state for {:?} while a command runs; the arm is stopped",
                    self.settings.state_timeout
                );
                self.fault(reason, out, true);
                return Ok(());
            }
        }
        self.advance(now, out)
    }

    /// An operator command; returns the reply.
    pub fn on_control(
        &mut self,
        command: ControlCommand,
        now: Instant,
        out: &mut Outbox,
    ) -> Result<(ControlOutcome, String), ExecutiveError> {
        use ControlOutcome::{Done, NotHandled, Refused};
        let Some(build) = &self.build else {
            return Ok(match command {
                ControlCommand::Stop => {
                    self.send(CommandKind::Stop, out);
                    (Done, "no build running; the arm is stopped".into())
                }
                ControlCommand::Recover => (NotHandled, "recovery is the robot side's".into()),
                _ => (Refused, "no build is running".into()),
            });
        };
        let plan_id = build.plan_id;
        Ok(match command {
            ControlCommand::Pause => match &self.mode {
                Mode::Paused(_) => (Refused, "the build is paused already".into()),
                Mode::Running if self.in_flight.is_some() => {
                    self.pause_requested = true;
                    (Done, "pausing once the current motion is done".into())
                }
                Mode::Running => {
                    self.paused(Pause::Operator, out);
                    (Done, "paused".into())
                }
            },
            ControlCommand::Resume => match &self.mode {
                Mode::Running => (
                    Refused,
                    if self.pause_requested { "a pause is pending" } else { "the build is not paused" }.into(),
                ),
                Mode::Paused(_) => match self.robot.as_ref().map(|(s, _)| robot_fault(s)) {
                    None => (Refused, "no robot state yet".into()),
                    Some(Some(reason)) => (Refused, format!("the robot is not ready: {reason}")),
                    Some(None) => {
                        self.mode = Mode::Running;
                        self.pause_requested = false;
                        if let Some(b) = &mut self.build {
                            b.queue = None;
                        }
                        self.advance(now, out)?;
                        (Done, format!("resuming plan {plan_id}"))
                    }
                },
            },
            ControlCommand::Cancel => {
                if self.in_flight.take().is_some() {
                    self.send(CommandKind::Stop, out);
                }
                self.journal.append(Entry::Ended { plan: plan_id, ending: Ending::Cancelled })?;
                let (step, phase) = self.position();
                if let Some(b) = self.build.take() {
                    self.report(out, &b.plan, step, phase, Outcome::Cancelled, "cancelled by the operator".into());
                }
                self.mode = Mode::Running;
                self.pause_requested = false;
                self.next_build(now, out)?;
                (Done, format!("cancelled the build of plan {plan_id}"))
            }
            ControlCommand::Stop => {
                self.in_flight = None;
                self.send(CommandKind::Stop, out);
                self.paused(Pause::Stopped, out);
                (Done, "stopped; `copycell resume` goes on".into())
            }
            ControlCommand::Recover => (NotHandled, "recovery is the robot side's".into()),
        })
    }

    /// The step and phase the build is at (for progress messages).
    fn position(&self) -> (usize, Phase) {
        if let Some(f) = &self.in_flight {
            return (f.queued.step.unwrap_or(0), f.queued.motion.phase());
        }
        let Some(b) = &self.build else { return (0, Phase::ApproachPick) };
        match self.journal.progress(b.plan_id).next(b.plan.steps.len() as u32) {
            Some((s, p)) => (s as usize, p),
            None => (b.plan.steps.len().saturating_sub(1), Phase::Retreat),
        }
    }

    fn paused(&mut self, why: Pause, out: &mut Outbox) {
        let detail = match &why {
            Pause::Operator => "paused by the operator".to_string(),
            Pause::Stopped => "stopped by the operator".to_string(),
            Pause::Fault(r) => r.clone(),
        };
        tracing::warn!("build paused: {detail}");
        self.mode = Mode::Paused(why);
        self.pause_requested = false;
        if let Some(b) = &mut self.build {
            b.queue = None;
        }
        let (step, phase) = self.position();
        if let Some(b) = &self.build {
            let plan = b.plan.clone();
            self.report(out, &plan, step, phase, Outcome::Paused, detail);
        }
    }

    /// Something went wrong: the current command is dropped, the arm stopped if `stop`.
    fn fault(&mut self, reason: String, out: &mut Outbox, stop: bool) {
        let (step, phase) = self.position();
        if let Some(f) = self.in_flight.take() {
            if let Some(b) = &self.build {
                let plan = b.plan.clone();
                self.report(out, &plan, step, f.queued.motion.phase(), Outcome::Failed, reason.clone());
            }
        } else if let Some(b) = &self.build {
            let plan = b.plan.clone();
            self.report(out, &plan, step, phase, Outcome::Failed, reason.clone());
        }
        if stop {
            self.send(CommandKind::Stop, out);
        }
        self.paused(Pause::Fault(reason), out);
    }

    fn check_in_flight(&mut self, out: &mut Outbox) -> Result<(), ExecutiveError> {
        let (Some(f), Some((state, _))) = (&self.in_flight, &self.robot) else { return Ok(()) };
        if state.last_command != Some(f.id) {
            return Ok(());
        }
        match state.command_state {
            CommandState::None | CommandState::Executing => Ok(()),
            CommandState::Failed | CommandState::Rejected => {
                let reason = format!(
                    "the robot side reports command {} ({}) {:?}",
                    f.id.0,
                    f.queued.motion.phase().name(),
                    state.command_state
                );
                self.fault(reason, out, false);
                Ok(())
            }
            CommandState::Done => {
                if let Some(reason) = self.short_of_goal(&f.queued.motion, state) {
                    self.fault(reason, out, true);
                    return Ok(());
                }
                let Some(f) = self.in_flight.take() else { return Ok(()) };
                self.completed(f.queued, out)?;
                if self.pause_requested {
                    self.paused(Pause::Operator, out);
                }
                Ok(())
            }
        }
    }

    /// Why a command the robot reports done did not get where it should have, if it did not.
    fn short_of_goal(&self, motion: &Motion, state: &RobotState) -> Option<String> {
        match motion {
            Motion::Path { path, phase, .. } => {
                let goal = path.knots().last().map(|k| k.q)?;
                let off = (state.q - goal).amax();
                (off > self.settings.goal_tolerance_rad).then(|| {
                    format!(
                        "{} ended {off:.4} rad from its goal (tolerance {})",
                        phase.name(),
                        self.settings.goal_tolerance_rad
                    )
                })
            }
            Motion::Gripper { close: true, .. } if !state.gripper.holding => {
                Some("the grasp closed on nothing: the primitive is not where the layout says".into())
            }
            Motion::Gripper { close: false, .. } if state.gripper.holding => {
                Some("the release did not let go of the primitive".into())
            }
            Motion::Gripper { .. } => None,
        }
    }

    fn completed(&mut self, queued: Queued, out: &mut Outbox) -> Result<(), ExecutiveError> {
        let Some(b) = &mut self.build else { return Ok(()) };
        b.fresh = false;
        let (plan_id, plan) = (b.plan_id, b.plan.clone());
        match queued.step {
            Some(step) if queued.ends_phase => {
                let phase = queued.motion.phase();
                self.journal.append(Entry::Phase { plan: plan_id, step: step as u32, phase })?;
                self.report(out, &plan, step, phase, Outcome::Completed, String::new());
            }
            Some(_) => {}
            None => {
                // The way home: the build is done.
                self.journal.append(Entry::Ended { plan: plan_id, ending: Ending::Done })?;
                let last = plan.steps.len().saturating_sub(1);
                self.report(
                    out,
                    &plan,
                    last,
                    Phase::Retreat,
                    Outcome::BuildDone,
                    "every step placed; the arm is home".into(),
                );
                self.build = None;
            }
        }
        Ok(())
    }

    /// Starts the plan that waited, if any.
    fn next_build(&mut self, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        if let Some((plan, scene)) = self.waiting.take() {
            return self.on_plan(plan, scene, now, out);
        }
        Ok(())
    }

    /// Sends the next command if nothing is in flight and the build may go on.
    fn advance(&mut self, now: Instant, out: &mut Outbox) -> Result<(), ExecutiveError> {
        if self.build.is_none() {
            return self.next_build(now, out);
        }
        if self.mode != Mode::Running || self.in_flight.is_some() {
            return Ok(());
        }
        // A dry run needs no robot: without one it plans from the home pose.
        let state = match (&self.robot, self.settings.dry_run) {
            (Some((s, _)), _) => s.clone(),
            (None, true) => idle_at(self.cell.home),
            (None, false) => return Ok(()),
        };
        if robot_fault(&state).is_some() {
            return Ok(());
        }
        // Plan only from an arm at rest, not one still finishing a command of a previous
        // run of this process.
        let moving = state.command_state == CommandState::Executing || state.qd.amax() > AT_REST_RAD_S;
        if moving && self.build.as_ref().is_some_and(|b| b.queue.is_none()) {
            return Ok(());
        }
        // Planning the build's motions takes a while (a second for 20 primitives).
        let planning = Instant::now();
        if self.build.as_ref().is_some_and(|b| b.queue.is_none()) && !self.replan(&state, out)? {
            return Ok(());
        }
        let now = now + planning.elapsed();
        // A command goes out only on a fresh robot state: one older than the state timeout
        // (the plan came long after it, or planning took long) waits for the next state.
        let fresh = self
            .robot
            .as_ref()
            .is_some_and(|(_, at)| now.saturating_duration_since(*at) <= self.settings.state_timeout);
        if !self.settings.dry_run && !fresh {
            return Ok(());
        }
        let Some(b) = &mut self.build else { return Ok(()) };
        let Some(queued) = b.queue.as_mut().and_then(|q| q.pop_front()) else { return Ok(()) };
        if self.settings.dry_run {
            return Ok(());
        }
        let plan = b.plan.clone();
        let kind = match &queued.motion {
            Motion::Path { path, .. } => CommandKind::JointPath(path.clone()),
            Motion::Gripper { width, .. } => {
                CommandKind::Gripper { width_m: *width, force_n: self.settings.gripper_force_n }
            }
        };
        let expected = match &queued.motion {
            Motion::Path { path, .. } => Duration::from_secs_f64(path.duration()),
            Motion::Gripper { .. } => self.settings.gripper_time,
        };
        let phase = queued.motion.phase();
        let step = queued.step.unwrap_or(plan.steps.len().saturating_sub(1));
        let id = self.send(kind, out);
        self.report(out, &plan, step, phase, Outcome::Started, format!("command {}", id.0));
        self.in_flight = Some(InFlight { id, queued, deadline: now + expected + self.settings.timeout_margin });
        Ok(())
    }

    /// Plans the rest of the build from the arm's actual state; false if it cannot go on.
    fn replan(&mut self, state: &RobotState, out: &mut Outbox) -> Result<bool, ExecutiveError> {
        let Some(b) = &self.build else { return Ok(false) };
        let (plan, plan_id, n) = (b.plan.clone(), b.plan_id, b.plan.steps.len() as u32);
        let holding = state.gripper.holding;
        let mut next = self.journal.progress(plan_id).next(n);
        // The journal lags the robot by at most the phase in flight when motion stopped.
        match next {
            Some((k, Phase::Grasp)) if holding => {
                self.journal.append(Entry::Phase { plan: plan_id, step: k, phase: Phase::Grasp })?;
                next = Some((k, Phase::Lift));
            }
            Some((k, Phase::Release)) if !holding => {
                self.journal.append(Entry::Phase { plan: plan_id, step: k, phase: Phase::Release })?;
                next = Some((k, Phase::Retreat));
            }
            Some((k, Phase::Lift | Phase::Transfer | Phase::DescendPlace)) if !holding => {
                let object = plan.steps[k as usize].object;
                self.fault(format!("step {k}: the gripper no longer holds `{object}`"), out, true);
                return Ok(false);
            }
            Some((k, Phase::ApproachPick | Phase::DescendPick)) if holding => {
                self.fault(format!("step {k}: the gripper holds something before its grasp"), out, true);
                return Ok(false);
            }
            _ => {}
        }
        let from = match next {
            Some((step, phase)) => From::Phase { step: step as usize, phase },
            None => From::Home,
        };
        let Some(b) = &self.build else { return Ok(false) };
        let planned = plan_rest(&self.cell, &b.scene, &plan, &state.q, from);
        match planned {
            Ok(motions) => {
                let count: usize = motions.steps.iter().map(|s| s.motions.len()).sum::<usize>() + 1;
                tracing::info!("plan {plan_id}: {count} motions planned, from {from}");
                // The planners' trees and candidate paths are gone: the process shrinks back.
                copycell_process::memory::release_free_memory();
                if let Some(b) = &mut self.build {
                    b.queue = Some(queue_of(motions));
                }
                if self.settings.dry_run {
                    let detail = format!("planned and checked all {count} motions (a dry run: no command sent)");
                    let last = plan.steps.len().saturating_sub(1);
                    self.report(out, &plan, last, Phase::Retreat, Outcome::BuildDone, detail);
                    self.build = None;
                    self.rejected.push(plan_id);
                }
                Ok(true)
            }
            Err(e) => {
                let fresh = self.build.as_ref().is_some_and(|b| b.fresh);
                let (step, phase) = match &e {
                    BuildError::Step { step, .. } => (*step, Phase::ApproachPick),
                    BuildError::Phase { step, phase, .. } => (*step, *phase),
                    BuildError::Home(_) => (plan.steps.len().saturating_sub(1), Phase::Retreat),
                };
                if fresh {
                    tracing::error!("plan {plan_id} rejected before any motion: {e}");
                    self.report(out, &plan, step, phase, Outcome::Rejected, e.to_string());
                    self.rejected.push(plan_id);
                    self.build = None;
                    self.next_build(Instant::now(), out)?;
                } else {
                    self.fault(format!("cannot go on from where the arm is: {e}"), out, false);
                }
                Ok(false)
            }
        }
    }

    fn send(&mut self, kind: CommandKind, out: &mut Outbox) -> CommandId {
        let id = CommandId(self.next_id);
        self.next_id += 1;
        out.commands.push(RobotCommand { id, kind });
        id
    }

    fn report(&self, out: &mut Outbox, plan: &Plan, step: usize, phase: Phase, outcome: Outcome, detail: String) {
        out.progress.push(Execution {
            plan_id: plan.id(),
            step_index: step as u32,
            step_count: plan.steps.len() as u32,
            phase,
            outcome,
            detail,
        });
    }
}

/// The motions in the order they are sent.
fn queue_of(motions: BuildMotions) -> VecDeque<Queued> {
    let mut queue = VecDeque::new();
    for s in motions.steps {
        for (i, motion) in s.motions.iter().enumerate() {
            let ends_phase = s.motions.get(i + 1).is_none_or(|next| next.phase() != motion.phase());
            queue.push_back(Queued { step: Some(s.step), motion: motion.clone(), ends_phase });
        }
    }
    queue.push_back(Queued { step: None, motion: motions.home, ends_phase: true });
    queue
}

/// A robot standing idle at `q`, for a dry run without one.
fn idle_at(q: copycell_model::JointVector) -> RobotState {
    RobotState {
        q,
        qd: Default::default(),
        tcp: copycell_model::Pose::identity(),
        gripper: copycell_model::GripperState { width_m: 0.0, holding: false },
        robot_mode: RobotMode::Running,
        safety_mode: copycell_model::SafetyMode::Normal,
        program_running: true,
        last_command: None,
        command_state: CommandState::None,
    }
}

/// The arm counts as at rest below this joint speed (rad/s).
const AT_REST_RAD_S: f64 = 1e-3;

/// Why the robot cannot move now, if it cannot.
pub fn robot_fault(state: &RobotState) -> Option<String> {
    if !state.safety_mode.allows_motion() {
        return Some(format!("safety mode {:?}", state.safety_mode));
    }
    if state.robot_mode != RobotMode::Running {
        return Some(format!("robot mode {:?}", state.robot_mode));
    }
    if !state.program_running {
        return Some("the robot program is not running".into());
    }
    None
}

//! The executive, driven with recorded plans and synthetic robot states (no shared memory):
//! a build goes phase by phase, one command at a time, journalled; a restart resumes it
//! without repeating a release; faults, late commands and operator commands pause, stop or
//! cancel it; a plan that cannot be built is refused before the arm moves.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use copycell_config::CellConfig;
use copycell_model::execution::{Execution, Outcome, Phase};
use copycell_model::{
    CommandKind, CommandState, ControlCommand, ControlOutcome, Plan, Pose, RobotCommand, SafetyMode, Scene,
};
use copycell_motion::build::Cell;
use copycell_motion::executive::{BuildStore, Executive, Outbox, Pause, Settings};
use copycell_motion::journal::{Ending, Entry, Journal};
use copycell_planner::suite;

fn config() -> CellConfig {
    CellConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cell.toml")).unwrap()
}

/// A temporary state folder, removed on drop.
struct StateDir(PathBuf);

impl StateDir {
    fn new(name: &str) -> StateDir {
        let dir = std::env::temp_dir().join(format!("copycell-exec-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        StateDir(dir)
    }

    fn executive(&self, config: &CellConfig) -> Executive {
        let journal = Journal::open(&self.0.join("journal")).unwrap();
        let settings = Settings::from_config(&config.motion, false);
        Executive::new(Cell::from_config(config).unwrap(), settings, journal, BuildStore::new(&self.0), 1_000)
    }
}

impl Drop for StateDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

use cell_harness::ScriptedRobot as FakeRobot;

/// A fresh executive's surroundings: its own state folder, the arm home, A's plan.
struct Fixture {
    config: CellConfig,
    dir: StateDir,
    cell: Cell,
    plan: Plan,
    scene: Scene,
    robot: FakeRobot,
    now: Instant,
}

impl Fixture {
    fn new(name: &str) -> Fixture {
        let config = config();
        let cell = Cell::from_config(&config).unwrap();
        let (plan, scene) = plan_of(0);
        let robot = FakeRobot::at(cell.home);
        Fixture { dir: StateDir::new(name), config, cell, plan, scene, robot, now: Instant::now() }
    }

    fn executive(&self) -> Executive {
        self.dir.executive(&self.config)
    }

    /// The robot's state, then the plan: what the executive says to that.
    fn start(&self, exec: &mut Executive) -> Outbox {
        let mut out = Outbox::default();
        exec.on_robot_state(self.robot.state.clone(), self.now, &mut out).unwrap();
        exec.on_plan(self.plan.clone(), self.scene.clone(), self.now, &mut out).unwrap();
        out
    }

    /// The robot's state now: what the executive says to that.
    fn report(&self, exec: &mut Executive) -> Outbox {
        let mut out = Outbox::default();
        exec.on_robot_state(self.robot.state.clone(), self.now, &mut out).unwrap();
        out
    }
}

fn plan_of(structure: usize) -> (Plan, Scene) {
    let s = suite::paper_structures().swap_remove(structure);
    let (plan, _) =
        copycell_planner::solve(&s.synth.scene, &copycell_planner::Settings::default(), &mut || false).unwrap();
    (plan, s.synth.scene)
}

/// Everything the executive said while driving `robot` until `stop` says enough.
struct Run {
    commands: Vec<RobotCommand>,
    progress: Vec<Execution>,
}

fn drive(exec: &mut Executive, robot: &mut FakeRobot, first: Outbox, mut stop: impl FnMut(&Execution) -> bool) -> Run {
    let mut run = Run { commands: Vec::new(), progress: Vec::new() };
    let mut out = first;
    let now = Instant::now();
    for _ in 0..10_000 {
        let done = out.progress.iter().any(&mut stop);
        run.progress.append(&mut out.progress);
        assert!(out.commands.len() <= 1, "one command at a time: {:?}", out.commands);
        let command = out.commands.pop();
        if done {
            run.commands.extend(command);
            return run;
        }
        if let Some(c) = &command {
            robot.execute(c);
            run.commands.push(c.clone());
        }
        let mut next = Outbox::default();
        exec.on_robot_state(robot.state.clone(), now, &mut next).unwrap();
        if command.is_none() && next.commands.is_empty() && next.progress.is_empty() {
            return run;
        }
        out = next;
    }
    panic!("the build never ended");
}

fn phases(journal: &Journal, plan: &Plan) -> Vec<(u32, Phase)> {
    journal.phases_of(plan.id())
}

fn all_phases(steps: u32) -> Vec<(u32, Phase)> {
    (0..steps).flat_map(|s| Phase::ALL.map(|p| (s, p))).collect()
}

#[test]
fn a_build_goes_phase_by_phase_one_command_at_a_time_and_is_journalled() {
    let mut f = Fixture::new("whole");
    let mut exec = f.executive();
    assert!(f.report(&mut exec).commands.is_empty(), "nothing to do without a plan");
    let out = f.start(&mut exec);
    let run = drive(&mut exec, &mut f.robot, out, |e| e.outcome == Outcome::BuildDone);
    assert_eq!(run.progress.last().unwrap().outcome, Outcome::BuildDone);
    assert_eq!(phases(exec.journal(), &f.plan), all_phases(f.plan.steps.len() as u32));
    // Every path stays within the limits, and ends home.
    for c in &run.commands {
        if let CommandKind::JointPath(p) = &c.kind {
            assert!(p.knots().iter().all(|k| f.cell.limits.contains(&k.q)));
            for k in p.knots() {
                assert!((0..6).all(|j| k.qd[j].abs() <= f.cell.limits.velocity[j] * (1.0 + 1e-9)));
            }
        }
    }
    assert_eq!(f.robot.state.q, f.cell.home);
    let ids: Vec<u64> = run.commands.iter().map(|c| c.id.0).collect();
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "ids increase");
    // The same plan again is not built twice, and says so once, even from a restarted
    // executive reading the journal.
    let out = f.start(&mut exec);
    assert!(out.commands.is_empty() && exec.building().is_none());
    assert!(out.progress.iter().any(|e| e.outcome == Outcome::BuildDone && e.detail.contains("built already")));
    assert!(f.start(&mut exec).progress.is_empty(), "said once");
    let mut restarted = f.executive();
    let out = f.start(&mut restarted);
    assert!(out.commands.is_empty());
    assert!(out.progress.iter().any(|e| e.outcome == Outcome::BuildDone && e.detail.contains("built already")));
}

#[test]
fn a_restarted_executive_resumes_from_the_journal_without_repeating_a_release() {
    let mut f = Fixture::new("resume");
    {
        let mut exec = f.executive();
        let out = f.start(&mut exec);
        // Run until step 1's release is done, then "kill" motion.
        let run = drive(&mut exec, &mut f.robot, out, |e| {
            e.step_index == 1 && e.phase == Phase::Release && e.outcome == Outcome::Completed
        });
        assert!(run.commands.iter().all(|c| !matches!(c.kind, CommandKind::Stop)));
    }
    // The release of step 1 is journalled; the restarted process goes on with its retreat.
    let mut exec = f.executive();
    assert_eq!(exec.building(), Some(f.plan.id()));
    let out = f.report(&mut exec);
    assert_eq!(out.commands.len(), 1);
    assert!(matches!(out.commands[0].kind, CommandKind::JointPath(_)), "the retreat, not a second release");
    assert_eq!(out.progress.last().unwrap().phase, Phase::Retreat);
    assert_eq!(out.progress.last().unwrap().step_index, 1);
    let run = drive(&mut exec, &mut f.robot, out, |e| e.outcome == Outcome::BuildDone);
    let grips = run.commands.iter().filter(|c| matches!(c.kind, CommandKind::Gripper { .. })).count();
    // An opening, a grasp and a release per step.
    assert_eq!(grips, 3 * (f.plan.steps.len() - 2), "steps 0 and 1 were grasped and released before the restart");
    assert_eq!(phases(exec.journal(), &f.plan), all_phases(f.plan.steps.len() as u32), "each phase journalled once");
}

#[test]
fn a_release_done_but_not_journalled_is_not_repeated() {
    // Killed between the robot's ack of a release and the journal entry: the gripper shows
    // it open, so the restarted executive journals the release and goes on.
    let mut f = Fixture::new("lag");
    {
        let mut exec = f.executive();
        let out = f.start(&mut exec);
        let run = drive(&mut exec, &mut f.robot, out, |e| {
            e.step_index == 0 && e.phase == Phase::Release && e.outcome == Outcome::Started
        });
        // The release command went out; the robot carries it out, motion dies before the ack.
        f.robot.execute(run.commands.last().unwrap());
    }
    let mut exec = f.executive();
    let out = f.report(&mut exec);
    assert!(matches!(out.commands[0].kind, CommandKind::JointPath(_)), "{:?}", out.commands);
    let run = drive(&mut exec, &mut f.robot, out, |e| e.outcome == Outcome::BuildDone);
    assert_eq!(run.progress.last().unwrap().outcome, Outcome::BuildDone);
    assert_eq!(phases(exec.journal(), &f.plan), all_phases(f.plan.steps.len() as u32));
}

#[test]
fn a_protective_stop_pauses_the_build_until_the_robot_is_normal_and_the_operator_resumes() {
    let mut f = Fixture::new("fault");
    let mut exec = f.executive();
    assert_eq!(f.start(&mut exec).commands.len(), 1, "the first approach is sent");
    // Protective stop while it runs.
    f.robot.state.safety_mode = SafetyMode::ProtectiveStop;
    f.robot.state.command_state = CommandState::Failed;
    let mut out = f.report(&mut exec);
    assert!(matches!(exec.pause(), Some(Pause::Fault(r)) if r.contains("ProtectiveStop")), "{:?}", exec.pause());
    assert!(out.progress.iter().any(|e| e.outcome == Outcome::Paused));
    let (outcome, why) = exec.on_control(ControlCommand::Resume, f.now, &mut out).unwrap();
    assert_eq!(outcome, ControlOutcome::Refused, "{why}");
    // Back to normal: still paused until the operator says so.
    f.robot.state.safety_mode = SafetyMode::Normal;
    let mut out = f.report(&mut exec);
    assert!(out.commands.is_empty() && exec.pause().is_some());
    let (outcome, _) = exec.on_control(ControlCommand::Resume, f.now, &mut out).unwrap();
    assert_eq!(outcome, ControlOutcome::Done);
    assert_eq!(out.commands.len(), 1, "the approach, planned again from where the arm is");
    let run = drive(&mut exec, &mut f.robot, out, |e| e.outcome == Outcome::BuildDone);
    assert_eq!(run.progress.last().unwrap().outcome, Outcome::BuildDone);
    assert_eq!(phases(exec.journal(), &f.plan), all_phases(f.plan.steps.len() as u32));
}

#[test]
fn a_robot_not_ready_yet_is_waited_for_and_only_a_ready_one_that_stops_is_a_fault() {
    let mut f = Fixture::new("not-ready");
    let mut exec = f.executive();
    // The bridge has connected but not started its program yet: the build waits.
    f.robot.state.program_running = false;
    assert!(f.start(&mut exec).commands.is_empty());
    assert!(exec.pause().is_none(), "{:?}", exec.pause());
    // The program plays: the first command goes out.
    f.robot.state.program_running = true;
    assert_eq!(f.report(&mut exec).commands.len(), 1);
    // Now the program stopping is a fault.
    f.robot.state.program_running = false;
    f.report(&mut exec);
    assert!(matches!(exec.pause(), Some(Pause::Fault(r)) if r.contains("not running")), "{:?}", exec.pause());
}

#[test]
fn a_restarted_robot_side_forgets_the_command_and_the_rest_is_planned_again() {
    let mut f = Fixture::new("robot-restart");
    let mut exec = f.executive();
    let first = f.start(&mut exec).commands.remove(0);
    // The robot side dies mid-command; a new one reports the arm, idle, its program starting.
    exec.on_robot_restarted();
    f.robot.state.last_command = None;
    f.robot.state.command_state = CommandState::None;
    f.robot.state.program_running = false;
    assert!(f.report(&mut exec).commands.is_empty(), "a new robot side not ready yet is waited for");
    assert!(exec.pause().is_none(), "{:?}", exec.pause());
    f.robot.state.program_running = true;
    let again = f.report(&mut exec).commands;
    assert_eq!(again.len(), 1, "the phase in flight, planned again");
    assert_ne!(again[0].id, first.id, "under a new id");
    let run = drive(&mut exec, &mut f.robot, Outbox { commands: again, ..Outbox::default() }, |e| {
        e.outcome == Outcome::BuildDone
    });
    assert_eq!(run.progress.last().unwrap().outcome, Outcome::BuildDone);
    assert_eq!(phases(exec.journal(), &f.plan), all_phases(f.plan.steps.len() as u32));
}

#[test]
fn a_command_not_done_in_time_or_a_silent_robot_stops_the_arm() {
    let mut f = Fixture::new("late");
    let mut exec = f.executive();
    let t0 = f.now;
    // The fingers open first; then the approach path.
    let opening = f.start(&mut exec).commands.remove(0);
    assert!(matches!(opening.kind, CommandKind::Gripper { .. }));
    f.robot.execute(&opening);
    let first = f.report(&mut exec).commands.remove(0);
    let CommandKind::JointPath(path) = &first.kind else { panic!("then a path") };
    let duration = Duration::from_secs_f64(path.duration());
    // The robot keeps reporting it executing, on time: nothing happens.
    let mut executing = f.robot.state.clone();
    executing.last_command = Some(first.id);
    executing.command_state = CommandState::Executing;
    let mut out = Outbox::default();
    exec.on_robot_state(executing.clone(), t0 + duration, &mut out).unwrap();
    exec.on_tick(t0 + duration, &mut out).unwrap();
    assert!(out.commands.is_empty() && exec.pause().is_none());
    // Past its time and the margin: stop.
    let margin = Duration::from_secs_f64(f.config.motion.command_timeout_margin_s);
    let late = t0 + duration + margin + Duration::from_millis(1);
    exec.on_robot_state(executing.clone(), late, &mut out).unwrap();
    exec.on_tick(late, &mut out).unwrap();
    assert!(matches!(out.commands.last().map(|c| &c.kind), Some(CommandKind::Stop)), "{:?}", out.commands);
    assert!(matches!(exec.pause(), Some(Pause::Fault(r)) if r.contains("not done in time")));

    // A robot side that falls silent while a command runs stops the build too.
    let f = Fixture::new("silent");
    let mut exec = f.executive();
    f.start(&mut exec);
    let mut out = Outbox::default();
    exec.on_tick(f.now + Duration::from_secs(1), &mut out).unwrap();
    assert!(matches!(out.commands.last().map(|c| &c.kind), Some(CommandKind::Stop)));
    assert!(matches!(exec.pause(), Some(Pause::Fault(r)) if r.contains("no robot state")));

    // A plan that comes long after the robot's last state (or whose motions took long to
    // plan) is not sent on that stale state: the first command waits for a fresh one, and
    // the silence counts from it.
    let f = Fixture::new("late-plan");
    let mut exec = f.executive();
    let mut out = Outbox::default();
    exec.on_robot_state(f.robot.state.clone(), f.now, &mut out).unwrap();
    let later = f.now + Duration::from_secs(2);
    exec.on_plan(f.plan.clone(), f.scene.clone(), later, &mut out).unwrap();
    assert!(out.commands.is_empty(), "nothing sent on a 2 s old state: {:?}", out.commands);
    exec.on_tick(later, &mut out).unwrap();
    assert!(out.commands.is_empty() && exec.pause().is_none());
    exec.on_robot_state(f.robot.state.clone(), later, &mut out).unwrap();
    assert_eq!(out.commands.len(), 1, "the first command goes on the fresh state");
    exec.on_tick(later + Duration::from_millis(300), &mut out).unwrap();
    assert!(exec.pause().is_none(), "{:?}", exec.pause());
    exec.on_tick(later + Duration::from_secs(2), &mut out).unwrap();
    assert!(matches!(exec.pause(), Some(Pause::Fault(r)) if r.contains("no robot state")));
}

#[test]
fn pause_finishes_the_current_motion_stop_stops_at_once_and_cancel_starts_the_plan_that_waited() {
    let mut f = Fixture::new("control");
    let mut exec = f.executive();
    let (b, b_scene) = plan_of(1);
    let (a, now) = (f.plan.clone(), f.now);
    let mut out = f.start(&mut exec);
    let first = out.commands.pop().unwrap();
    // B arrives mid-build: it waits.
    exec.on_plan(b.clone(), b_scene, now, &mut out).unwrap();
    assert_eq!((exec.building(), exec.waiting()), (Some(a.id()), Some(b.id())));
    // Pause: the motion in flight finishes, then nothing more is sent.
    let (outcome, _) = exec.on_control(ControlCommand::Pause, now, &mut out).unwrap();
    assert_eq!(outcome, ControlOutcome::Done);
    f.robot.execute(&first);
    let mut out = f.report(&mut exec);
    assert!(out.commands.is_empty());
    assert_eq!(exec.pause(), Some(&Pause::Operator));
    assert!(out.progress.iter().any(|e| e.outcome == Outcome::Paused));
    // Resume: approach-pick again, from where the arm is. Then stop: a Stop command at once.
    exec.on_control(ControlCommand::Resume, now, &mut out).unwrap();
    assert_eq!(out.commands.len(), 1);
    assert_eq!(out.progress.last().unwrap().phase, Phase::ApproachPick);
    let (outcome, _) = exec.on_control(ControlCommand::Stop, now, &mut out).unwrap();
    assert_eq!(outcome, ControlOutcome::Done);
    assert!(matches!(out.commands.last().unwrap().kind, CommandKind::Stop));
    assert_eq!(exec.pause(), Some(&Pause::Stopped));
    // Cancel: A ends, cancelled in the journal, and B starts.
    let mut out = Outbox::default();
    let (outcome, _) = exec.on_control(ControlCommand::Cancel, now, &mut out).unwrap();
    assert_eq!(outcome, ControlOutcome::Done);
    assert!(out.progress.iter().any(|e| e.outcome == Outcome::Cancelled && e.plan_id == a.id()));
    assert!(exec.journal().entries().contains(&Entry::Ended { plan: a.id(), ending: Ending::Cancelled }));
    assert_eq!(exec.building(), Some(b.id()));
    assert!(!matches!(out.commands.last().unwrap().kind, CommandKind::Stop), "B's first motion");
    assert_eq!(out.progress.last().unwrap().plan_id, b.id());
    assert_eq!(exec.on_control(ControlCommand::Recover, now, &mut out).unwrap().0, ControlOutcome::NotHandled);
}

#[test]
fn a_plan_that_cannot_be_built_is_rejected_naming_the_step_and_the_arm_never_moves() {
    let mut f = Fixture::new("reject");
    let mut exec = f.executive();
    let last = f.plan.steps.len() - 1;
    let p = f.plan.steps[last].place.position() + nalgebra::Vector3::new(1.5, 0.0, 0.0);
    f.plan.steps[last].place = Pose::new(p, f.plan.steps[last].place.rotation());
    let out = f.start(&mut exec);
    assert!(out.commands.is_empty(), "{:?}", out.commands);
    let rejected = out.progress.iter().find(|e| e.outcome == Outcome::Rejected).unwrap();
    assert_eq!(rejected.step_index as usize, last);
    assert!(rejected.detail.contains(&format!("step {last}")), "{}", rejected.detail);
    assert!(exec.building().is_none());
}

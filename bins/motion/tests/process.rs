//! The real `motion` binary over real shared memory, against a scripted state publisher: it
//! builds a plan one command at a time, answers operator commands, is killed mid-build, and
//! the restarted process finishes the build from its journal, every phase done once.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::Duration;

use cell_harness::{ScriptedRobot, TestCell, wait_for};
use copycell_messages::{ExecutionMsg, PlanMsg, RobotCommandMsg, RobotStateMsg, SceneMsg};
use copycell_model::execution::{Execution, Outcome, Phase};
use copycell_model::{CommandKind, ControlCommand, ControlOutcome, RobotCommand};
use copycell_motion::journal::Journal;
use copycell_planner::suite;
use copycell_transport::channels::{EXECUTION, PLAN, ROBOT_COMMAND, ROBOT_STATE, SCENE};
use copycell_transport::{Publisher, Subscriber};

const TIMEOUT: Duration = Duration::from_secs(30);

fn start(cell: &mut TestCell) -> u32 {
    let mut cmd = cell.command("motion");
    cmd.arg("run").arg("--config").arg(&cell.config_path).stderr(Stdio::null());
    cell.spawn(cmd)
}

/// The test's side of the cell: the scripted robot, and the planner's channels.
struct Robot {
    scripted: ScriptedRobot,
    scenes: Publisher<SceneMsg>,
    plans: Publisher<PlanMsg>,
    states: Publisher<RobotStateMsg>,
    commands: Subscriber<RobotCommandMsg>,
    progress: Subscriber<ExecutionMsg>,
    seen: Vec<RobotCommand>,
    events: Vec<Execution>,
}

impl Robot {
    fn publish(&mut self) {
        let state = self.scripted.state.clone();
        self.states
            .publish(|m: &mut RobotStateMsg| {
                m.fill(&state);
                Ok::<_, ()>(())
            })
            .unwrap();
    }

    /// Carries out the commands that arrived, publishes the state, and collects progress;
    /// true once `until` holds for an event.
    fn serve(&mut self, until: &dyn Fn(&Execution) -> bool) -> bool {
        // A late subscriber gets the history samples when the publisher updates its connections.
        self.scenes.maintain().unwrap();
        self.plans.maintain().unwrap();
        while let Some(m) = self.commands.receive().unwrap() {
            let command = m.to_domain().unwrap();
            self.scripted.execute(&command);
            self.seen.push(command);
        }
        self.publish();
        let mut hit = false;
        while let Some(m) = self.progress.receive().unwrap() {
            let e = m.to_domain().unwrap();
            hit |= until(&e);
            self.events.push(e);
        }
        hit
    }

    fn run_until(&mut self, what: &str, until: &dyn Fn(&Execution) -> bool) {
        wait_for(TIMEOUT, what, || {
            let hit = self.serve(until);
            std::thread::sleep(Duration::from_millis(5));
            hit.then_some(())
        });
    }
}

#[test]
fn builds_a_plan_answers_operators_and_resumes_after_a_kill_without_repeating_a_phase() {
    let mut cell = TestCell::new();
    let node = cell.node("test");
    let a = suite::paper_structures().swap_remove(0);
    let (plan, _) =
        copycell_planner::solve(&a.synth.scene, &copycell_planner::Settings::default(), &mut || false).unwrap();
    let mut control = node.control_client().unwrap();
    let home = copycell_model::JointVector::from(cell.config.motion.home_q_rad);
    let mut robot = Robot {
        scripted: ScriptedRobot::at(home),
        scenes: node.publisher(&SCENE).unwrap(),
        plans: node.publisher(&PLAN).unwrap(),
        states: node.publisher(&ROBOT_STATE).unwrap(),
        commands: node.subscriber(&ROBOT_COMMAND).unwrap(),
        progress: node.subscriber(&EXECUTION).unwrap(),
        seen: Vec::new(),
        events: Vec::new(),
    };
    robot.publish();
    robot.scenes.publish(|m: &mut SceneMsg| m.fill(&a.synth.scene, a.synth.scene.id())).unwrap();
    robot.plans.publish(|m: &mut PlanMsg| m.fill(&plan, plan.id())).unwrap();
    let pid = start(&mut cell);

    // The first step's grasp, then a pause: motion says it pauses once the motion in flight
    // is done, and then sends nothing until resumed.
    robot.run_until("step 0's grasp", &|e| {
        e.step_index == 0 && e.phase == Phase::Grasp && e.outcome == Outcome::Completed
    });
    let (replies, _) = control.send(ControlCommand::Pause, Duration::from_secs(5)).unwrap();
    let reply = replies.iter().find(|r| r.responder == "motion").unwrap();
    assert_eq!(reply.outcome, ControlOutcome::Done, "{}", reply.detail);
    robot.run_until("the pause", &|e| e.outcome == Outcome::Paused);
    let sent = robot.seen.len();
    for _ in 0..20 {
        robot.serve(&|_| false);
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(robot.seen.len(), sent, "nothing is sent while paused");
    let (replies, _) = control.send(ControlCommand::Resume, Duration::from_secs(5)).unwrap();
    assert_eq!(replies.iter().find(|r| r.responder == "motion").unwrap().outcome, ControlOutcome::Done);

    // Killed after step 1's release, motion restarts and goes on from its journal.
    robot.run_until("step 1's release", &|e| {
        e.step_index == 1 && e.phase == Phase::Release && e.outcome == Outcome::Completed
    });
    let mut child = cell.take(pid);
    child.kill().unwrap();
    child.wait().unwrap();
    let _again = start(&mut cell);
    robot.run_until("the end of the build", &|e| e.outcome == Outcome::BuildDone);

    let journal = Journal::open(&cell.config.state_dir().join("journal")).unwrap();
    let phases = journal.phases_of(plan.id());
    let expected: Vec<(u32, Phase)> = (0..plan.steps.len() as u32).flat_map(|s| Phase::ALL.map(|p| (s, p))).collect();
    assert_eq!(phases, expected, "each phase journalled once, in order");
    // Per step a grasp (narrower than the fingers are) and a release, none repeated. Opening
    // the fingers fully, at the start of an approach, may be repeated: it moves nothing.
    let stroke = cell.config.gripper.stroke_m;
    let mut width = stroke;
    let closes: Vec<bool> = robot
        .seen
        .iter()
        .filter_map(|c| match c.kind {
            CommandKind::Gripper { width_m, .. } if width_m < stroke => {
                let close = width_m < width;
                width = width_m;
                Some(close)
            }
            CommandKind::Gripper { width_m, .. } => {
                width = width_m;
                None
            }
            _ => None,
        })
        .collect();
    let expected: Vec<bool> = (0..plan.steps.len()).flat_map(|_| [true, false]).collect();
    assert_eq!(closes, expected, "one grasp and one release a step, none repeated");
    let ids: Vec<u64> = robot.seen.iter().map(|c| c.id.0).collect();
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "command ids never repeat, across the restart too");
    assert_eq!(robot.scripted.state.q, home, "the build ends home");
}

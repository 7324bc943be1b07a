//! The `planner` process over real shared memory: it plans each new scene of `cell/scene`
//! once, publishes the plan on `cell/plan`, ignores what it cannot trust and stays up, and
//! after a crash republishes the same plan id for the same scene.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::{Duration, Instant};

use cell_harness::{TestCell, Tweaks, is_alive, wait_for};
use copycell_messages::{Message, SceneMsg};
use copycell_model::{ContentId, Detection, Name, PlanStatus, Pose, Scene};
use copycell_planner::suite;
use copycell_transport::channels::{PLAN, SCENE};
use copycell_transport::testing::publish_as_version;
use nalgebra::{UnitQuaternion, Vector3};

const TIMEOUT: Duration = Duration::from_secs(20);

fn start(cell: &mut TestCell) -> u32 {
    let mut cmd = cell.command("planner");
    cmd.arg("run").arg("--config").arg(&cell.config_path).stderr(Stdio::null());
    cell.spawn(cmd)
}

fn publish(publisher: &mut copycell_transport::Publisher<SceneMsg>, scene: &Scene) {
    publisher.publish(|m: &mut SceneMsg| m.fill(scene, scene.id())).unwrap();
}

#[test]
fn plans_each_scene_once_survives_bad_messages_and_republishes_after_a_crash() {
    let mut cell = TestCell::new();
    let node = cell.node("test");
    let mut scenes = node.publisher(&SCENE).unwrap();
    let plans = node.subscriber(&PLAN).unwrap();
    let pid = start(&mut cell);
    let paper = suite::paper_structures();
    let b = &paper[1].synth.scene;
    publish(&mut scenes, b);
    let (plan_id, plan) = wait_for(TIMEOUT, "the plan of B", || {
        scenes.maintain().unwrap();
        plans.receive().unwrap().map(|m| (ContentId(m.plan_id), m.to_domain().unwrap()))
    });
    assert_eq!(plan.scene_id, Some(b.id()));
    assert_eq!(plan.status, PlanStatus::Solved);
    assert_eq!(plan.id(), plan_id, "the plan id is the hash of the plan's content");
    let state = cell.config.state_dir().join("last-plan.json");
    assert!(state.is_file(), "the last plan is kept for restarts and operators");

    // A message of another schema version is ignored; the same scene is not planned again.
    publish_as_version(&mut scenes, SceneMsg::SCHEMA_VERSION + 1, |m| {
        m.fill(&paper[2].synth.scene, paper[2].synth.scene.id()).unwrap()
    });
    publish(&mut scenes, b);
    let quiet = Instant::now() + Duration::from_millis(600);
    while Instant::now() < quiet {
        assert!(plans.receive().unwrap().is_none(), "nothing new to plan");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(is_alive(pid));

    // A new scene gets its plan.
    let c = &paper[2].synth.scene;
    publish(&mut scenes, c);
    let plan_c = wait_for(TIMEOUT, "the plan of C", || plans.receive().unwrap().map(|m| m.to_domain().unwrap()));
    assert_eq!(plan_c.scene_id, Some(c.id()));

    // Killed, the planner comes back, reads the latest scene from history, and publishes the
    // same plan id again.
    let mut child = cell.take(pid);
    child.kill().unwrap();
    child.wait().unwrap();
    let _restarted = start(&mut cell);
    let again = wait_for(TIMEOUT, "the plan after the restart", || {
        scenes.maintain().unwrap();
        plans.receive().unwrap().map(|m| ContentId(m.plan_id))
    });
    assert_eq!(again, plan_c.id(), "the same scene gives the same plan id after a restart");
}

#[test]
fn a_newer_scene_cancels_the_search_in_progress() {
    // A budget of 10⁸ rollouts without patience: the first search would run for hours.
    let tweaks = Tweaks {
        planner: vec!["max_rollouts = 100000000".into(), "patience_rollouts = 0".into()],
        ..Tweaks::default()
    };
    let mut cell = TestCell::with(tweaks);
    let node = cell.node("test");
    let mut scenes = node.publisher(&SCENE).unwrap();
    let plans = node.subscriber(&PLAN).unwrap();
    let log = cell.dir.join("planner.log");
    let mut cmd = cell.command("planner");
    cmd.arg("run").arg("--config").arg(&cell.config_path).stderr(std::fs::File::create(&log).unwrap());
    let pid = cell.spawn(cmd);
    let paper = suite::paper_structures();
    // C and a false positive: a brick-120 on the table, far off. The only brick-120 left is
    // the hidden rear lintel, so no plan matches every detection, and the search goes on.
    let mut endless = paper[2].synth.scene.clone();
    let far = endless.target[0].pose.position() + Vector3::new(0.0, 0.3, 0.0);
    endless.target.push(Detection {
        type_name: Name::new("brick-120").unwrap(),
        score: 0.9,
        pose: Pose::new(Vector3::new(far.x, far.y, 0.015), UnitQuaternion::identity()),
    });
    publish(&mut scenes, &endless);
    let read_log = || std::fs::read_to_string(&log).unwrap_or_default();
    wait_for(TIMEOUT, "the endless search to start", || {
        scenes.maintain().unwrap();
        read_log().contains("planning scene").then_some(())
    });
    assert!(plans.receive().unwrap().is_none(), "the endless search has not finished");
    let a = &paper[0].synth.scene;
    publish(&mut scenes, a);
    let plan = wait_for(TIMEOUT, "the plan of A", || plans.receive().unwrap().map(|m| m.to_domain().unwrap()));
    assert_eq!(plan.scene_id, Some(a.id()), "the first plan out is the newer scene's");
    assert_eq!(plan.status, PlanStatus::Solved);
    assert!(read_log().contains("dropped the search"), "{}", read_log());
    assert!(is_alive(pid));
}

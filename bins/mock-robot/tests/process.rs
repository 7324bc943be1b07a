//! `mock-robot` and `motion`, the real binaries over real shared memory (the mock at 50× real
//! time): a plan of A is built, every primitive ends where the plan places it (shifted by the
//! build area), and the mock's world file says so.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::Duration;

use cell_harness::{TestCell, wait_for};
use copycell_messages::{PlanMsg, SceneMsg};
use copycell_model::execution::Outcome;
use copycell_planner::suite;
use copycell_sim_world::{BuildReport, World};
use copycell_transport::channels::{EXECUTION, PLAN, SCENE};

#[test]
fn motion_builds_a_plan_on_the_mock_and_every_primitive_ends_on_its_place() {
    let mut cell = TestCell::new();
    let node = cell.node("test");
    let a = suite::paper_structures().swap_remove(0);
    let (plan, _) =
        copycell_planner::solve(&a.synth.scene, &copycell_planner::Settings::default(), &mut || false).unwrap();
    let mut scenes = node.publisher(&SCENE).unwrap();
    let mut plans = node.publisher(&PLAN).unwrap();
    let progress = node.subscriber(&EXECUTION).unwrap();
    scenes.publish(|m: &mut SceneMsg| m.fill(&a.synth.scene, a.synth.scene.id())).unwrap();
    plans.publish(|m: &mut PlanMsg| m.fill(&plan, plan.id())).unwrap();
    for binary in ["mock-robot", "motion"] {
        let mut cmd = cell.command(binary);
        cmd.arg("run").arg("--config").arg(&cell.config_path).stderr(Stdio::null());
        cell.spawn(cmd);
    }
    let done = wait_for(Duration::from_secs(90), "the end of the build", || {
        scenes.maintain().unwrap();
        plans.maintain().unwrap();
        while let Some(m) = progress.receive().unwrap() {
            let e = m.to_domain().unwrap();
            assert!(!matches!(e.outcome, Outcome::Failed | Outcome::Rejected), "{e:?}");
            if e.outcome == Outcome::BuildDone {
                return Some(e);
            }
        }
        std::thread::sleep(Duration::from_millis(10));
        None
    });
    assert_eq!(done.plan_id, plan.id());
    let world = World::load(&cell.config.mock_world_file()).unwrap();
    let report = BuildReport::compare(&plan, &world, cell.config.build_area.offset());
    assert_eq!(report.faults(), Vec::<String>::new());
    assert!(report.max_error_m().unwrap() < 0.002, "{report}");
}

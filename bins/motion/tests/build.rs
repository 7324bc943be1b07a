//! Every motion of a plan, planned before the arm moves: C's plan from the planner (11
//! primitives, 3 of them inferred) is planned whole, every path continuous and timed within
//! the limits; a plan that cannot be built is refused with the step and the phase.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use copycell_config::CellConfig;
use copycell_model::execution::Phase;
use copycell_motion::build::{BuildError, Cell, Motion, plan_build};
use copycell_planner::suite;
use copycell_planner::{Settings, solve};
use nalgebra::Vector3;

fn cell() -> Cell {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cell.toml");
    Cell::from_config(&CellConfig::load(&path).unwrap()).unwrap()
}

#[test]
fn the_plan_of_c_is_planned_whole_and_the_same_twice() {
    let cell = cell();
    let c = suite::paper_structures().swap_remove(2);
    let (plan, _) = solve(&c.synth.scene, &Settings::default(), &mut || false).unwrap();
    let build = plan_build(&cell, &c.synth.scene, &plan, &cell.home).unwrap();
    assert_eq!(build.steps.len(), plan.steps.len());
    let mut at = cell.home;
    for (i, step) in build.steps.iter().enumerate() {
        let mut phases: Vec<Phase> = step.motions.iter().map(Motion::phase).collect();
        assert!(
            matches!(step.motions[0], Motion::Gripper { close: false, width, .. } if width == cell.gripper.stroke_m),
            "step {i} starts with the fingers opened fully"
        );
        phases.dedup();
        assert_eq!(phases, Phase::ALL, "step {i}");
        for m in &step.motions {
            if let Motion::Path { waypoints, path, .. } = m {
                assert_eq!(waypoints[0], at, "step {i}: each path starts where the last one ended");
                assert!(path.knots().iter().all(|k| cell.limits.contains(&k.q)));
                for k in path.knots() {
                    for j in 0..6 {
                        assert!(k.qd[j].abs() <= cell.limits.velocity[j] * (1.0 + 1e-9));
                    }
                }
                at = *waypoints.last().unwrap();
            }
        }
    }
    let Motion::Path { waypoints: home, path, .. } = &build.home else { panic!("the way home is a path") };
    assert_eq!(home.first(), Some(&at));
    assert_eq!(home.last(), Some(&cell.home));
    assert_eq!(path.knots().last().unwrap().q, cell.home);
    assert_eq!(plan_build(&cell, &c.synth.scene, &plan, &cell.home).unwrap(), build, "deterministic");
}

#[test]
fn a_place_out_of_reach_is_refused_naming_the_step_and_phase() {
    let cell = cell();
    let a = suite::paper_structures().swap_remove(0);
    let (mut plan, _) = solve(&a.synth.scene, &Settings::default(), &mut || false).unwrap();
    let last = plan.steps.len() - 1;
    let p = plan.steps[last].place.position() + Vector3::new(1.5, 0.0, 0.0);
    plan.steps[last].place = copycell_model::Pose::new(p, plan.steps[last].place.rotation());
    let e = plan_build(&cell, &a.synth.scene, &plan, &cell.home).unwrap_err();
    match &e {
        BuildError::Step { step, .. } | BuildError::Phase { step, .. } => assert_eq!(*step, last, "{e}"),
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains(&format!("step {last}")), "{e}");
}

#[test]
fn a_plan_whose_palm_would_hit_a_placed_primitive_is_refused() {
    // Planned keeping only the fingers clear at the place (and neither polished nor fitted to
    // the foreground mask), B's plan for seed 1 sets a cube down beside what is placed, and
    // the gripper's body would hit it. Motion finds that before the arm moves.
    let cell = cell();
    let c = suite::paper_structures().swap_remove(1);
    let fingers_only = Settings::default().seeded(1).with(|p| {
        p.palm_clearance = false;
        p.descent_clearance_m = 0.0;
        p.polish_moves = 0;
        p.use_foreground_mask = false;
    });
    let (plan, _) = solve(&c.synth.scene, &fingers_only, &mut || false).unwrap();
    let e = plan_build(&cell, &c.synth.scene, &plan, &cell.home).unwrap_err();
    assert!(matches!(&e, BuildError::Phase { phase: Phase::DescendPlace, .. }), "{e}");
    assert!(e.to_string().contains("`gripper` touches `placed"), "{e}");
}

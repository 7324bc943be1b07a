//! The operator between builds: a new stored build is laid out afresh, the same one is left
//! alone (a restarted mock carries on), nothing happens while a primitive is held, a plan not
//! for the scene beside it (motion mid-write) is not laid out, and a damaged file leaves the
//! table as it is.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_config::BuildStore;
use copycell_model::Scene;
use copycell_planner::suite;
use copycell_sim_world::{BuildLayout, Where, World};

#[test]
fn each_new_build_scene_is_laid_out_once_and_never_under_a_held_primitive() {
    let dir = std::env::temp_dir().join(format!("copycell-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (plan_file, file) = (dir.join("build-plan.json"), dir.join("build-scene.json"));
    let mut structures = suite::paper_structures();
    let (a, b) = (structures.remove(0).synth.scene, structures.remove(0).synth.scene);
    let plan = |s: &Scene| copycell_planner::solve(s, &copycell_planner::Settings::default(), &mut || false).unwrap().0;
    let (plan_a, plan_b) = (plan(&a), plan(&b));
    let mut layout = BuildLayout::new(BuildStore::new(&dir));
    let mut world = World::default();
    assert_eq!(layout.follow(&mut world), None, "no stored build yet");

    std::fs::write(&file, a.to_json_string()).unwrap();
    std::fs::write(&plan_file, plan_b.to_json_string()).unwrap();
    assert_eq!(layout.follow(&mut world), None, "a plan not for the scene beside it");
    std::fs::write(&plan_file, plan_a.to_json_string()).unwrap();
    let laid = layout.follow(&mut world).unwrap();
    assert_eq!((laid.build, laid.scene, laid.primitives), (plan_a.id(), a.id(), a.layout.len()));
    assert_eq!((world.scene, world.build), (Some(a.id()), Some(plan_a.id())));
    assert!(world.prims.iter().all(|p| p.at == Where::Table));
    world.prims[0].at = Where::Placed;
    assert_eq!(layout.follow(&mut world), None, "the same build: the world stays");
    assert_eq!(world.prims[0].at, Where::Placed);

    // A restarted mock (a new follower) with the world it saved carries on too.
    assert_eq!(BuildLayout::new(BuildStore::new(&dir)).follow(&mut world), None);

    std::fs::write(&file, b.to_json_string()).unwrap();
    std::fs::write(&plan_file, plan_b.to_json_string()).unwrap();
    world.prims[1].at = Where::Held;
    assert_eq!(layout.follow(&mut world), None, "not while something is held");
    world.prims[1].at = Where::Placed;
    assert_eq!(layout.follow(&mut world).unwrap().scene, b.id());
    assert_eq!(world.prims.len(), b.layout.len());

    std::fs::write(&plan_file, "{ truncated").unwrap();
    assert_eq!(layout.follow(&mut world), None, "a damaged file leaves the table alone");
    assert_eq!(world.scene, Some(b.id()));
    std::fs::remove_dir_all(&dir).unwrap();
}

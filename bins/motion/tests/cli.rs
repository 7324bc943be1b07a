//! The `motion` binary's commands: `ik` and `fk` print JSON, `check` reports a plan planned
//! whole or the step it fails at, and bad arguments exit 2 naming what is wrong.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Command;

use cell_harness::{binary, repo};
use copycell_planner::suite;

fn motion(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(binary("motion")).args(args).current_dir(repo()).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn ik_and_fk_print_json_and_bad_arguments_exit_2() {
    let (code, out, err) = motion(&["fk", "--robot", "ur5", "--q", "0.3 -1.2 1.5 -1.9 -1.57 0.4"]);
    assert_eq!(code, 0, "{err}");
    let pose: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p: Vec<f64> = pose["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let q: Vec<f64> = pose["quat_xyzw"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let text = format!("{} {} {} {} {} {} {}", p[0], p[1], p[2], q[0], q[1], q[2], q[3]);
    let (code, out, err) = motion(&["ik", "--robot", "ur5", "--pose", &text]);
    assert_eq!(code, 0, "{err}");
    let solutions: Vec<[f64; 6]> = serde_json::from_str(&out).unwrap();
    assert_eq!(solutions.len(), 8);
    let (code, _, err) = motion(&["ik", "--robot", "ur10", "--pose", &text]);
    assert_eq!(code, 2);
    assert!(err.contains("--robot") && err.contains("ur10"), "{err}");
    let (code, _, err) = motion(&["fk", "--q", "1 2 3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--q"), "{err}");
}

#[test]
fn check_plans_every_motion_or_names_the_step_that_fails() {
    let dir = std::env::temp_dir().join(format!("copycell-motion-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let a = suite::paper_structures().swap_remove(0);
    let (mut plan, _) =
        copycell_planner::solve(&a.synth.scene, &copycell_planner::Settings::default(), &mut || false).unwrap();
    let scene_path = dir.join("scene.json");
    let plan_path = dir.join("plan.json");
    std::fs::write(&scene_path, a.synth.scene.to_json_string()).unwrap();
    std::fs::write(&plan_path, plan.to_json_string()).unwrap();
    let args = |s: &std::path::Path, p: &std::path::Path| {
        vec!["check".to_string(), "--scene".into(), s.display().to_string(), "--plan".into(), p.display().to_string()]
    };
    let run = |a: Vec<String>| motion(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let (code, out, err) = run(args(&scene_path, &plan_path));
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("every motion planned and checked"), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("step ")).count(), plan.steps.len(), "{out}");
    // The last place moved out of reach: exit 1, naming the step.
    let last = plan.steps.len() - 1;
    let p = plan.steps[last].place.position() + nalgebra::Vector3::new(1.5, 0.0, 0.0);
    plan.steps[last].place = copycell_model::Pose::new(p, plan.steps[last].place.rotation());
    std::fs::write(&plan_path, plan.to_json_string()).unwrap();
    let (code, out, _) = run(args(&scene_path, &plan_path));
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("rejected") && out.contains(&format!("step {last}")), "{out}");
    // A file that is not a plan: exit 2, naming the file.
    std::fs::write(&plan_path, "{\"format\": \"assembly-plan/1\"").unwrap();
    let (code, _, err) = run(args(&scene_path, &plan_path));
    assert_eq!(code, 2);
    assert!(err.contains("plan.json"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

//! `planner solve | render | synth` as a user runs them: plans on stdout or in a file, the
//! same plan twice, exit 2 with a clear message on bad scenes, logs on stderr only.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use copycell_model::{Plan, PlanStatus};

fn planner(args: &[&str], dir: &Path) -> Output {
    Command::new(cell_harness::binary("planner")).current_dir(dir).args(args).output().unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("copycell-planner-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn synth_solve_and_render_work_together_and_the_plan_is_reproducible() {
    let dir = temp("flow");
    let out = planner(&["synth", "--structure", "c", "--out", "c"], &dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["scene.json", "target.csv", "target-camera.json", "truth.json"] {
        assert!(dir.join("c").join(f).is_file(), "{f}");
    }
    let first = planner(&["solve", "--scene", "c/scene.json", "--seed", "3"], &dir);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let plan = Plan::from_json_str(&String::from_utf8(first.stdout.clone()).unwrap()).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved);
    assert_eq!(plan.seed, 3);
    let second = planner(&["solve", "--scene", "c/scene.json", "--seed", "3", "--out", "plan.json"], &dir);
    assert!(second.status.success());
    assert!(second.stdout.is_empty(), "with --out nothing goes to stdout");
    assert!(String::from_utf8_lossy(&second.stderr).contains("Solved"), "a summary on stderr");
    let again = Plan::from_json_str(&std::fs::read_to_string(dir.join("plan.json")).unwrap()).unwrap();
    assert_eq!(again.id(), plan.id(), "same scene, settings and seed: same plan");
    let render = planner(&["render", "--scene", "c/scene.json", "--plan", "plan.json", "--out", "plan.svg"], &dir);
    assert!(render.status.success(), "{}", String::from_utf8_lossy(&render.stderr));
    let svg = std::fs::read_to_string(dir.join("plan.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("inferred") && svg.matches("<rect").count() > 3 * 11);
    // The ablation switches run too.
    for flags in [
        &["--search", "random"][..],
        &["--reward", "sparse", "--unguided"],
        &["--no-penetration-removal", "--qp", "coupled"],
    ] {
        let mut args = vec!["solve", "--scene", "c/scene.json", "--max-rollouts", "300"];
        args.extend_from_slice(flags);
        let out = planner(&args, &dir);
        assert!(out.status.success(), "{flags:?}: {}", String::from_utf8_lossy(&out.stderr));
        Plan::from_json_str(&String::from_utf8(out.stdout).unwrap()).unwrap();
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_scenes_exit_2_naming_the_file_the_field_and_the_reason() {
    let dir = temp("bad");
    assert!(planner(&["synth", "--structure", "a", "--out", "a"], &dir).status.success());
    let good = std::fs::read_to_string(dir.join("a/scene.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&good).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = json.clone();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown-type", edit(&|v| v["layout"][0]["type"] = "girder".into()), "unknown type `girder`"),
        ("duplicate", edit(&|v| v["layout"][1]["id"] = v["layout"][0]["id"].clone()), "used twice"),
        ("nan", edit(&|_| {}).replacen("\"table_z\":0.0", "\"table_z\":NaN", 1), "line 1"),
        ("size", edit(&|v| v["library"][0]["size"][1] = (-0.02).into()), "size[1]"),
        ("empty", edit(&|v| v["layout"] = serde_json::json!([])), "layout"),
        ("truncated", good[..good.len() / 2].to_string(), "ends early"),
    ];
    for (name, text, expect) in cases {
        let path = dir.join(format!("{name}.json"));
        std::fs::write(&path, text).unwrap();
        let out = planner(&["solve", "--scene", path.to_str().unwrap()], &dir);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(&format!("{name}.json")), "{name}: names the file: {err}");
        assert!(err.contains(expect), "{name}: says `{expect}`: {err}");
        assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
    }
    // More detections of a type than primitives: the extras are false positives, not an error.
    let extra = edit(&|v| {
        let d = v["target"][0].clone();
        v["target"].as_array_mut().unwrap().push(d);
    });
    std::fs::write(dir.join("extra.json"), extra).unwrap();
    let out = planner(&["solve", "--scene", "extra.json"], &dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = Plan::from_json_str(&String::from_utf8(out.stdout).unwrap()).unwrap();
    assert_eq!(plan.status, PlanStatus::Partial);
    assert_eq!(plan.unmatched_detections.len(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

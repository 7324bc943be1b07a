//! `planner synth`'s output: a scene folder that `perception convert --scene` and the inbox
//! read (`scene.json`), with the target as a BOP CSV seen by the camera (`target.csv`), the
//! camera (`target-camera.json`) and the ground truth (`truth.json`).

use std::fmt::Write as _;
use std::path::Path;

use copycell_config::durable::write_atomic;
use serde_json::json;

use crate::synth::{Source, Synthesized, truth_pose};

/// The target's detections as a BOP CSV (`R`, `t` model→camera, `t` in mm).
pub fn bop_csv(synth: &Synthesized) -> String {
    let camera = synth.scene.camera.as_ref();
    let mut out = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    let Some(camera) = camera else { return out };
    let world_to_camera = camera.t_world_camera.inverse();
    for d in &synth.scene.target {
        let obj_id = synth.scene.library.get(d.type_name.as_str()).and_then(|t| t.bop_obj_id).unwrap_or(0);
        let r = world_to_camera.rotation * d.pose.rotation().to_rotation_matrix();
        let t = world_to_camera * nalgebra::Point3::from(d.pose.position());
        let rs: Vec<String> =
            (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).map(|(i, j)| format!("{:.9}", r[(i, j)])).collect();
        let _ = writeln!(
            out,
            "1,1,{obj_id},{:.4},{},{:.6} {:.6} {:.6},-1",
            d.score,
            rs.join(" "),
            t.x * 1e3,
            t.y * 1e3,
            t.z * 1e3
        );
    }
    out
}

/// The ground truth: each primitive as built, whether it was visible and detected.
pub fn truth_json(synth: &Synthesized) -> String {
    let detected = |i: usize| synth.sources.contains(&Source::Seen(i));
    let target: Vec<serde_json::Value> = synth
        .truth
        .prims
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let pose = truth_pose(p).to_json();
            json!({
                "type": p.type_name.as_str(),
                "visible_fraction": synth.visible[i],
                "detected": detected(i),
                "pose": pose,
            })
        })
        .collect();
    let sources: Vec<serde_json::Value> = synth
        .sources
        .iter()
        .map(|s| match s {
            Source::Seen(i) => json!({"truth": i}),
            Source::Outlier(i) => json!({"outlier_of": i}),
            Source::FalsePositive => json!("false_positive"),
        })
        .collect();
    let doc = json!({"format": "copycell-truth/1", "name": synth.scene.name, "target": target, "detections": sources});
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

/// Writes the four files into `dir`.
pub fn write_folder(dir: &Path, synth: &Synthesized) -> std::io::Result<()> {
    write_atomic(&dir.join("scene.json"), (synth.scene.to_json_string() + "\n").as_bytes())?;
    write_atomic(&dir.join("target.csv"), bop_csv(synth).as_bytes())?;
    if let Some(camera) = &synth.scene.camera {
        let text = serde_json::to_string_pretty(&camera.to_json()).unwrap_or_default() + "\n";
        write_atomic(&dir.join("target-camera.json"), text.as_bytes())?;
    }
    write_atomic(&dir.join("truth.json"), truth_json(synth).as_bytes())
}

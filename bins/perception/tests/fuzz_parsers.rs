//! Every parser of the cell against random and mutated input: it may reject, never panic.
//!
//! Random bytes, and valid documents cut short, with bytes replaced or inserted, go into
//! each reader (BOP CSV, CosyPose, scene, plan, camera, library, cell.toml, estimate
//! recognition, foreground mask PGM), and random bytes into every message decoder (a
//! corrupt shared-memory sample must be refused, not crash the reader). The cargo-fuzz
//! targets in `fuzz/` run the same readers for longer.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use copycell_config::{CellConfig, Overrides};
use copycell_model::{Camera, Plan, Scene};
use copycell_perception::{bop_csv, cosypose, input_file, library_file, mask_image};
use proptest::prelude::*;

fn repo_file(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel)).unwrap()
}

const COSY: &str = r#"{"objects": [{"label": "obj_000004", "score": 0.98, "TWO": [[1, 0, 0, 0.1], [0, 1, 0, -0.05], [0, 0, 1, 0.6], [0, 0, 0, 1]]}]}"#;
const PLAN: &str = r#"{"format": "assembly-plan/1", "status": "solved", "reward": 1.0, "rollouts": 3, "elapsed_ms": 1.5, "seed": 0,
  "steps": [{"object": "L0", "type": "cube-40", "operator": "PutOnTable", "supports": [], "rotated": false, "detection": 0,
  "pick": {"position": [0.4, -0.3, 0.02], "quat_xyzw": [0, 0, 0, 1]}, "place": {"position": [0.5, 0.2, 0.02], "quat_xyzw": [0, 0, 0, 1]}}],
  "unmatched_detections": []}"#;

/// Runs every text parser on `text`; only a panic fails.
fn parse_everything(text: &str) {
    let _ = bop_csv::parse(text);
    let _ = cosypose::parse(text);
    let _ = Scene::from_json_str(text);
    let _ = Plan::from_json_str(text);
    let _ = Camera::from_json_str(text);
    for name in ["x.csv", "x.json", "-"] {
        let _ = input_file::parse_estimates(text, Path::new(name));
    }
    for name in ["objects.toml", "models_info.json"] {
        let _ = library_file::parse_library(text, Path::new(name), 700.0);
    }
    let _ = CellConfig::from_str(text, Path::new("/nonexistent/cell.toml"), &Overrides::default());
}

/// Reads `bytes` as a foreground mask for a 16×12 camera image; only a panic fails.
fn parse_mask(bytes: &[u8]) {
    let camera = Camera {
        t_world_camera: nalgebra::IsometryMatrix3::identity(),
        k: nalgebra::Matrix3::new(20.0, 0.0, 8.0, 0.0, 20.0, 6.0, 0.0, 0.0, 1.0),
        width: 16,
        height: 12,
    };
    if let Ok(image) = mask_image::parse_pgm(bytes) {
        let _ = mask_image::foreground(&image, &camera);
    }
}

/// Valid masks: binary at 8 and 16 bits, and text with a comment.
fn masks() -> Vec<Vec<u8>> {
    let mut p5 = b"P5\n16 12\n255\n".to_vec();
    p5.extend((0..192).map(|i| if i % 5 == 0 { 255u8 } else { 0 }));
    let mut wide = b"P5 16 12 65535\n".to_vec();
    wide.extend((0..192u16).flat_map(|i| (i * 300).to_be_bytes()));
    let mut p2 = b"P2\n# mask\n16 12\n1\n".to_vec();
    p2.extend((0..192).flat_map(|i| if i % 3 == 0 { *b"1 " } else { *b"0 " }));
    vec![p5, wide, p2]
}

/// A valid document with one of: cut at `at`, byte at `at` replaced, `insert` put at `at`.
fn mutate(doc: &str, kind: u8, at: usize, insert: &str) -> String {
    let mut bytes = doc.as_bytes().to_vec();
    let at = at % (bytes.len() + 1);
    match kind % 3 {
        0 => bytes.truncate(at),
        1 if at < bytes.len() => bytes[at] = insert.bytes().next().unwrap_or(b'"'),
        _ => bytes.splice(at..at, insert.bytes()).for_each(drop),
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

fn documents() -> Vec<String> {
    let scene = {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let lib = library_file::load_library(&dir.join("objects.toml"), 700.0, 1 << 20).unwrap();
        let files =
            copycell_perception::convert::scene_folder_files(&dir.join("demo"), Path::new("/x"), Path::new("/x"))
                .unwrap()
                .unwrap();
        let settings = copycell_perception::ingest::IngestSettings {
            threshold: 0.95,
            table_z: 0.0,
            epsilon_m: 0.01,
            name: "demo".into(),
        };
        copycell_perception::convert::convert(&files, &lib, &settings, 1 << 20).unwrap().to_json_string()
    };
    vec![
        repo_file("config/demo/target.csv"),
        repo_file("config/demo/target-camera.json"),
        repo_file("config/objects.toml"),
        repo_file("config/cell.toml"),
        COSY.to_owned(),
        PLAN.to_owned(),
        scene,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(text in "\\PC{0,400}") {
        parse_everything(&text);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        parse_everything(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn mutated_documents_never_panic(doc in 0usize..7, kind in any::<u8>(), at in any::<usize>(), insert in "[\\[\\]{},:\"0-9.eE+\\-a-z \\n]{0,8}") {
        let docs = documents();
        parse_everything(&mutate(&docs[doc], kind, at, &insert));
    }

    #[test]
    fn random_and_mutated_masks_never_panic(
        bytes in proptest::collection::vec(any::<u8>(), 0..400),
        doc in 0usize..3, kind in any::<u8>(), at in any::<usize>(), insert in "[P0-9# \n]{0,6}",
    ) {
        parse_mask(&bytes);
        let text = masks()[doc].clone();
        let mut mutated = text.clone();
        let at = at % (mutated.len() + 1);
        match kind % 3 {
            0 => mutated.truncate(at),
            1 if at < mutated.len() => mutated[at] = insert.bytes().next().unwrap_or(b'#'),
            _ => mutated.splice(at..at, insert.bytes()).for_each(drop),
        }
        parse_mask(&mutated);
    }

    #[test]
    fn corrupt_messages_are_refused_not_crashed_on(seed in any::<u64>()) {
        use copycell_messages::*;
        fn scribble<M: Message>(seed: u64) -> Box<M> {
            let mut m = zeroed_box::<M>();
            // Every message field is an integer, a float or an array of them, so any bytes
            // are a value of the type; the decoder must check them all.
            let bytes = unsafe { std::slice::from_raw_parts_mut((&mut *m as *mut M).cast::<u8>(), std::mem::size_of::<M>()) };
            let mut x = seed | 1;
            for (i, b) in bytes.iter_mut().enumerate() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                // Mostly small values, so counts and codes land in range often.
                *b = if i % 7 == 0 { (x >> 56) as u8 } else { (x % 3) as u8 };
            }
            m
        }
        let _ = scribble::<SceneMsg>(seed).to_domain();
        let _ = scribble::<PlanMsg>(seed).to_domain();
        let _ = scribble::<RobotCommandMsg>(seed).to_domain();
        let _ = scribble::<RobotStateMsg>(seed).to_domain();
        let _ = scribble::<ExecutionMsg>(seed).to_domain();
        let _ = scribble::<ControlRequestMsg>(seed).to_domain();
        let _ = scribble::<ControlReplyMsg>(seed).to_domain();
        let _ = scribble::<SupervisorMsg>(seed).to_domain();
    }
}

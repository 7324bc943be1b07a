//! The `perception` process over real shared memory: it publishes inbox scenes, rejects
//! bad files with an `.error` beside them and stays up, and republishes its last scene
//! after a restart.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::Duration;

use cell_harness::{TestCell, Tweaks, is_alive, wait_for};
use copycell_model::Scene;
use copycell_transport::channels::SCENE;

const TIMEOUT: Duration = Duration::from_secs(20);

fn start(cell: &mut TestCell) -> u32 {
    let mut cmd = cell.command("perception");
    cmd.arg("run").arg("--config").arg(&cell.config_path).stderr(Stdio::null());
    cell.spawn(cmd)
}

/// `perception convert` with the repository's library and `args`, run in the repository.
fn convert<I, S>(args: I) -> std::process::Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    std::process::Command::new(cell_harness::binary("perception"))
        .current_dir(cell_harness::repo())
        .args(["convert", "--library", "config/objects.toml"])
        .args(args)
        .output()
        .unwrap()
}

fn demo_scene() -> String {
    let out = convert([
        "--target",
        "config/demo/target.csv",
        "--target-camera",
        "config/demo/target-camera.json",
        "--layout",
        "config/demo/layout.csv",
        "--layout-camera",
        "config/demo/layout-camera.json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn publishes_good_scenes_and_rejects_bad_files_without_stopping() {
    let mut cell = TestCell::with(Tweaks { perception: vec!["max_input_bytes = 1048576".into()], ..Tweaks::default() });
    let pid = start(&mut cell);
    let node = cell.node("test");
    let scenes = node.subscriber(&SCENE).unwrap();

    let demo = demo_scene();
    cell.drop_into_inbox("demo.json", demo.as_bytes());
    let id = wait_for(TIMEOUT, "the demo scene", || scenes.receive().unwrap().map(|m| m.scene_id()));
    assert_eq!(id, Scene::from_json_str(&demo).unwrap().id());

    let bad_folder = cell.dir.join("folder-scene");
    std::fs::create_dir_all(&bad_folder).unwrap();
    std::fs::write(bad_folder.join("target.csv"), "1,1,1,0.99,1 0 0 0 1 0 0 0 1,0 0 500\n").unwrap();
    std::fs::write(bad_folder.join("layout.csv"), "1,2,1,0.99,1 0 0 0 1 0 0 0 1,0 0 700,-1\n").unwrap();
    std::fs::rename(&bad_folder, cell.config.inbox_dir().join("folder-scene")).unwrap();
    let huge = cell.config.inbox_dir().join(".huge.json.tmp");
    std::fs::File::create(&huge).unwrap().set_len(100 * 1024 * 1024).unwrap();
    std::fs::rename(&huge, cell.config.inbox_dir().join("huge.json")).unwrap();
    let mut unknown = Scene::from_json_str(&demo).unwrap();
    unknown.target[0].type_name = "cube-41".parse().unwrap();
    let unknown = unknown.to_json_string();
    let bad: [(&str, &[u8], &str); 6] = [
        ("empty.json", b"", "empty"),
        ("truncated.json", &demo.as_bytes()[..demo.len() / 2], "truncated"),
        ("unknown.json", unknown.as_bytes(), "unknown type `cube-41`"),
        ("lone.csv", b"1,1,1,0.99,1 0 0 0 1 0 0 0 1,0 0 500,-1\n", "not a scene"),
        ("malformed.csv", b"1,1,1,0.99\n", "truncated"),
        ("binary.json", &[0xff, 0xfe, 0x00, 0x01], "not UTF-8"),
    ];
    for (name, contents, _) in &bad {
        cell.drop_into_inbox(name, contents);
    }
    let rejected = cell.config.rejected_dir();
    let reason = |name: &str| std::fs::read_to_string(rejected.join(format!("{name}.error"))).ok();
    for (name, _, why) in bad.iter().copied().chain([
        ("folder-scene", &b""[..], "target.csv: line 1"),
        ("huge.json", &b""[..], "104857600 bytes, more than the 1048576"),
    ]) {
        let text = wait_for(TIMEOUT, &format!("{name} rejected"), || reason(name));
        assert!(text.contains(why), "{name}: {text}");
        assert!(rejected.join(name).exists(), "{name} moved to rejected/");
    }
    assert!(is_alive(pid), "bad files never stop perception");
    assert!(scenes.receive().unwrap().is_none(), "no scene came of them");

    // Still working: a new good scene gets through.
    let other = demo.replace("\"name\": \"demo\"", "\"name\": \"again\"");
    cell.drop_into_inbox("again.json", other.as_bytes());
    let again = wait_for(TIMEOUT, "the second scene", || scenes.receive().unwrap().map(|m| m.scene_id()));
    assert_ne!(again, id);
}

#[test]
fn a_restarted_perception_republishes_the_same_scene_id() {
    let mut cell = TestCell::new();
    let first = start(&mut cell);
    let node = cell.node("test");
    let scenes = node.subscriber(&SCENE).unwrap();
    cell.drop_into_inbox("demo.json", demo_scene().as_bytes());
    let (id, epoch) = wait_for(TIMEOUT, "the demo scene", || {
        scenes.receive().unwrap().map(|m| (m.scene_id(), m.header.sender_epoch_ns))
    });

    unsafe { libc::kill(first as libc::pid_t, libc::SIGKILL) };
    let mut child = cell.take(first);
    child.wait().unwrap();
    start(&mut cell);
    let (again, again_epoch, restarted) = wait_for(TIMEOUT, "the scene again", || {
        scenes.receive().unwrap().map(|m| (m.scene_id(), m.header.sender_epoch_ns, m.sender_restarted))
    });
    assert_eq!(again, id, "same content, same id: nothing to replan");
    assert_ne!(again_epoch, epoch);
    assert!(restarted, "the reader sees that its peer restarted");
}

#[test]
fn convert_exits_2_on_bad_input_and_names_the_file() {
    let repo = cell_harness::repo();
    let dir = std::env::temp_dir().join(format!("copycell-convert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let layout = repo.join("config/demo/layout.csv");
    let cases = [
        ("negative.csv", "1,1,1,-0.5,1 0 0 0 1 0 0 0 1,0 0 500,-1\n", "line 1, field `score`"),
        ("unknown.csv", "1,1,42,0.99,1 0 0 0 1 0 0 0 1,0 0 500,-1\n", "obj_id 42 is not in the library"),
        ("fields.csv", "1,1,1,0.99,1 0 0 0 1 0 0 0 1,0 0 500,-1,7\n", "8 fields, expected 7"),
        ("reflect.csv", "1,1,1,0.99,1 0 0 0 1 0 0 0 -1,0 0 500,-1\n", "reflection"),
    ];
    for (name, text, why) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = convert([
            "--target".as_ref(),
            path.as_os_str(),
            "--target-camera".as_ref(),
            "config/demo/target-camera.json".as_ref(),
            "--layout".as_ref(),
            layout.as_os_str(),
            "--layout-camera".as_ref(),
            "config/demo/layout-camera.json".as_ref(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains(why), "{name}: {err}");
    }
    // Duplicate layout ids in a JSON layout.
    let dup = dir.join("layout.json");
    std::fs::write(&dup, r#"[{"id": "a", "type": "cube-40", "pose": {"position": [0.4, -0.3, 0.02], "quat_xyzw": [0, 0, 0, 1]}},
                           {"id": "a", "type": "cube-40", "pose": {"position": [0.5, -0.3, 0.02], "quat_xyzw": [0, 0, 0, 1]}}]"#).unwrap();
    let out = convert([
        "--target".as_ref(),
        "config/demo/target.csv".as_ref(),
        "--target-camera".as_ref(),
        "config/demo/target-camera.json".as_ref(),
        "--layout".as_ref(),
        dup.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("layout.json") && err.contains("`a` is used twice"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_scene_folder_with_a_foreground_mask_carries_it_and_a_bad_mask_exits_2() {
    let repo = cell_harness::repo();
    let dir = std::env::temp_dir().join(format!("copycell-mask-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["target.csv", "layout.csv", "target-camera.json", "layout-camera.json"] {
        std::fs::copy(repo.join("config/demo").join(f), dir.join(f)).unwrap();
    }
    let camera =
        copycell_model::Camera::from_json_str(&std::fs::read_to_string(dir.join("target-camera.json")).unwrap())
            .unwrap();
    // A rectangle of structure, pixels 100..300 × 52..152 (its edges on the 4 px cells).
    let pgm = |width: u32, height: u32| {
        let mut bytes = format!("P5\n# the structure\n{width} {height}\n255\n").into_bytes();
        for y in 0..height {
            for x in 0..width {
                bytes.push(if (100..300).contains(&x) && (52..152).contains(&y) { 200 } else { 10 });
            }
        }
        bytes
    };
    let convert_folder =
        || convert(["--scene".as_ref(), dir.as_os_str(), "--config".as_ref(), "config/cell.toml".as_ref()]);
    std::fs::write(dir.join("target-mask.pgm"), pgm(camera.width, camera.height)).unwrap();
    let out = convert_folder();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let scene = Scene::from_json_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    let mask = scene.foreground.expect("the scene carries the mask");
    assert_eq!((mask.cell_px, mask.cols, mask.rows), (4, camera.width.div_ceil(4), camera.height.div_ceil(4)));
    assert_eq!(mask.count(), 50 * 25, "the rectangle's 50 × 25 cells");
    assert!(mask.get(25, 13) && mask.get(74, 37) && !mask.get(24, 13) && !mask.get(75, 37) && !mask.get(30, 12));
    // A mask of another size than the camera's image is refused, naming the file.
    std::fs::write(dir.join("target-mask.pgm"), pgm(camera.width / 2, camera.height)).unwrap();
    let out = convert_folder();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("target-mask.pgm") && err.contains("width"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

//! `--scene`: the scene to build, checked up front and dropped into the instance's inbox.
//!
//! A scene folder (`target.csv`, `layout.csv`, cameras) is converted with
//! `perception convert` first, so bad input is reported before the cell starts, and the
//! scene's id (its content hash) is known for `--once`.

use std::path::Path;
use std::process::Command;

use copycell_config::CellConfig;
use copycell_config::durable::write_atomic;
use copycell_model::{ContentId, FileError, InputError, Scene};

/// A scene ready in the inbox.
pub struct PreparedScene {
    pub scene: Scene,
    /// The scene's content id, as perception will publish it.
    pub id: ContentId,
    /// The file's name in the inbox (and later in `accepted/` or `rejected/`).
    pub file_name: String,
}

/// Why a scene could not be prepared.
#[derive(Debug, thiserror::Error)]
pub enum SceneInputError {
    /// The input is bad: exit code 2.
    #[error("{0}")]
    Bad(String),
    /// Something else broke (a binary missing, the inbox not writable).
    #[error("{0}")]
    Failed(String),
}

/// Reads or converts `path` (a scene file, a folder with `scene.json`, or a scene folder of
/// detections) and writes the scene into the inbox, atomically.
pub fn prepare(path: &Path, config: &CellConfig, bin_dir: &Path) -> Result<PreparedScene, SceneInputError> {
    let scene_json = if path.is_dir() { path.join("scene.json") } else { path.to_path_buf() };
    let max_bytes = config.perception.max_input_bytes;
    let scene = if scene_json.is_file() {
        read_scene(&scene_json, max_bytes).map_err(|e| SceneInputError::Bad(e.to_string()))?
    } else if path.is_dir() {
        convert_folder(path, config, bin_dir)?
    } else {
        return Err(SceneInputError::Bad(format!("{}: no such scene file or folder", path.display())));
    };
    // Named by id and time, never by the scene's own name: unique per run, so that this
    // run's `rejected/<file>.error` cannot be an older run's.
    let id = scene.id();
    let file_name = format!("scene-{id}-{}.json", unix_ms());
    let inbox = config.inbox_dir();
    write_atomic(&inbox.join(format!(".{file_name}.tmp")), scene.to_json_string().as_bytes())
        .and_then(|_| std::fs::rename(inbox.join(format!(".{file_name}.tmp")), inbox.join(&file_name)))
        .map_err(|e| SceneInputError::Failed(format!("{}: cannot write the scene: {e}", inbox.display())))?;
    Ok(PreparedScene { scene, id, file_name })
}

fn read_scene(path: &Path, max_bytes: u64) -> Result<Scene, FileError> {
    let len = std::fs::metadata(path).map_err(|e| FileError::io(path, &e))?.len();
    if len > max_bytes {
        return Err(InputError::whole(format!(
            "the file is {len} bytes, more than the {max_bytes} allowed (perception.max_input_bytes)"
        ))
        .in_file(path));
    }
    let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
    Scene::from_json_str(&text).map_err(|e| e.in_file(path))
}

fn unix_ms() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0)
}

fn convert_folder(dir: &Path, config: &CellConfig, bin_dir: &Path) -> Result<Scene, SceneInputError> {
    let perception = bin_dir.join("perception");
    if !perception.is_file() {
        return Err(SceneInputError::Failed(format!(
            "{} is missing: build the cell first (cargo build --release)",
            perception.display()
        )));
    }
    let out = config.instance_dir().join(format!(".converted-{}.json", std::process::id()));
    // Perception knows what a scene folder holds, and names the scene after it.
    let output = Command::new(&perception)
        .arg("convert")
        .arg("--config")
        .arg(&config.source)
        .arg("--library")
        .arg(&config.perception.library)
        .arg("--scene")
        .arg(dir)
        .arg("--out")
        .arg(&out)
        .output()
        .map_err(|e| SceneInputError::Failed(format!("cannot run {}: {e}", perception.display())))?;
    let stderr = String::from_utf8_lossy(&output.stderr).trim().replace("error: ", "");
    match output.status.code() {
        Some(0) => {}
        Some(2) => return Err(SceneInputError::Bad(stderr)),
        _ => return Err(SceneInputError::Failed(format!("perception convert failed: {stderr}"))),
    }
    let scene = read_scene(&out, config.perception.max_input_bytes).map_err(|e| SceneInputError::Failed(e.to_string()));
    let _ = std::fs::remove_file(&out);
    scene
}

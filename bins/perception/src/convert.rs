//! Building a scene from its input files: target and layout estimates, their cameras and
//! the library. Used by `perception convert`, by scene folders and by the inbox.

use std::path::{Path, PathBuf};

use copycell_model::{Camera, FileError, InputError, Library, Scene};

use crate::ingest::{self, IngestSettings, Role};
use crate::input_file::{EstimateFile, read_estimates, read_text};
use crate::mask_image;

/// The files of one scene.
#[derive(Clone, Debug)]
pub struct SceneFiles {
    pub target: PathBuf,
    pub target_camera: Option<PathBuf>,
    /// The target image's foreground mask (a PGM, see [`crate::mask_image`]), if there is one.
    pub target_mask: Option<PathBuf>,
    pub layout: PathBuf,
    pub layout_camera: Option<PathBuf>,
}

/// Reads a `camera/1` file.
pub fn read_camera(path: &Path, max_bytes: u64) -> Result<Camera, FileError> {
    let text = read_text(path, max_bytes)?;
    Camera::from_json_str(&text).map_err(|e| e.in_file(path))
}

/// Reads every file and builds the validated scene. Errors name the file they are in.
pub fn convert(
    files: &SceneFiles,
    library: &Library,
    settings: &IngestSettings,
    max_bytes: u64,
) -> Result<Scene, FileError> {
    let target_camera = files.target_camera.as_deref().map(|p| read_camera(p, max_bytes)).transpose()?;
    let layout_camera = files.layout_camera.as_deref().map(|p| read_camera(p, max_bytes)).transpose()?;
    let target_file = read_estimates(&files.target, max_bytes)?;
    let layout_file = read_estimates(&files.layout, max_bytes)?;

    let target =
        ingest::world_estimates(&target_file, target_camera.as_ref(), library, settings.threshold, Role::Target)
            .map_err(|e| e.in_file(&files.target))?;
    let layout =
        ingest::world_estimates(&layout_file, layout_camera.as_ref(), library, settings.threshold, Role::Layout)
            .map_err(|e| e.in_file(&files.layout))?;
    let layout = ingest::layout(&layout).map_err(|e| e.in_file(&files.layout))?;
    // A target given as a scene keeps that scene's camera and mask unless one is given.
    let (camera, scene_mask) = match (target_camera, &target_file) {
        (Some(c), _) => (Some(c), None),
        (None, EstimateFile::Scene(s)) => (s.camera.clone(), s.foreground.clone()),
        (None, _) => (None, None),
    };
    let foreground = match (&files.target_mask, &camera) {
        (None, _) => scene_mask,
        (Some(path), None) => {
            return Err(InputError::whole(
                "a foreground mask needs the target camera whose image it covers (--target-camera)",
            )
            .in_file(path));
        }
        (Some(path), Some(camera)) => Some(mask_image::read_mask(path, camera, max_bytes)?),
    };
    ingest::scene(library.clone(), layout, ingest::detections(&target), camera, foreground, settings)
        .map_err(|e| scene_error(e, files))
}

/// A scene-level error (empty layout, …) belongs to the file that caused it.
fn scene_error(e: InputError, files: &SceneFiles) -> FileError {
    let path = if e.field.as_deref().is_some_and(|f| f.starts_with("target")) { &files.target } else { &files.layout };
    e.in_file(path)
}

/// The files of a scene folder: `target.csv` (or `target.json`), `layout.csv` (or
/// `layout.json`), and optionally `target-camera.json` and `layout-camera.json`, else the
/// configured cameras, and `target-mask.pgm`, the target image's foreground mask. Returns
/// `None` when the folder holds a `scene.json` instead.
pub fn scene_folder_files(
    dir: &Path,
    default_target_camera: &Path,
    default_layout_camera: &Path,
) -> Result<Option<SceneFiles>, FileError> {
    if dir.join("scene.json").is_file() {
        return Ok(None);
    }
    let pick = |stem: &str| {
        ["csv", "json"].iter().map(|ext| dir.join(format!("{stem}.{ext}"))).find(|p| p.is_file()).ok_or_else(|| {
            InputError::whole(format!(
                "a scene folder holds scene.json, or {stem}.csv (or {stem}.json) beside the other detection file; {stem}.* is missing"
            ))
            .in_file(dir)
        })
    };
    let camera = |name: &str, default: &Path| {
        let p = dir.join(name);
        Some(if p.is_file() { p } else { default.to_path_buf() })
    };
    Ok(Some(SceneFiles {
        target: pick("target")?,
        target_camera: camera("target-camera.json", default_target_camera),
        target_mask: Some(dir.join("target-mask.pgm")).filter(|p| p.is_file()),
        layout: pick("layout")?,
        layout_camera: camera("layout-camera.json", default_layout_camera),
    }))
}

/// Reads a scene file, which must hold an `assembly-scene/1` (a lone detection file is not a
/// scene: it lacks the other half).
pub fn read_scene_file(path: &Path, max_bytes: u64) -> Result<Scene, FileError> {
    match read_estimates(path, max_bytes)? {
        EstimateFile::Scene(scene) => Ok(*scene),
        other => Err(InputError::whole(format!(
            "a lone {} file is not a scene: use an assembly-scene/1 JSON, or a folder holding target.csv and layout.csv (and their cameras)",
            other.kind()
        ))
        .in_file(path)),
    }
}

/// Builds the scene of a scene folder (see [`scene_folder_files`]). A folder of
/// detections is named after the folder when its name is a valid scene name, else
/// `settings.name`.
pub fn convert_folder(
    dir: &Path,
    library: &Library,
    settings: &IngestSettings,
    default_target_camera: &Path,
    default_layout_camera: &Path,
    max_bytes: u64,
) -> Result<Scene, FileError> {
    match scene_folder_files(dir, default_target_camera, default_layout_camera)? {
        None => read_scene_file(&dir.join("scene.json"), max_bytes),
        Some(files) => {
            let folder_name =
                dir.file_name().and_then(|n| n.to_str()).filter(|n| copycell_model::library::check_name(n).is_ok());
            let settings = IngestSettings {
                name: folder_name.map_or_else(|| settings.name.clone(), str::to_owned),
                ..settings.clone()
            };
            convert(&files, library, &settings, max_bytes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::library_file::load_library;

    fn config_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
    }

    fn settings() -> IngestSettings {
        IngestSettings { threshold: 0.95, table_z: 0.0, epsilon_m: 0.01, name: "demo".into() }
    }

    /// The hand-made demo converts into the poses of its ground truth (within its noise).
    #[test]
    fn the_demo_matches_its_ground_truth() {
        let dir = config_dir().join("demo");
        let library = load_library(&config_dir().join("objects.toml"), 700.0, 1 << 20).unwrap();
        let files = scene_folder_files(&dir, Path::new("/none"), Path::new("/none")).unwrap().unwrap();
        let scene = convert(&files, &library, &settings(), 1 << 20).unwrap();
        let truth: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
        let position = |v: &serde_json::Value| {
            let p = &v["pose"]["position"];
            nalgebra::Vector3::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap())
        };
        let truth_target: Vec<_> =
            truth["target"].as_array().unwrap().iter().filter(|t| t["detected"].as_bool().unwrap()).collect();
        assert_eq!(scene.target.len(), truth_target.len(), "the low-score false positive is filtered");
        for (d, t) in scene.target.iter().zip(&truth_target) {
            assert_eq!(d.type_name, t["type"].as_str().unwrap());
            assert!(
                (d.pose.position() - position(t)).norm() < 0.002,
                "{} off by {}",
                d.type_name,
                (d.pose.position() - position(t)).norm()
            );
            let tilt = (d.pose.rotation() * nalgebra::Vector3::z()).z;
            assert!(tilt > 0.9999, "detections are upright");
        }
        let truth_layout = truth["layout"].as_array().unwrap();
        assert_eq!(scene.layout.len(), truth_layout.len());
        for (p, t) in scene.layout.iter().zip(truth_layout) {
            assert_eq!(p.id, t["id"].as_str().unwrap());
            assert!((p.pose.position() - position(t)).norm() < 0.002);
        }
        assert!(scene.camera.is_some(), "the target camera travels with the scene");
        assert!(scene.foreground.is_some(), "and so does the mask");
    }

    /// The demo's mask is what a perfect segmentation of its target image gives: the
    /// silhouette of its ground truth, hidden primitives and all. With
    /// `COPYCELL_WRITE_DEMO_MASK=1` the test writes it instead.
    #[test]
    fn the_demo_mask_is_the_silhouette_of_its_ground_truth() {
        use copycell_geometry::WorldBox;
        use copycell_geometry::silhouette::Silhouette;
        let dir = config_dir().join("demo");
        let library = load_library(&config_dir().join("objects.toml"), 700.0, 1 << 20).unwrap();
        let camera = read_camera(&dir.join("target-camera.json"), 1 << 20).unwrap();
        let truth: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
        let boxes: Vec<WorldBox> = truth["target"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                let size = library.get(t["type"].as_str().unwrap()).unwrap().size;
                let p = &t["pose"]["position"];
                let at = nalgebra::Vector3::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap());
                // Upright, yaw 0 or 90° (qz = sin(yaw / 2)).
                let turned = t["pose"]["quat_xyzw"][2].as_f64().unwrap().abs() > 0.5;
                WorldBox::primitive(&size, turned, at)
            })
            .collect();
        let cell = copycell_model::Foreground::cell_for(camera.width, camera.height, mask_image::MIN_CELL_PX);
        let blank = copycell_model::Foreground::for_camera(&camera, cell).unwrap();
        let silhouette = Silhouette::new(&camera, &blank).render(&camera, &boxes);
        let path = dir.join("target-mask.pgm");
        if std::env::var_os("COPYCELL_WRITE_DEMO_MASK").is_some() {
            std::fs::write(&path, mask_image::to_pgm(&silhouette, camera.width, camera.height)).unwrap();
        }
        let mask = mask_image::read_mask(&path, &camera, 1 << 22).unwrap();
        assert_eq!(mask, silhouette);
        assert!(mask.count() > 500, "the structure covers {} cells", mask.count());
    }
}

//! The perception process's logic, apart from its channels: take inbox entries, turn them
//! into scenes, remember the last scene across restarts, answer operator commands.
//!
//! `main.rs` wires this to `cell/scene` and `cell/control`; tests drive it directly.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use copycell_config::CellConfig;
use copycell_config::durable::write_atomic;
use copycell_messages::SceneMsg;
use copycell_model::{ControlCommand, ControlOutcome, FileError, InputError, Library, Scene};

use crate::convert::{convert_folder, read_scene_file};
use crate::inbox::Inbox;
use crate::ingest::IngestSettings;
use crate::library_file::load_library;

pub struct Perception {
    library: Library,
    inbox: Inbox,
    state_file: PathBuf,
    target_camera: PathBuf,
    layout_camera: PathBuf,
    settings: IngestSettings,
    max_bytes: u64,
}

impl Perception {
    /// Reads the library and prepares the instance's folders.
    pub fn new(config: &CellConfig) -> Result<Perception, FileError> {
        let p = &config.perception;
        let library = load_library(&p.library, p.bop_density_kg_m3, p.max_input_bytes)?;
        let inbox = Inbox::new(
            config.inbox_dir(),
            config.accepted_dir(),
            config.rejected_dir(),
            Duration::from_millis(p.inbox_settle_ms),
        )
        .map_err(|e| FileError::io(config.inbox_dir(), &e))?;
        Ok(Perception {
            library,
            inbox,
            state_file: config.state_dir().join("last-scene.json"),
            target_camera: p.target_camera.clone(),
            layout_camera: p.layout_camera.clone(),
            settings: IngestSettings {
                threshold: p.score_threshold,
                table_z: config.table.z,
                epsilon_m: p.epsilon_m,
                name: p.scene_name.clone(),
            },
            max_bytes: p.max_input_bytes,
        })
    }

    /// The scene published before a restart, if any. A damaged state file is set aside.
    pub fn restore(&self) -> Option<Scene> {
        let text = std::fs::read_to_string(&self.state_file).ok()?;
        match Scene::from_json_str(&text) {
            Ok(scene) => Some(scene),
            Err(e) => {
                let aside = self.state_file.with_extension("json.damaged");
                tracing::error!(
                    "{}: {e}; moved to {} and starting without a scene",
                    self.state_file.display(),
                    aside.display()
                );
                let _ = std::fs::rename(&self.state_file, aside);
                None
            }
        }
    }

    /// Takes every complete inbox entry. Good ones become scenes (remembered for restarts,
    /// in arrival order); bad ones are moved to `rejected/` with their error. Never fails:
    /// a bad file must not stop the process.
    pub fn poll_inbox(&mut self, now: Instant) -> Vec<Scene> {
        let mut scenes = Vec::new();
        for entry in self.inbox.ready(now) {
            match self.take(&entry) {
                Ok(scene) => {
                    if let Err(e) = write_atomic(&self.state_file, scene.to_json_string().as_bytes()) {
                        tracing::error!(
                            "cannot save {}: {e} (a restart will not know this scene)",
                            self.state_file.display()
                        );
                    }
                    match self.inbox.accept(&entry) {
                        Ok(dest) => tracing::info!(
                            "scene `{}` ({}) from {} accepted, moved to {}",
                            scene.name,
                            scene.id(),
                            entry.display(),
                            dest.display()
                        ),
                        Err(e) => {
                            tracing::error!("{}: accepted but cannot be moved out of the inbox: {e}", entry.display())
                        }
                    }
                    scenes.push(scene);
                }
                Err(error) => {
                    tracing::error!("rejected: {error}");
                    if let Err(e) = self.inbox.reject(&entry, &error.to_string()) {
                        tracing::error!("{}: cannot move to rejected/: {e}", entry.display());
                    }
                }
            }
        }
        scenes
    }

    /// Turns one inbox entry (a scene file or a scene folder) into a scene that fits a message.
    pub fn take(&self, entry: &Path) -> Result<Scene, FileError> {
        let scene = if entry.is_dir() {
            convert_folder(
                entry,
                &self.library,
                &self.settings,
                &self.target_camera,
                &self.layout_camera,
                self.max_bytes,
            )?
        } else {
            read_scene_file(entry, self.max_bytes)?
        };
        fits_a_message(&scene).map_err(|e| e.in_file(entry))?;
        Ok(scene)
    }

    pub fn inbox_dir(&self) -> &Path {
        self.inbox.dir()
    }
}

/// Perception runs no build: it says so to every operator command.
pub fn control_reply(command: ControlCommand) -> (ControlOutcome, String) {
    (ControlOutcome::NotHandled, format!("perception ingests scenes and has no build to {command}"))
}

/// Checks that the scene fits the `cell/scene` message (64 primitives, 64 detections, …).
pub fn fits_a_message(scene: &Scene) -> Result<(), InputError> {
    let mut msg = copycell_messages::zeroed_box::<SceneMsg>();
    msg.fill(scene, scene.id())
        .map_err(|e| InputError::whole(format!("the scene does not fit a cell/scene message: {e}")))
}

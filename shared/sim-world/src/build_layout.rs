//! The operator between builds. Before a build, the people running a cell clear its build
//! area and lay the build's primitives out on the table, where the scene's layout says. A
//! simulated robot side does the same: it follows the build motion stores before its first
//! command (`state/build-scene.json`), and when that names a scene other than the one laid
//! out, and no primitive is held, the world is laid out afresh from it. A robot side that
//! restarts mid-build keeps its world file, whose scene id matches, and carries on.

use std::path::PathBuf;
use std::time::SystemTime;

use copycell_model::{ContentId, Scene};

use crate::world::World;

/// A scene laid out afresh.
#[derive(Clone, Debug, PartialEq)]
pub struct LaidOut {
    pub scene: ContentId,
    pub name: String,
    pub primitives: usize,
}

impl std::fmt::Display for LaidOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "a new build: the cell cleared, and the {} primitives of scene `{}` ({}) laid out",
            self.primitives, self.name, self.scene
        )
    }
}

#[derive(Debug)]
pub struct BuildLayout {
    path: PathBuf,
    /// The file's modification time and length when last read.
    seen: Option<(SystemTime, u64)>,
    /// The scene the file held when last read.
    stored: Option<Scene>,
}

impl BuildLayout {
    /// Follows the build scene stored at `path`.
    pub fn new(path: PathBuf) -> BuildLayout {
        BuildLayout { path, seen: None, stored: None }
    }

    /// Lays `world` out from the stored build's scene if that is not the scene on the table
    /// and nothing is held; what was laid out, if anything. The file is read again only when
    /// it changed; one that does not read is logged and leaves the world alone.
    pub fn follow(&mut self, world: &mut World) -> Option<LaidOut> {
        let meta = std::fs::metadata(&self.path).ok()?;
        let stamp = (meta.modified().ok()?, meta.len());
        if self.seen != Some(stamp) {
            self.seen = Some(stamp);
            self.stored = match std::fs::read_to_string(&self.path).map(|t| Scene::from_json_str(&t)) {
                Ok(Ok(scene)) => Some(scene),
                Ok(Err(e)) => {
                    tracing::error!("{}: {e}; the table stays as it is", self.path.display());
                    None
                }
                Err(e) => {
                    tracing::error!("{}: {e}; the table stays as it is", self.path.display());
                    None
                }
            };
        }
        let scene = self.stored.as_ref()?;
        let id = scene.id();
        if world.scene == Some(id) || world.held().is_some() {
            return None;
        }
        let arm = world.arm;
        *world = World { arm, ..World::laid_out(scene) };
        Some(LaidOut { scene: id, name: scene.name.clone(), primitives: world.prims.len() })
    }
}

//! The operator between builds. Before a build, the people running a cell clear its build
//! area and lay the build's primitives out on the table, where the scene's layout says. A
//! simulated robot side does the same: it follows the build motion stores before its first
//! command (`state/build-plan.json` and `state/build-scene.json`), and when that is a build
//! other than the one laid out, and no primitive is held, the world is laid out afresh from
//! its scene. A robot side that restarts mid-build keeps its world file, whose build id
//! matches, and carries on.

use std::time::SystemTime;

use copycell_config::{BuildStore, BuildStoreError};
use copycell_model::{ContentId, Scene};

use crate::world::World;

/// A build laid out afresh.
#[derive(Clone, Debug, PartialEq)]
pub struct LaidOut {
    pub build: ContentId,
    pub scene: ContentId,
    pub name: String,
    pub primitives: usize,
}

impl std::fmt::Display for LaidOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "a new build (plan {}): the cell cleared, and the {} primitives of scene `{}` ({}) laid out",
            self.build, self.primitives, self.name, self.scene
        )
    }
}

#[derive(Debug)]
pub struct BuildLayout {
    store: BuildStore,
    /// The plan file's modification time and length when last read (it is written last).
    seen: Option<(SystemTime, u64)>,
    /// The build the files held when last read whole: its plan id and scene.
    stored: Option<(ContentId, Scene)>,
}

impl BuildLayout {
    /// Follows the build stored in `store` (motion's).
    pub fn new(store: BuildStore) -> BuildLayout {
        BuildLayout { store, seen: None, stored: None }
    }

    /// Lays `world` out from the stored build's scene if that build is not the one on the
    /// table and nothing is held; what was laid out, if anything. The files are read again
    /// only when the plan changed; a pair that does not read, or whose plan is not for the
    /// scene beside it (mid-write), is logged and leaves the world alone.
    pub fn follow(&mut self, world: &mut World) -> Option<LaidOut> {
        let meta = std::fs::metadata(self.store.plan_file()).ok()?;
        let stamp = (meta.modified().ok()?, meta.len());
        if self.seen != Some(stamp) {
            self.seen = Some(stamp);
            self.stored = match self.store.read() {
                Ok((plan, scene)) => Some((plan.id(), scene)),
                Err(e) => {
                    if matches!(e, BuildStoreError::Mismatch { .. }) {
                        // A pair caught mid-write: read again next time.
                        self.seen = None;
                    }
                    tracing::warn!("{e}; the table stays as it is");
                    None
                }
            };
        }
        let (build, scene) = self.stored.as_ref()?;
        if world.build == Some(*build) || world.held().is_some() {
            return None;
        }
        let arm = world.arm;
        *world = World { arm, build: Some(*build), ..World::laid_out(scene) };
        Some(LaidOut { build: *build, scene: scene.id(), name: scene.name.clone(), primitives: world.prims.len() })
    }
}

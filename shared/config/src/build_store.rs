//! The build in progress, kept in `var/<prefix>/state/` (`build-scene.json`, then
//! `build-plan.json`): motion writes it before its first command, so that a cell started again
//! resumes it; the simulated robot sides lay their table out from it, and the supervisor's
//! build summary falls back on it. One reader for all of them, so that a pair caught
//! mid-write (a plan beside another build's scene) is refused alike everywhere.

use std::path::{Path, PathBuf};

use copycell_model::{Plan, Scene};

use crate::cell_config::state_files::{BUILD_PLAN, BUILD_SCENE};
use crate::durable::write_atomic;

/// Why the stored build does not read.
#[derive(Debug, thiserror::Error)]
pub enum BuildStoreError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {reason}", path.display())]
    Invalid { path: PathBuf, reason: String },
    #[error("{}: its plan is not for the scene beside it", path.display())]
    Mismatch { path: PathBuf },
}

impl BuildStoreError {
    /// Nothing is stored (yet): not an error to report.
    pub fn is_missing(&self) -> bool {
        matches!(self, BuildStoreError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    }
}

#[derive(Clone, Debug)]
pub struct BuildStore {
    plan: PathBuf,
    scene: PathBuf,
}

impl BuildStore {
    /// The build stored in `state_dir`.
    pub fn new(state_dir: &Path) -> BuildStore {
        BuildStore { plan: state_dir.join(BUILD_PLAN), scene: state_dir.join(BUILD_SCENE) }
    }

    /// The plan's file: written last, so its change marks a new build.
    pub fn plan_file(&self) -> &Path {
        &self.plan
    }

    /// Stores `plan` and its `scene`, each written whole; the scene first, so that a plan
    /// file is only ever beside its scene.
    pub fn save(&self, plan: &Plan, scene: &Scene) -> std::io::Result<()> {
        write_atomic(&self.scene, (scene.to_json_string() + "\n").as_bytes())?;
        write_atomic(&self.plan, (plan.to_json_string() + "\n").as_bytes())
    }

    /// The stored plan and scene, if both read back and the plan is for that scene.
    pub fn read(&self) -> Result<(Plan, Scene), BuildStoreError> {
        let plan = read(&self.plan, Plan::from_json_str)?;
        let scene = read(&self.scene, Scene::from_json_str)?;
        if plan.scene_id != Some(scene.id()) {
            return Err(BuildStoreError::Mismatch { path: self.plan.clone() });
        }
        Ok((plan, scene))
    }
}

fn read<T, E: std::fmt::Display>(path: &Path, parse: impl Fn(&str) -> Result<T, E>) -> Result<T, BuildStoreError> {
    let text = std::fs::read_to_string(path).map_err(|source| BuildStoreError::Io { path: path.into(), source })?;
    parse(&text).map_err(|e| BuildStoreError::Invalid { path: path.into(), reason: e.to_string() })
}

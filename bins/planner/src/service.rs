//! The planner process's logic, apart from its channels: plan each new scene once, drop a
//! search when a newer scene arrives, remember the last plan across restarts.
//!
//! `main.rs` wires this to `cell/scene`, `cell/plan` and `cell/control`; tests drive it
//! directly.

use std::path::PathBuf;

use copycell_config::CellConfig;
use copycell_config::durable::write_atomic;
use copycell_model::{ContentId, ControlCommand, ControlOutcome, Plan, PlanStatus, Scene};

use crate::plan_output::solve;
use crate::settings::Settings;

/// What became of one scene.
#[derive(Debug)]
pub enum Planned {
    /// A plan to publish (whatever its status).
    Plan(Plan),
    /// This scene was planned already; nothing to do.
    AlreadyPlanned,
    /// A newer scene arrived during the search, which was dropped.
    Cancelled,
}

pub struct Planner {
    settings: Settings,
    state_file: PathBuf,
    last_scene: Option<ContentId>,
}

impl Planner {
    pub fn new(config: &CellConfig) -> Planner {
        Planner {
            settings: Settings::from_config(config),
            state_file: config.state_dir().join("last-plan.json"),
            last_scene: None,
        }
    }

    pub fn with_settings(settings: Settings, state_file: PathBuf) -> Planner {
        Planner { settings, state_file, last_scene: None }
    }

    /// Plans `scene` unless it was the last one planned. `cancel` is polled during the search;
    /// a cancelled search gives no plan, since a partial search is not reproducible.
    pub fn handle(&mut self, scene: &Scene, cancel: &mut dyn FnMut() -> bool) -> Planned {
        let id = scene.id();
        if self.last_scene == Some(id) {
            return Planned::AlreadyPlanned;
        }
        tracing::info!(
            "planning scene `{}` ({id}): {} primitives, {} detections",
            scene.name,
            scene.layout.len(),
            scene.target.len()
        );
        let mut cancelled = false;
        let mut poll = || {
            cancelled = cancelled || cancel();
            cancelled
        };
        let plan = match solve(scene, &self.settings, &mut poll) {
            Ok((plan, _)) => plan,
            Err(e) => {
                tracing::error!("scene `{}` ({id}) cannot be planned: {e}", scene.name);
                failed_plan(id, &self.settings)
            }
        };
        if cancelled {
            return Planned::Cancelled;
        }
        self.last_scene = Some(id);
        let mut text = plan.to_json_string();
        text.push('\n');
        if let Err(e) = write_atomic(&self.state_file, text.as_bytes()) {
            tracing::error!("{}: cannot write: {e}", self.state_file.display());
        }
        Planned::Plan(plan)
    }
}

/// The plan of a scene the planner refuses (a primitive the gripper cannot hold, say).
fn failed_plan(scene: ContentId, settings: &Settings) -> Plan {
    Plan {
        scene_id: Some(scene),
        status: PlanStatus::Failed,
        reward: 0.0,
        rollouts: 0,
        elapsed_ms: 0.0,
        seed: settings.planner.seed,
        steps: Vec::new(),
        unmatched_detections: Vec::new(),
    }
}

/// The planner's answer to operator commands: it has no build to act on.
pub fn control_reply(command: ControlCommand) -> (ControlOutcome, String) {
    (ControlOutcome::NotHandled, format!("the planner plans scenes and has no build to {command}"))
}

//! How a search runs: the `[planner]` and `[gripper]` sections of `cell.toml`, with the CLI's
//! overrides. The same scene, settings and seed give the same plan.

use std::time::Duration;

use copycell_config::{CellConfig, PlannerSection};
pub use copycell_config::{Reward, Search};
use copycell_geometry::Gripper;

/// How the position QP is posed and solved (the benchmark compares all three).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpForm {
    /// One problem per horizontal axis and per connected group of primitives (z follows from
    /// the supports, and x and y never share a constraint), each solved exactly by the dual
    /// active-set method of [`crate::active_set`].
    Decoupled,
    /// The same decoupled problems, each solved by clarabel.
    DecoupledClarabel,
    /// The paper's form: one problem over every x, y and z, solved by clarabel.
    Coupled,
}

impl QpForm {
    pub fn parse(text: &str) -> Option<QpForm> {
        match text {
            "decoupled" => Some(QpForm::Decoupled),
            "decoupled-clarabel" => Some(QpForm::DecoupledClarabel),
            "coupled" => Some(QpForm::Coupled),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub seed: u64,
    /// The rollout budget.
    pub max_rollouts: u64,
    /// A wall-clock limit for interactive use only: a plan made under one is not reproducible.
    pub time_limit: Option<Duration>,
    pub search: Search,
    pub reward: Reward,
    /// Favour operators on detected primitives, whenever there are any.
    pub guided: bool,
    pub penetration_removal: bool,
    pub stability_margin_m: f64,
    pub min_contact_m: f64,
    pub friction: f64,
    pub check_prefixes: bool,
    pub gripper_clearance: bool,
    pub max_tilt_deg: f64,
    pub patience_rollouts: u64,
    pub gripper: Gripper,
    pub qp: QpForm,
}

impl Default for Settings {
    fn default() -> Self {
        Settings::from_sections(&PlannerSection::default(), &Gripper::default())
    }
}

impl Settings {
    pub fn from_sections(p: &PlannerSection, gripper: &Gripper) -> Settings {
        Settings {
            seed: p.seed,
            max_rollouts: p.max_rollouts,
            time_limit: None,
            search: p.search,
            reward: p.reward,
            guided: p.guided,
            penetration_removal: p.penetration_removal,
            stability_margin_m: p.stability_margin_m,
            min_contact_m: p.min_contact_m,
            friction: p.friction,
            check_prefixes: p.check_prefixes,
            gripper_clearance: p.gripper_clearance,
            max_tilt_deg: p.max_tilt_deg,
            patience_rollouts: p.patience_rollouts,
            gripper: *gripper,
            qp: QpForm::Decoupled,
        }
    }

    pub fn from_config(config: &CellConfig) -> Settings {
        Settings::from_sections(&config.planner, &config.gripper)
    }

    /// The paper's method as published: none of the three additions for real builds.
    pub fn paper(&self) -> Settings {
        Settings { stability_margin_m: 0.0, check_prefixes: false, gripper_clearance: false, ..self.clone() }
    }
}

//! How a search runs: the `[planner]` and `[gripper]` sections of `cell.toml`, with the CLI's
//! overrides. The same scene, settings and seed give the same plan.

use std::time::Duration;

use copycell_config::CellConfig;
pub use copycell_config::{PlannerSection, Reward, Search};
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
    /// `[planner]` of `cell.toml`: seed, rollout budget, search, reward and the safety rules.
    pub planner: PlannerSection,
    /// `[gripper]`: the fingers that must stay clear of what is built.
    pub gripper: Gripper,
    /// A wall-clock limit for interactive use only: a plan made under one is not reproducible.
    pub time_limit: Option<Duration>,
    pub qp: QpForm,
}

impl Default for Settings {
    fn default() -> Self {
        Settings::from_sections(&PlannerSection::default(), &Gripper::default())
    }
}

impl Settings {
    pub fn from_sections(planner: &PlannerSection, gripper: &Gripper) -> Settings {
        Settings { planner: planner.clone(), gripper: *gripper, time_limit: None, qp: QpForm::Decoupled }
    }

    pub fn from_config(config: &CellConfig) -> Settings {
        Settings::from_sections(&config.planner, &config.gripper)
    }

    /// These settings with `[planner]` changed by `change`.
    pub fn with(&self, change: impl FnOnce(&mut PlannerSection)) -> Settings {
        let mut s = self.clone();
        change(&mut s.planner);
        s
    }

    /// These settings with another seed.
    pub fn seeded(&self, seed: u64) -> Settings {
        self.with(|p| p.seed = seed)
    }

    /// The paper's method as published: none of the three additions for real builds.
    pub fn paper(&self) -> Settings {
        self.with(|p| {
            p.stability_margin_m = 0.0;
            p.check_prefixes = false;
            p.gripper_clearance = false;
        })
    }
}

//! An independent check of a finished plan against its scene: every primitive used once,
//! heights that follow from the supports, nothing interpenetrating, the fingers clear of what
//! is built, and every intermediate structure standing. The benchmark counts a plan as a
//! success only if it passes; motion can run it on any plan it receives.

use copycell_model::{Name, Operator, Plan, Scene};
use nalgebra::Vector3;

use crate::positions::{Placement, separations};
use crate::problem::Problem;
use crate::settings::Settings;
use crate::stability::{self, Stability};
use crate::strips::{Action, State, Support};
use copycell_geometry::Axis;

/// Why a plan is not buildable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Flaw {
    #[error("the scene: {0}")]
    Scene(String),
    #[error("steps[{step}]: `{id}` is not a layout primitive")]
    Unknown { step: usize, id: Name },
    #[error("steps[{step}]: `{id}` is placed a second time")]
    Twice { step: usize, id: Name },
    #[error("steps[{step}]: support `{id}` is not placed yet")]
    Unsupported { step: usize, id: Name },
    #[error("steps[{step}]: {operator:?} cannot rest on {count} supports")]
    Supports { step: usize, operator: Operator, count: usize },
    #[error("the layout primitive `{0}` is never placed")]
    Unused(Name),
    #[error("steps[{step}]: `{id}` is at z = {z:.4} m, but its supports put it at {expected:.4} m")]
    Height { step: usize, id: Name, z: f64, expected: f64 },
    #[error("`{a}` and `{b}` interpenetrate, or the fingers holding one touch the other")]
    Collision { a: Name, b: Name },
    #[error("the structure of the first {0} steps falls")]
    Falls(usize),
}

/// Checks `plan` against `scene`. A failed plan (no steps) passes trivially.
pub fn verify(scene: &Scene, plan: &Plan, settings: &Settings) -> Result<(), Flaw> {
    if plan.steps.is_empty() {
        return Ok(());
    }
    let problem = Problem::new(scene, settings).map_err(|e| Flaw::Scene(e.to_string()))?;
    let (state, centers) = replay(&problem, plan, true)?;
    if let Some(p) = problem.prims.iter().enumerate().find(|(i, _)| !state.is_placed(*i as u8)) {
        return Err(Flaw::Unused(p.1.id));
    }
    let placement = Placement { centers, order: (0..plan.steps.len()).collect(), solves: 0 };
    if let Some(sep) = separations(&problem, settings, &state, &placement).first() {
        let d = sep.options[0].1;
        return Err(Flaw::Collision { a: problem.prims[d.i as usize].id, b: problem.prims[d.j as usize].id });
    }
    match stability::check(
        &problem,
        &state,
        &placement,
        settings.planner.friction,
        settings.planner.stability_margin_m,
        settings.planner.check_prefixes,
    ) {
        Stability::Stands => Ok(()),
        Stability::Falls { steps } => Err(Flaw::Falls(steps)),
    }
}

/// The STRIPS state the plan's steps build, and each primitive's planned centre; with
/// `heights`, each step's height must follow from its supports.
fn replay(problem: &Problem, plan: &Plan, heights: bool) -> Result<(State, Vec<Vector3<f64>>), Flaw> {
    let index = |id: &Name| problem.prims.iter().position(|p| p.id == *id).map(|i| i as u8);
    let mut state = State::new();
    let mut centers = vec![Vector3::zeros(); problem.n()];
    for (step, s) in plan.steps.iter().enumerate() {
        let prim = index(&s.object).ok_or(Flaw::Unknown { step, id: s.object })?;
        if state.is_placed(prim) {
            return Err(Flaw::Twice { step, id: s.object });
        }
        let mut supports = Vec::new();
        for id in &s.supports {
            let b = index(id).filter(|&b| state.is_placed(b)).ok_or(Flaw::Unsupported { step, id: *id })?;
            supports.push(b);
        }
        let support = match (s.operator, supports.as_slice()) {
            (Operator::PutOnTable, []) => Support::Table,
            (Operator::PutOn, [b]) => Support::On(*b),
            (Operator::PutOnAlongX, [l, h]) => Support::Along { axis: Axis::X, low: *l, high: *h },
            (Operator::PutOnAlongY, [l, h]) => Support::Along { axis: Axis::Y, low: *l, high: *h },
            (operator, list) => return Err(Flaw::Supports { step, operator, count: list.len() }),
        };
        let action = Action { prim, target: None, rotated: s.rotated, support };
        let expected = state.height_of(problem, &action);
        let z = s.place.position().z;
        if heights && (z - expected).abs() > 1e-6 {
            return Err(Flaw::Height { step, id: s.object, z, expected });
        }
        state.apply(problem, action);
        centers[prim as usize] = s.place.position();
    }
    Ok((state, centers))
}

/// Whether the structure built for `plan` stands, its primitives at `centres` (the plan's
/// frame, in step order) rather than where the plan put them: the same exact static check,
/// of the finished structure only, with no stability margin (what was built either stands or
/// falls). The supports are the plan's; the heights are not checked.
pub fn built_stands(scene: &Scene, plan: &Plan, centres: &[Vector3<f64>], settings: &Settings) -> Result<(), Flaw> {
    if centres.len() != plan.steps.len() {
        return Err(Flaw::Scene(format!("{} built centres for {} steps", centres.len(), plan.steps.len())));
    }
    let problem = Problem::new(scene, settings).map_err(|e| Flaw::Scene(e.to_string()))?;
    let (state, mut centers) = replay(&problem, plan, false)?;
    for (step, c) in state.steps.iter().zip(centres) {
        centers[step.prim as usize] = *c;
    }
    let placement = Placement { centers, order: (0..plan.steps.len()).collect(), solves: 0 };
    match stability::check(&problem, &state, &placement, settings.planner.friction, 0.0, false) {
        Stability::Stands => Ok(()),
        Stability::Falls { steps } => Err(Flaw::Falls(steps)),
    }
}

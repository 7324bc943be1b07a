//! Turning the search's best candidate into an `assembly-plan/1`.

use copycell_geometry::Orientation;
use copycell_model::{Operator, Plan, PlanStatus, Pose, Scene, Step, Supports};

use crate::evidence;
use crate::problem::{Problem, ProblemError};
use crate::search::{Candidate, Outcome, search};
use crate::settings::Settings;
use crate::strips::Support;
use copycell_geometry::Axis;

/// Plans `scene`: the whole method, from a validated scene to a plan. `cancel` is polled
/// between rollouts (a cancelled search returns the best plan so far).
pub fn solve(
    scene: &Scene,
    settings: &Settings,
    cancel: &mut dyn FnMut() -> bool,
) -> Result<(Plan, Outcome), ProblemError> {
    let started = std::time::Instant::now();
    let problem = Problem::new(scene, settings)?;
    let mut outcome = search(&problem, settings, cancel);
    // The time to plan includes reading the scene into a problem (its hiding spots).
    outcome.elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    let plan = to_plan(&problem, settings, &outcome);
    Ok((plan, outcome))
}

pub fn to_plan(problem: &Problem, settings: &Settings, outcome: &Outcome) -> Plan {
    let mut plan = Plan {
        scene_id: Some(problem.scene_id),
        status: PlanStatus::Failed,
        reward: 0.0,
        rollouts: outcome.stats.rollouts,
        elapsed_ms: outcome.elapsed_ms,
        seed: settings.planner.seed,
        steps: Vec::new(),
        unmatched_detections: Vec::new(),
    };
    let mut unmatched: Vec<usize> = problem.outliers.clone();
    match &outcome.best {
        None => unmatched.extend(problem.targets.iter().map(|t| t.index)),
        Some(best) => {
            plan.steps = steps(problem, best);
            plan.reward = best.matches.reward(settings.planner.reward);
            let all = best.matches.count() == problem.targets.len();
            plan.status = if all && problem.outliers.is_empty() { PlanStatus::Solved } else { PlanStatus::Partial };
            for (t, m) in best.matches.by_target.iter().enumerate() {
                if m.is_none() {
                    unmatched.push(problem.targets[t].index);
                }
            }
        }
    }
    unmatched.sort_unstable();
    plan.unmatched_detections = unmatched;
    plan
}

fn steps(problem: &Problem, best: &Candidate) -> Vec<Step> {
    let id = |p: u8| problem.prims[p as usize].id;
    let visible = evidence::visible_fractions(problem, &best.state, &best.placement);
    best.state
        .steps
        .iter()
        .map(|a| {
            let prim = &problem.prims[a.prim as usize];
            let (operator, supports): (Operator, Supports) = match a.support {
                Support::Table => (Operator::PutOnTable, Supports::new()),
                Support::On(b) => (Operator::PutOn, [id(b)].into_iter().collect()),
                Support::Along { axis, low, high } => (
                    match axis {
                        Axis::X => Operator::PutOnAlongX,
                        Axis::Y => Operator::PutOnAlongY,
                    },
                    [id(low), id(high)].into_iter().collect(),
                ),
            };
            let matched = a.target.filter(|&t| best.matches.by_target[t as usize] == Some(a.prim));
            Step {
                object: prim.id,
                type_name: problem.types[prim.ty].name,
                operator,
                supports,
                rotated: a.rotated,
                detection: matched.map(|t| problem.targets[t as usize].index),
                pick: prim.pick,
                place: Pose::new(
                    best.placement.centers[a.prim as usize],
                    Orientation { rotated: a.rotated }.quaternion(),
                ),
                visible_fraction: if matched.is_none() { visible[a.prim as usize] } else { None },
            }
        })
        .collect()
}

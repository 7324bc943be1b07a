//! Copy fidelity: how much of the original structure a plan reproduces, measured against a
//! synthesised scene's ground truth. A plan can match every detection (reward 1) and still put
//! a hidden primitive anywhere the constraints allow; fidelity counts the primitives the plan
//! places where they really stood.
//!
//! A truth primitive is *recovered* when a plan step of the same type, turned the same way
//! (unless the type is square in plan view), places its box centre within [`TOLERANCE_M`] of
//! the true one, one step per truth primitive at most. The largest
//! such one-to-one assignment is found exactly (augmenting paths; N ≤ 64).

use copycell_model::Plan;

use crate::plan_output::to_plan;
use crate::positions::{Rigour, place_as};
use crate::problem::Problem;
use crate::reward::Matches;
use crate::search::{Candidate, OffCentre, Outcome, Stats, StopReason, fitted, in_build_order};
use crate::settings::Settings;
use crate::synth::{Source, Synthesized, truth_build};

/// How close a placed primitive must be to its true position to count (m).
pub const TOLERANCE_M: f64 = 0.02;

/// What a plan recovers of a ground truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fidelity {
    /// Truth primitives recovered, of all of them.
    pub recovered: usize,
    pub total: usize,
    /// The same, over the primitives no detection came from: hidden from the camera, or (a
    /// few, `SynthSettings::miss_rate`) missed by the detector though in view.
    pub hidden_recovered: usize,
    pub hidden_total: usize,
}

impl Fidelity {
    /// The fraction of the truth recovered (1 for an empty truth).
    pub fn copy(&self) -> f64 {
        if self.total == 0 { 1.0 } else { self.recovered as f64 / self.total as f64 }
    }
}

/// What `plan` recovers of `synth`'s truth, within `tolerance_m`.
pub fn fidelity(synth: &Synthesized, plan: &Plan, tolerance_m: f64) -> Fidelity {
    let truth = &synth.truth.prims;
    // A primitive square in plan view is the same turned by 90°; any other is not.
    let square = |t: &crate::synth::TruthPrim| {
        synth.scene.library.get(t.type_name.as_str()).is_some_and(|ty| (ty.size.x - ty.size.y).abs() < 1e-9)
    };
    // Truth index → the plan steps that would count for it.
    let candidates: Vec<Vec<usize>> = truth
        .iter()
        .map(|t| {
            plan.steps
                .iter()
                .enumerate()
                .filter(|(_, s)| {
                    s.type_name == t.type_name
                        && (s.rotated == t.rotated || square(t))
                        && (s.place.position() - t.center).norm() <= tolerance_m
                })
                .map(|(k, _)| k)
                .collect()
        })
        .collect();
    let mut owner: Vec<Option<usize>> = vec![None; plan.steps.len()];
    for t in 0..truth.len() {
        let mut visited = vec![false; plan.steps.len()];
        augment(t, &candidates, &mut owner, &mut visited);
    }
    let seen: Vec<bool> = (0..truth.len())
        .map(|t| synth.sources.iter().any(|s| matches!(s, Source::Seen(i) | Source::Outlier(i) if *i == t)))
        .collect();
    let recovered: Vec<usize> = owner.iter().flatten().copied().collect();
    Fidelity {
        recovered: recovered.len(),
        total: truth.len(),
        hidden_recovered: recovered.iter().filter(|&&t| !seen[t]).count(),
        hidden_total: seen.iter().filter(|s| !**s).count(),
    }
}

/// Kuhn's augmenting path from truth primitive `t`: gives it a step, moving others along.
fn augment(t: usize, candidates: &[Vec<usize>], owner: &mut [Option<usize>], visited: &mut [bool]) -> bool {
    for &step in &candidates[t] {
        if visited[step] {
            continue;
        }
        visited[step] = true;
        if owner[step].is_none_or(|other| augment(other, candidates, owner, visited)) {
            owner[step] = Some(t);
            return true;
        }
    }
    false
}

/// The plan this planner would make had its search found the true build: the synthesiser's
/// own operators, placed by the planner's QP (inferred primitives pulled towards its
/// estimates, as in any candidate), neither filtered nor checked for stability. Its fidelity
/// is the reference ceiling for the planner's on the scene: what a perfect search would copy.
/// Another build may now and then recover a little more, where the QP's pull on a hidden
/// primitive happens to land it nearer the truth. `None` if the QP cannot place it.
pub fn true_build_plan(synth: &Synthesized, settings: &Settings) -> Option<Plan> {
    true_build(synth, settings).map(|(plan, _)| plan)
}

/// [`true_build_plan`], and the true build as a candidate, judged and fitted as the
/// search's are: what the planner's own ranking says of it ([`crate::search::ranks_above`]).
pub fn true_build(synth: &Synthesized, settings: &Settings) -> Option<(Plan, Candidate)> {
    let problem = Problem::new(&synth.scene, settings).ok()?;
    let state = truth_build(synth, &problem);
    let placement = place_as(&problem, settings, &state, Rigour::Paper).ok()?;
    let (state, placement) = in_build_order(&problem, &state, placement);
    let matches = Matches::of(&problem, &state, &placement);
    let off_centre = OffCentre::of(&state, &placement);
    let best = fitted(&problem, settings, Candidate::judged(&problem, settings, state, placement, matches, off_centre));
    let outcome =
        Outcome { best: Some(best.clone()), stats: Stats::default(), stop: StopReason::Matched, elapsed_ms: 0.0 };
    Some((to_plan(&problem, settings, &outcome), best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan_output::solve;
    use crate::settings::Settings;
    use crate::suite;

    #[test]
    fn the_truth_itself_is_recovered_whole_and_a_moved_primitive_is_not() {
        let scene = &suite::paper_structures()[0];
        let (mut plan, _) = solve(&scene.synth.scene, &Settings::default(), &mut || false).unwrap();
        // The plan's own places, moved onto the truth: every primitive recovered.
        let mut used = vec![false; plan.steps.len()];
        for t in &scene.synth.truth.prims {
            let k = (0..plan.steps.len())
                .filter(|&k| !used[k] && plan.steps[k].type_name == t.type_name)
                .min_by(|&a, &b| {
                    let d = |k: usize| (plan.steps[k].place.position() - t.center).norm();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            used[k] = true;
            plan.steps[k].place.0.translation.vector = t.center;
        }
        let f = fidelity(&scene.synth, &plan, TOLERANCE_M);
        assert_eq!((f.recovered, f.total), (scene.synth.truth.prims.len(), scene.synth.truth.prims.len()));
        assert_eq!(f.hidden_recovered, f.hidden_total);
        // One moved 3 cm is lost; at 5 cm tolerance it counts again.
        plan.steps[0].place.0.translation.vector.x += 0.03;
        assert_eq!(fidelity(&scene.synth, &plan, TOLERANCE_M).recovered, f.total - 1);
        assert_eq!(fidelity(&scene.synth, &plan, 0.05).recovered, f.total);
    }

    #[test]
    fn the_assignment_is_one_to_one_and_the_largest() {
        // Two truth primitives, two steps: step 0 near both, step 1 near the first only. A
        // greedy assignment of step 0 to the first loses the second; the exact one keeps both.
        let candidates = vec![vec![0, 1], vec![0]];
        let mut owner = vec![None; 2];
        for t in 0..2 {
            augment(t, &candidates, &mut owner, &mut [false; 2]);
        }
        assert_eq!(owner, vec![Some(1), Some(0)]);
    }

    #[test]
    fn the_true_build_recovers_every_detected_primitive_and_the_hidden_ones_under_them() {
        // C: the rear arch is hidden, its legs under the deck; placed by the planner's own
        // QP the true build recovers all of it, detected and hidden.
        let c = &suite::paper_structures()[2];
        let (plan, truth) = true_build(&c.synth, &Settings::default()).unwrap();
        let f = fidelity(&c.synth, &plan, TOLERANCE_M);
        assert_eq!(plan.steps.len(), c.synth.truth.prims.len());
        // As a candidate it matches every detection and contradicts nothing; the ranking
        // puts nothing above itself.
        assert_eq!((truth.matches.count(), truth.contradictions), (c.synth.scene.target.len(), 0));
        assert!(!crate::search::ranks_above(&truth, &truth));
        assert!(f.hidden_total > 0);
        assert_eq!((f.recovered, f.hidden_recovered), (f.total, f.hidden_total), "{f:?}");
    }
}

//! The reward of a candidate: how many detections its primitives match (the paper's Eq. 3),
//! less what its contradictions of the image cost ([`crate::evidence`]).

use crate::positions::Placement;
use crate::problem::Problem;
use crate::settings::Reward;
use crate::strips::State;

/// Which targets a placed structure matches.
#[derive(Clone, Debug, PartialEq)]
pub struct Matches {
    /// For each target, the primitive that matches it within `epsilon_m`.
    pub by_target: Vec<Option<u8>>,
    /// The sum of the squared distances of the matched primitives from their detections
    /// (m²): how closely the structure explains what was seen.
    pub residual_m2: f64,
}

impl Matches {
    pub fn of(problem: &Problem, state: &State, placement: &Placement) -> Matches {
        let mut by_target = vec![None; problem.targets.len()];
        let mut residual_m2 = 0.0;
        for step in &state.steps {
            if let Some(t) = step.target {
                let d = (placement.centers[step.prim as usize] - problem.targets[t as usize].position).norm();
                if d <= problem.epsilon_m {
                    by_target[t as usize] = Some(step.prim);
                    residual_m2 += d * d;
                }
            }
        }
        Matches { by_target, residual_m2 }
    }

    pub fn count(&self) -> usize {
        self.by_target.iter().filter(|m| m.is_some()).count()
    }

    /// Dense: the fraction of targets matched. Sparse: 1 only when all are. A scene with no
    /// target is matched by any valid structure.
    pub fn reward(&self, kind: Reward) -> f64 {
        let total = self.by_target.len();
        if total == 0 {
            return 1.0;
        }
        match kind {
            Reward::Dense => self.count() as f64 / total as f64,
            Reward::Sparse => {
                if self.count() == total {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }

    /// [`Matches::reward`] with `contradictions` of the image, each costing `penalty` matched
    /// detections (dense; at least 0), or any of them the whole reward (sparse, unless the
    /// penalty is 0). A scene with no target counts as one detection.
    pub fn reward_with(&self, kind: Reward, contradictions: usize, penalty: f64) -> f64 {
        let cost = penalty * contradictions as f64;
        match kind {
            Reward::Dense => {
                let total = self.by_target.len().max(1) as f64;
                let matched = if self.by_target.is_empty() { 1.0 } else { self.count() as f64 };
                ((matched - cost) / total).max(0.0)
            }
            Reward::Sparse => {
                if cost > 0.0 {
                    0.0
                } else {
                    self.reward(kind)
                }
            }
        }
    }
}

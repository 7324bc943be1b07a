//! RRT-Connect in joint space (Kuffner and LaValle, 2000), then shortcutting: the transfers
//! between a pick and a place. Two trees grow, from the start and from the goal, towards
//! random configurations and towards each other, until they meet; the path found is then
//! shortened by joining random pairs of its points directly where that stays free.
//!
//! Everything random comes from one generator seeded by the caller, and the search is
//! counted in iterations, never timed, so the same query gives the same path.

use copycell_kinematics::Joints;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use crate::limits::Limits;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RrtSettings {
    /// The longest step a tree grows by (rad, Euclidean in joint space).
    pub max_step: f64,
    /// Edges are checked at configurations at most this far apart, per joint (rad).
    pub resolution: f64,
    pub max_iterations: usize,
    pub shortcut_rounds: usize,
    /// Random samples stay within this much of the start's and goal's range, per joint (rad),
    /// and within the joint limits: a transfer never needs to wind a joint a whole turn.
    pub sample_margin: f64,
}

impl Default for RrtSettings {
    fn default() -> Self {
        RrtSettings { max_step: 0.3, resolution: 0.02, max_iterations: 20_000, shortcut_rounds: 80, sample_margin: 1.5 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RrtError {
    #[error("the start configuration is not free")]
    StartBlocked,
    #[error("the goal configuration is not free")]
    GoalBlocked,
    #[error("no path found in {0} iterations")]
    NoPath(usize),
}

/// Whether the straight joint-space edge from `a` to `b` is free, checked every
/// `resolution` (the ends included).
pub fn edge_free(a: &Joints, b: &Joints, resolution: f64, free: &mut dyn FnMut(&Joints) -> bool) -> bool {
    let steps = ((b - a).amax() / resolution).ceil().max(1.0) as usize;
    (0..=steps).all(|i| free(&(a + (b - a) * (i as f64 / steps as f64))))
}

struct Tree {
    nodes: Vec<Joints>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: Joints) -> Tree {
        Tree { nodes: vec![root], parent: vec![0] }
    }

    fn nearest(&self, q: &Joints) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = (n - q).norm_squared();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    fn push(&mut self, q: Joints, parent: usize) -> usize {
        self.nodes.push(q);
        self.parent.push(parent);
        self.nodes.len() - 1
    }

    /// The configurations from the root to node `i`.
    fn branch(&self, mut i: usize) -> Vec<Joints> {
        let mut out = vec![self.nodes[i]];
        while i != 0 {
            i = self.parent[i];
            out.push(self.nodes[i]);
        }
        out.reverse();
        out
    }
}

enum Grown {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

/// A free joint path from `start` to `goal` (both included), or why there is none.
pub fn plan(
    start: &Joints,
    goal: &Joints,
    limits: &Limits,
    settings: &RrtSettings,
    seed: u64,
    free: &mut dyn FnMut(&Joints) -> bool,
) -> Result<Vec<Joints>, RrtError> {
    if !limits.contains(start) || !free(start) {
        return Err(RrtError::StartBlocked);
    }
    if !limits.contains(goal) || !free(goal) {
        return Err(RrtError::GoalBlocked);
    }
    let mut rng = SmallRng::seed_from_u64(seed);
    if edge_free(start, goal, settings.resolution, free) {
        return Ok(vec![*start, *goal]);
    }
    let lo = Joints::from_fn(|j, _| (start[j].min(goal[j]) - settings.sample_margin).max(limits.position_min[j]));
    let hi = Joints::from_fn(|j, _| (start[j].max(goal[j]) + settings.sample_margin).min(limits.position_max[j]));
    let mut trees = [Tree::new(*start), Tree::new(*goal)];
    for iteration in 0..settings.max_iterations {
        let sample = Joints::from_fn(|j, _| rng.random_range(lo[j]..=hi[j]));
        let (grow, other) = if iteration % 2 == 0 { (0, 1) } else { (1, 0) };
        let (Grown::Advanced(new) | Grown::Reached(new)) = extend(&mut trees[grow], &sample, settings, free) else {
            continue;
        };
        let target = trees[grow].nodes[new];
        // Greedily connect the other tree to the new node.
        loop {
            match extend(&mut trees[other], &target, settings, free) {
                Grown::Reached(met) => {
                    let (a, b) = if grow == 0 { (new, met) } else { (met, new) };
                    let mut path = trees[0].branch(a);
                    let mut back = trees[1].branch(b);
                    back.reverse();
                    path.extend(back.into_iter().skip(1));
                    return Ok(shortcut(path, settings, &mut rng, free));
                }
                Grown::Advanced(_) => continue,
                Grown::Trapped => break,
            }
        }
    }
    Err(RrtError::NoPath(settings.max_iterations))
}

/// Grows `tree` one step from its node nearest `towards`.
fn extend(tree: &mut Tree, towards: &Joints, settings: &RrtSettings, free: &mut dyn FnMut(&Joints) -> bool) -> Grown {
    let near = tree.nearest(towards);
    let from = tree.nodes[near];
    let gap = towards - from;
    let distance = gap.norm();
    let (to, reached) = if distance <= settings.max_step {
        (*towards, true)
    } else {
        (from + gap * (settings.max_step / distance), false)
    };
    if !edge_free(&from, &to, settings.resolution, free) {
        return Grown::Trapped;
    }
    let i = tree.push(to, near);
    if reached { Grown::Reached(i) } else { Grown::Advanced(i) }
}

/// Joins random pairs of the path's points directly where the edge is free.
fn shortcut(
    mut path: Vec<Joints>,
    settings: &RrtSettings,
    rng: &mut SmallRng,
    free: &mut dyn FnMut(&Joints) -> bool,
) -> Vec<Joints> {
    for _ in 0..settings.shortcut_rounds {
        if path.len() < 3 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if edge_free(&path[i], &path[j], settings.resolution, free) {
            path.drain(i + 1..j);
        }
    }
    path
}

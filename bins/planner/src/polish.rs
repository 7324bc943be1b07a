//! Local moves on a finished build's inferred primitives, for the search's polish.
//!
//! The search stops at the first build that explains the image, and the rollout that found
//! it chose its hidden primitives' types and yaws at random among those that fit.
//! Often a neighbouring build explains the image as well and is tidier
//! ([`crate::search::untidiness`]): a hidden plate turned the other way sits centred under
//! what it carries instead of pushed aside by a neighbour; a hidden cube and a hidden brick
//! swapped give a detection the height it was seen at. These moves list
//! such neighbours; the search places and scores them as it does its rollouts, and keeps one
//! only if it beats the best.

use crate::problem::Problem;
use crate::strips::{Action, Rules, State, Support};

/// One local change to a complete build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Move {
    /// Turn inferred primitive `prim` a quarter turn (its `rotated` flag).
    Turn { prim: u8 },
    /// Swap two inferred primitives of different types: each takes the other's place in
    /// the build and carries what the other carried.
    Exchange { a: u8, b: u8 },
}

/// Every move on `state`'s inferred primitives, in a fixed order: turns first (they keep
/// every height), then exchanges.
pub fn moves(problem: &Problem, state: &State) -> Vec<Move> {
    let inferred: Vec<&Action> = state.steps.iter().filter(|a| a.target.is_none()).collect();
    let square = |a: &Action| problem.types[problem.prims[a.prim as usize].ty].square;
    let mut out: Vec<Move> = inferred.iter().filter(|a| !square(a)).map(|a| Move::Turn { prim: a.prim }).collect();
    for (i, x) in inferred.iter().enumerate() {
        for y in &inferred[i + 1..] {
            if problem.prims[x.prim as usize].ty != problem.prims[y.prim as usize].ty {
                out.push(Move::Exchange { a: x.prim, b: y.prim });
            }
        }
    }
    out
}

/// `state` with `mv` made, if the changed build passes the operator filter step by step, in
/// the same order.
pub fn apply(problem: &Problem, rules: &Rules, state: &State, mv: Move) -> Option<State> {
    let swap = |p: u8| match mv {
        Move::Exchange { a, b } if p == a => b,
        Move::Exchange { a, b } if p == b => a,
        _ => p,
    };
    let changed = state.steps.iter().map(|step| {
        let support = match step.support {
            Support::Table => Support::Table,
            Support::On(b) => Support::On(swap(b)),
            Support::Along { axis, low, high } => Support::Along { axis, low: swap(low), high: swap(high) },
        };
        let rotated = step.rotated != matches!(mv, Move::Turn { prim } if prim == step.prim);
        Action { prim: swap(step.prim), rotated, support, ..*step }
    });
    let mut next = State::new();
    for action in changed {
        if !next.admissible(problem, rules, &action) {
            return None;
        }
        next.apply(problem, action);
    }
    Some(next)
}

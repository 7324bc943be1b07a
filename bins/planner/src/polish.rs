//! Local moves on a finished build, for the search's polish.
//!
//! The search stops at the first build that explains the image, and the rollout that found
//! it chose its hidden primitives' types and yaws, and everyone's supports, at random among
//! those that fit. Often a neighbouring build explains the image as well and is tidier
//! ([`crate::search::untidiness`]): a hidden plate turned the other way sits centred under
//! what it carries instead of pushed aside by a neighbour; a hidden cube and a hidden brick
//! swapped give a detection the height it was seen at; a detected plate resting off the end
//! of one detected plate bridges two of them; a cube matched to a false positive, swapped
//! with the hidden brick under a column, gives the column the height at which a detection
//! left out takes the brick above ([`claim`]); a hidden column of a cube, a brick and two
//! plates under a detection stands as tall in any order, and the mask tells which order it
//! is; a hidden pillar under a plate stands as tall as two hidden bricks. These moves list
//! such neighbours; the search places and scores them as it does its rollouts, and keeps one
//! only if it beats the best. Optionally ([`Reach::RelocateLeaves`]) a hidden primitive that
//! carries nothing may also move to any other support, at any height, turned either way: the
//! rollout that placed it put it where no detection needed it, often on the table, where the
//! mask shows it bridging two detected primitives or standing beside one.

use copycell_geometry::Axis;

use crate::positions::Placement;
use crate::problem::Problem;
use crate::strips::{Action, Rules, State, Support};

/// Supports whose tops differ by less than this give the same height (m): the operator
/// filter's own tolerance for a bridge's two legs.
const SAME_HEIGHT_M: f64 = 1e-9;

/// The most primitives one [`Move::Reorder`] restacks.
pub const MAX_COLUMN: usize = 5;

/// One local change to a complete build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Move {
    /// Turn inferred primitive `prim` a quarter turn (its `rotated` flag).
    Turn { prim: u8 },
    /// Swap two primitives of different types, one of them at least inferred: each takes
    /// the other's place in the build and carries what the other carried (a detection's
    /// place taken by a primitive of another type is no longer matched).
    Exchange { a: u8, b: u8 },
    /// Restack a column of at least three inferred primitives ([`columns`]) in another
    /// order of their types: `order[i]` takes `column[i]`'s place, for `i < len`, each
    /// keeping its own yaw. The column keeps its height, so what rests on its top stays where
    /// it is; an order that one exchange gives is an [`Move::Exchange`], not this.
    Reorder { column: [u8; MAX_COLUMN], order: [u8; MAX_COLUMN], len: u8 },
    /// Put inferred primitive `prim` where inferred `lower` stands, and in its place
    /// `lower` with `upper` on it, both inferred and carrying nothing (but `upper`, if it
    /// stands on `lower` already), as tall together as `prim`: what `prim` carried rests on
    /// `upper`, at the same height. Each keeps its yaw.
    Split { prim: u8, lower: u8, upper: u8 },
    /// The inverse of a split: inferred `upper`, resting on inferred `lower` alone, which
    /// carries nothing else, and the two take the place of inferred `into`, which carries
    /// nothing and stands as tall as they do, and `into` takes theirs: what `upper` carried
    /// rests on `into`.
    Merge { lower: u8, upper: u8, into: u8 },
    /// Rest primitive `prim`, detected or inferred, on `support` instead, at the same
    /// height, so that nothing above it moves up or down.
    Rest { prim: u8, support: Support },
    /// Move inferred primitive `prim`, which carries nothing, onto `support` at whatever
    /// height that gives, turned as `rotated` says ([`Reach::RelocateLeaves`]).
    Relocate { prim: u8, support: Support, rotated: bool },
}

/// How far the polish's moves reach.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reach {
    /// Turns, reorders, splits, merges, exchanges and new supports at the same height.
    Local,
    /// Those, and every other support for an inferred primitive that carries nothing.
    RelocateLeaves,
}

/// Every move on `state` within `reach`, in a fixed order: turns of its inferred primitives
/// first (they keep every height), then reorders of their columns, splits and merges (which
/// keep what they carry where it is), then exchanges of them, then new supports for any
/// primitive, then (with [`Reach::RelocateLeaves`]) relocations of the inferred ones that
/// carry nothing.
/// `placement` is where the build stands, which tells a new bridge's lower support from its
/// higher.
pub fn moves(problem: &Problem, state: &State, placement: &Placement, reach: Reach) -> Vec<Move> {
    let inferred: Vec<&Action> = state.steps.iter().filter(|a| a.target.is_none()).collect();
    let square = |a: &Action| problem.types[problem.prims[a.prim as usize].ty].square;
    let mut out: Vec<Move> = inferred.iter().filter(|a| !square(a)).map(|a| Move::Turn { prim: a.prim }).collect();
    let ty = |p: u8| problem.prims[p as usize].ty;
    let carried = carried_of(problem, state);
    for column in columns_in(state, &carried) {
        out.extend(reorders(problem, &column));
    }
    out.extend(splits_and_merges(problem, state, &carried));
    for (i, x) in state.steps.iter().enumerate() {
        for y in &state.steps[i + 1..] {
            if (x.target.is_none() || y.target.is_none()) && ty(x.prim) != ty(y.prim) {
                out.push(Move::Exchange { a: x.prim, b: y.prim });
            }
        }
    }
    // What carries something once built.
    let n = problem.n();
    let carries: Vec<bool> = carried.iter().map(|c| !c.is_empty()).collect();
    // Which of two supports is a bridge's lower, by where the build stands.
    let along = |axis: Axis, b: u8, c: u8| {
        let k = axis.index();
        let (cb, cc) = (placement.centers[b as usize][k], placement.centers[c as usize][k]);
        let (low, high) = if cb <= cc { (b, c) } else { (c, b) };
        Support::Along { axis, low, high }
    };
    // Where a support's top is, and so the bottom of what rests on it.
    let top_of = |support: Support| match support {
        Support::Table => problem.table_z,
        Support::On(b) | Support::Along { low: b, .. } => state.top(problem, b),
    };
    for a in &state.steps {
        let bottom = top_of(a.support);
        let above = carried_by(state, n, a.prim);
        // What it could rest on instead: what carries nothing yet (or only it), not above it,
        // with its top where its bottom is.
        let free = |b: u8| {
            b != a.prim
                && !above[b as usize]
                && (!carries[b as usize] || a.support.supports().any(|s| s == b))
                && (state.top(problem, b) - bottom).abs() <= SAME_HEIGHT_M
        };
        let legs: Vec<u8> = (0..n as u8).filter(|&b| free(b)).collect();
        let mut rest = |support: Support| {
            if support != a.support {
                out.push(Move::Rest { prim: a.prim, support });
            }
        };
        for &b in &legs {
            rest(Support::On(b));
        }
        for (i, &b) in legs.iter().enumerate() {
            for &c in &legs[i + 1..] {
                for axis in Axis::BOTH {
                    rest(along(axis, b, c));
                }
            }
        }
    }
    if reach == Reach::RelocateLeaves {
        for a in state.steps.iter().filter(|a| a.target.is_none() && !carries[a.prim as usize]) {
            let clear: Vec<u8> = (0..n as u8).filter(|&b| b != a.prim && !carries[b as usize]).collect();
            let mut supports = vec![Support::Table];
            supports.extend(clear.iter().map(|&b| Support::On(b)));
            for (i, &b) in clear.iter().enumerate() {
                for &c in clear[i + 1..]
                    .iter()
                    .filter(|&&c| (state.top(problem, b) - state.top(problem, c)).abs() <= SAME_HEIGHT_M)
                {
                    supports.extend(Axis::BOTH.map(|axis| along(axis, b, c)));
                }
            }
            let turns: &[bool] = if square(a) { &[false] } else { &[false, true] };
            // Unturned at the height it stands at, it rests on other supports: those are
            // [`Move::Rest`]s, listed above.
            let same_height = |s: Support| (top_of(s) - top_of(a.support)).abs() <= SAME_HEIGHT_M;
            for support in supports.into_iter().filter(|&s| s != a.support) {
                let turns = turns.iter().filter(|&&rotated| rotated != a.rotated || !same_height(support));
                out.extend(turns.map(|&rotated| Move::Relocate { prim: a.prim, support, rotated }));
            }
        }
    }
    out
}

/// The columns of `state`'s inferred primitives: runs of at least three, bottom first, each
/// but the lowest resting on the one below alone, which carries nothing else. At most
/// [`MAX_COLUMN`] of a longer run, from its bottom.
pub fn columns(problem: &Problem, state: &State) -> Vec<Vec<u8>> {
    columns_in(state, &carried_of(problem, state))
}

/// [`columns`], `carried` saying what rests on each primitive ([`carried_of`]).
fn columns_in(state: &State, carried: &[Vec<u8>]) -> Vec<Vec<u8>> {
    let next = |p: u8| sole_upper(state, carried, p);
    let mut out = Vec::new();
    for a in state.steps.iter().filter(|a| a.target.is_none()) {
        if matches!(a.support, Support::On(b) if next(b) == Some(a.prim)) {
            continue;
        }
        let mut column = vec![a.prim];
        while let Some(q) = next(column[column.len() - 1]).filter(|_| column.len() < MAX_COLUMN) {
            column.push(q);
        }
        if column.len() >= 3 {
            out.push(column);
        }
    }
    out
}

/// The reorders of `column` ([`Move::Reorder`]): one per order of its types other than its
/// own and those one exchange gives, in lexicographic order of the permutations; each place
/// taken by the first primitive of its type not placed yet.
fn reorders(problem: &Problem, column: &[u8]) -> Vec<Move> {
    let ty = |p: u8| problem.prims[p as usize].ty;
    let types: Vec<usize> = column.iter().map(|&p| ty(p)).collect();
    let mut seen: Vec<Vec<usize>> = vec![types.clone()];
    let mut out = Vec::new();
    let mut perm: Vec<usize> = (0..column.len()).collect();
    loop {
        let order_types: Vec<usize> = perm.iter().map(|&i| types[i]).collect();
        let differing = order_types.iter().zip(&types).filter(|(a, b)| a != b).count();
        if differing > 2 && !seen.contains(&order_types) {
            seen.push(order_types.clone());
            let mut used = vec![false; column.len()];
            let mut order = [0u8; MAX_COLUMN];
            for (slot, &t) in order.iter_mut().zip(&order_types) {
                let k = (0..column.len()).find(|&k| !used[k] && types[k] == t).unwrap_or(0);
                used[k] = true;
                *slot = column[k];
            }
            let mut places = [0u8; MAX_COLUMN];
            places[..column.len()].copy_from_slice(column);
            out.push(Move::Reorder { column: places, order, len: column.len() as u8 });
        }
        if !next_permutation(&mut perm) {
            return out;
        }
    }
}

/// The next permutation of `p` in lexicographic order; `false` after the last.
fn next_permutation(p: &mut [usize]) -> bool {
    let Some(i) = (1..p.len()).rev().find(|&i| p[i - 1] < p[i]) else { return false };
    let j = (i..p.len()).rev().find(|&j| p[j] > p[i - 1]).unwrap_or(i);
    p.swap(i - 1, j);
    p[i..].reverse();
    true
}

/// The splits and merges of `state` ([`Move::Split`], [`Move::Merge`]): for each inferred
/// primitive, each pair of inferred primitives as tall as it that carry nothing (by type,
/// the first of each in step order, lower one first) or that stand one on the other and
/// carry nothing else; then for each inferred primitive resting alone on another that
/// carries nothing else, each inferred primitive carrying nothing as tall as the two (by
/// type, the first).
fn splits_and_merges(problem: &Problem, state: &State, carried: &[Vec<u8>]) -> Vec<Move> {
    let n = problem.n();
    let height = |p: u8| problem.types[problem.prims[p as usize].ty].size.z;
    let ty = |p: u8| problem.prims[p as usize].ty;
    let inferred: Vec<u8> = state.steps.iter().filter(|a| a.target.is_none()).map(|a| a.prim).collect();
    let leaves: Vec<u8> = inferred.iter().copied().filter(|&p| carried[p as usize].is_empty()).collect();
    // The first leaf of each type, among those `allowed`.
    let firsts = |allowed: &dyn Fn(u8) -> bool| {
        let mut out: Vec<u8> = Vec::new();
        for &l in leaves.iter().filter(|&&l| allowed(l)) {
            if out.iter().all(|&o| ty(o) != ty(l)) {
                out.push(l);
            }
        }
        out
    };
    // Inferred pairs, `upper` resting on `lower` alone, which carries nothing else, in the
    // uppers' step order.
    let stacked: Vec<(u8, u8)> = inferred
        .iter()
        .filter_map(|&upper| match state.step_of(upper)?.support {
            Support::On(lower) if sole_upper(state, carried, lower) == Some(upper) => Some((lower, upper)),
            _ => None,
        })
        .collect();
    let mut out = Vec::new();
    for &prim in &inferred {
        let above = carried_by(state, n, prim);
        let tall = |lower: u8, upper: u8| (height(lower) + height(upper) - height(prim)).abs() <= SAME_HEIGHT_M;
        let mut pairs: Vec<(u8, u8)> = Vec::new();
        for lower in firsts(&|l| l != prim && !above[l as usize]) {
            let uppers = firsts(&|u| u != prim && u != lower && !above[u as usize]);
            pairs.extend(uppers.into_iter().map(|upper| (lower, upper)));
        }
        // A stacked pair that carries nothing moves as it stands.
        let free = |&&(l, u): &&(u8, u8)| carried[u as usize].is_empty() && l != prim && !above[l as usize];
        pairs.extend(stacked.iter().filter(free));
        for (lower, upper) in pairs.into_iter().filter(|&(l, u)| tall(l, u)) {
            out.push(Move::Split { prim, lower, upper });
        }
    }
    for &(lower, upper) in &stacked {
        let above = carried_by(state, n, upper);
        let tall = height(lower) + height(upper);
        let intos = firsts(&|i| i != lower && i != upper && !above[i as usize]);
        for &into in intos.iter().filter(|&&i| (height(i) - tall).abs() <= SAME_HEIGHT_M) {
            out.push(Move::Merge { lower, upper, into });
        }
    }
    out
}

/// What rests on each of `problem`'s primitives in `state`.
fn carried_of(problem: &Problem, state: &State) -> Vec<Vec<u8>> {
    let mut carried: Vec<Vec<u8>> = vec![Vec::new(); problem.n()];
    for a in &state.steps {
        for b in a.support.supports() {
            carried[b as usize].push(a.prim);
        }
    }
    carried
}

/// The inferred primitive resting on inferred `lower` alone, if `lower` carries only it
/// (`carried`: [`carried_of`]).
fn sole_upper(state: &State, carried: &[Vec<u8>], lower: u8) -> Option<u8> {
    match carried[lower as usize][..] {
        [upper]
            if state.target_of(lower).is_none()
                && state.target_of(upper).is_none()
                && state.step_of(upper).is_some_and(|a| a.support == Support::On(lower)) =>
        {
            Some(upper)
        }
        _ => None,
    }
}

/// Which of the `n` primitives `prim` carries, directly or through others.
fn carried_by(state: &State, n: usize, prim: u8) -> Vec<bool> {
    let mut above = vec![false; n];
    let mut grew = true;
    while grew {
        grew = false;
        for a in &state.steps {
            let on_it = a.support.supports().any(|b| b == prim || above[b as usize]);
            if on_it && !above[a.prim as usize] {
                above[a.prim as usize] = true;
                grew = true;
            }
        }
    }
    above
}

/// `state` with `mv` made, if the changed build passes the operator filter step by step. Its
/// steps keep their order, except that a primitive waits for its new supports.
pub fn apply(problem: &Problem, rules: &Rules, state: &State, mv: Move) -> Option<State> {
    // A split or merge moves three primitives' supports and leaves every identity in place.
    let moved = match mv {
        Move::Split { prim, lower, upper } => Some([
            (prim, state.step_of(lower)?.support),
            (lower, state.step_of(prim)?.support),
            (upper, Support::On(lower)),
        ])
        .map(|m| (m, (prim, upper))),
        Move::Merge { lower, upper, into } => Some([
            (into, state.step_of(lower)?.support),
            (lower, state.step_of(into)?.support),
            (upper, Support::On(lower)),
        ])
        .map(|m| (m, (upper, into))),
        _ => None,
    };
    if let Some((supports, (from, to))) = moved {
        let steps = state.steps.iter().map(|step| {
            let support = supports
                .iter()
                .find(|(p, _)| *p == step.prim)
                .map_or_else(|| step.support.renamed(|p| if p == from { to } else { p }), |(_, s)| *s);
            Action { support, ..*step }
        });
        return rebuild(problem, rules, steps.collect());
    }
    // Who stands where `p` stood.
    let swap = |p: u8| match mv {
        Move::Exchange { a, b } if p == a => b,
        Move::Exchange { a, b } if p == b => a,
        Move::Reorder { column, order, len } => {
            column[..len as usize].iter().position(|&c| c == p).map_or(p, |i| order[i])
        }
        _ => p,
    };
    let changed = state.steps.iter().map(|step| {
        let support = match mv {
            Move::Rest { prim, support } | Move::Relocate { prim, support, .. } if prim == step.prim => support,
            _ => step.support.renamed(swap),
        };
        let prim = swap(step.prim);
        // A square primitive in a turned one's place is not turned; one of another type in a
        // detection's place no longer matches it.
        let turned = match mv {
            Move::Relocate { prim, rotated, .. } if prim == step.prim => rotated,
            Move::Reorder { .. } => state.step_of(prim).is_some_and(|a| a.rotated),
            _ => step.rotated != matches!(mv, Move::Turn { prim } if prim == step.prim),
        };
        let rotated = turned && !problem.types[problem.prims[prim as usize].ty].square;
        let target = step.target.filter(|_| prim == step.prim);
        Action { prim, target, rotated, support }
    });
    rebuild(problem, rules, changed.collect())
}

/// `state` with one of its inferred primitives matching a detection nothing matches, turned
/// as the detection was seen: the first such pair, in step and detection order, that keeps
/// every step admissible. A move that frees a detection's height (a swap in the column under
/// it) leaves the detection to a primitive this gives it to.
pub fn claim(problem: &Problem, rules: &Rules, state: &State) -> Option<State> {
    let open = |t: u8| state.steps.iter().all(|a| a.target != Some(t));
    for (i, step) in state.steps.iter().enumerate().filter(|(_, a)| a.target.is_none()) {
        let ty = problem.prims[step.prim as usize].ty;
        for (t, target) in problem.targets.iter().enumerate() {
            if target.ty != ty || !open(t as u8) {
                continue;
            }
            let claimed =
                Action { target: Some(t as u8), rotated: target.rotated && !problem.types[ty].square, ..*step };
            let mut steps = state.steps.clone();
            steps[i] = claimed;
            if let Some(next) = rebuild(problem, rules, steps) {
                return Some(next);
            }
        }
    }
    None
}

/// The build of `steps` in their order, each as soon as what it rests on stands, if every
/// one rests on clear supports and passes the operator filter.
fn rebuild(problem: &Problem, rules: &Rules, mut steps: Vec<Action>) -> Option<State> {
    let mut next = State::new();
    while !steps.is_empty() {
        let ready = steps.iter().position(|a| a.support.supports().all(|b| next.is_placed(b)))?;
        let action = steps.remove(ready);
        if !action.support.supports().all(|b| next.is_clear(b)) || !next.admissible(problem, rules, &action) {
            return None;
        }
        next.apply(problem, action);
    }
    Some(next)
}

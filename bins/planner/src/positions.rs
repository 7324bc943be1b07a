//! Recovering every primitive's position for a candidate build order: the paper's convex
//! problem (P). The objective pulls each matched primitive onto its detection; the paper's
//! linear stability constraints come from each operator; interpenetrating pairs (and, beyond
//! the paper, open fingers touching what is already built) get linearised separating
//! constraints and the problem is solved again.
//!
//! Heights need no optimising: a primitive's z follows exactly from what it rests on. Every
//! remaining constraint compares one horizontal coordinate of two primitives, so the problem
//! splits into one problem for x and one for y, and each further into the groups of
//! primitives that constraints connect. A primitive alone in its group is placed in closed
//! form. `QpForm::Coupled` poses the paper's single problem over all coordinates instead, for
//! the benchmark.

use copycell_geometry::WorldBox;
use nalgebra::{Vector2, Vector3};

use crate::active_set::{ActiveSetError, DiffQp};
use crate::convex::{Program, Row, SolveError};
use crate::hand::{Hand, HandBoxes};
use crate::problem::Problem;
use crate::settings::{QpForm, Settings};
use crate::strips::{Rules, State, Support};

/// Weight of the pull of an inferred primitive towards the detections' centroid, relative to
/// a matched primitive's pull onto its detection: enough to make the problem strictly convex
/// (one answer, deterministic), too little to move a matched primitive measurably.
const INFERRED_WEIGHT: f64 = 1e-4;
/// Two boxes interpenetrate when they share more than this depth on every axis (m).
pub const PENETRATION_TOLERANCE: f64 = 1e-6;
/// Primitives side by side keep at least this gap (m): the arm cannot place a box flush
/// against another, and boxes pressed flush push each other when placed.
pub const SIDE_GAP_M: f64 = 0.002;
/// Separating constraints are added at most this many times.
const MAX_ROUNDS: usize = 6;

/// `u_i − u_j ≤ bound` along one horizontal axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diff {
    pub i: u8,
    pub j: u8,
    pub bound: f64,
}

/// Why a candidate structure has no physically valid positions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PlacementError {
    #[error("its stability constraints cannot all hold")]
    Infeasible,
    #[error("primitives still interpenetrate (or the fingers touch a placed one) after removal")]
    Penetrating,
    #[error("the solver failed: {0}")]
    Solver(SolveError),
}

/// Every primitive's centre, indexed like `Problem::prims`, and the build order.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    pub centers: Vec<Vector3<f64>>,
    /// The build order, as indices into the state's steps: the operators' order, unless the
    /// fingers needed another (see [`sequence`]).
    pub order: Vec<usize>,
    /// How many times the problem was solved (penetration removal re-solves).
    pub solves: usize,
}

impl Placement {
    /// Whether the build order is the operators' own.
    pub fn in_operator_order(&self) -> bool {
        self.order.iter().enumerate().all(|(i, &o)| i == o)
    }
}

impl Placement {
    pub fn world_box(&self, problem: &Problem, state: &State, prim: u8) -> WorldBox {
        let ty = &problem.types[problem.prims[prim as usize].ty];
        WorldBox::primitive(&ty.size, state.rotated(prim), self.centers[prim as usize])
    }

    /// Every primitive's box, in primitive order.
    pub fn world_boxes(&self, problem: &Problem, state: &State) -> Vec<WorldBox> {
        (0..problem.n() as u8).map(|p| self.world_box(problem, state, p)).collect()
    }

    /// The horizontal middle of what `support` names: the centre of one primitive, midway
    /// between a bridge's two; `None` for the table.
    pub fn middle_of(&self, support: Support) -> Option<Vector2<f64>> {
        let n = support.supports().count();
        (n > 0).then(|| support.supports().map(|b| self.centers[b as usize].xy()).sum::<Vector2<f64>>() / n as f64)
    }
}

/// Which linear stability constraints the problem poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rigour {
    /// The paper's: each primitive's centre over every primitive below it in its column,
    /// and a bridge's centre between the outer edges of its two contacts.
    Paper,
    /// Beyond the paper, for candidates the exact check found falling: the paper's, plus
    /// where loads really go around a bridge. What rests on a bridge stays between its
    /// contacts too; and a bridge support standing on a column passes the bridge's load,
    /// at its inner edge, inside every primitive of that column. Sufficient where the
    /// paper's rules are not, and stricter than needed.
    LoadPaths,
}

/// Where the objective pulls one primitive, and how hard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    pub weight: f64,
    pub xy: Vector2<f64>,
}

/// The positions of the complete build `state`: the paper's objective pulls each matched
/// primitive onto its detection, and each inferred one, lightly, towards where
/// [`inferred_estimates`] expects it.
pub fn place(problem: &Problem, settings: &Settings, state: &State) -> Result<Placement, PlacementError> {
    place_as(problem, settings, state, Rigour::Paper)
}

/// [`place`] under the stability constraints of `rigour`.
pub fn place_as(
    problem: &Problem,
    settings: &Settings,
    state: &State,
    rigour: Rigour,
) -> Result<Placement, PlacementError> {
    let goals = goals(problem, settings, state);
    place_towards(problem, settings, state, &goals, rigour)
}

/// The objective's pull on every primitive: full weight onto a matched primitive's detection,
/// [`INFERRED_WEIGHT`] towards an inferred one's estimate.
pub fn goals(problem: &Problem, settings: &Settings, state: &State) -> Vec<Goal> {
    let estimates = inferred_estimates(problem, settings, state);
    (0..problem.n() as u8)
        .map(|p| match state.target_of(p) {
            Some(t) => Goal { weight: 1.0, xy: problem.targets[t as usize].position.xy() },
            None => Goal { weight: INFERRED_WEIGHT, xy: estimates[p as usize] },
        })
        .collect()
}

/// Where each primitive of the complete build `state` is expected, before any constraint: a
/// matched one at its detection; an inferred one where people put it, as the structures are
/// built: a primitive on one support centred on it, a bridge centred between its two.
///
/// Top down first, from what it carries: under a primitive resting on it alone, at that
/// primitive's estimate; as one leg of a bridge, mirrored through the bridge's estimate from
/// a detected other leg, or (both legs inferred) half of a typical span from the bridge's
/// centre along its axis; the mean where it carries several. What carries nothing is then
/// expected, bottom up, over the estimates of its supports, and what neither carries nor
/// rests on anything at a spot hidden from the camera ([`Problem::free_spot`]).
pub fn inferred_estimates(problem: &Problem, settings: &Settings, state: &State) -> Vec<Vector2<f64>> {
    let n = problem.n();
    let detected = |p: u8| state.target_of(p).map(|t| problem.targets[t as usize].position.xy());
    let mut estimate: Vec<Option<Vector2<f64>>> = (0..n as u8).map(detected).collect();
    let mut sum = vec![(Vector2::zeros(), 0usize); n];
    let half = |p: u8| problem.types[problem.prims[p as usize].ty].half(state.rotated(p));
    for q in state.steps.iter().rev() {
        if estimate[q.prim as usize].is_none() {
            let (s, c) = sum[q.prim as usize];
            estimate[q.prim as usize] = (c > 0).then(|| s / c as f64);
        }
        let Some(at) = estimate[q.prim as usize] else { continue };
        match q.support {
            Support::Table => {}
            Support::On(b) => {
                let e = &mut sum[b as usize];
                *e = (e.0 + at, e.1 + 1);
            }
            Support::Along { axis, low, high } => {
                let k = axis.index();
                for (leg, other, sign) in [(low, high, -1.0), (high, low, 1.0)] {
                    let mut xy = at;
                    xy[k] = match detected(other) {
                        Some(o) => 2.0 * at[k] - o[k],
                        None => {
                            // The legs' centres, a span apart: midway between touching
                            // (sides a gap apart) and the widest the bridge's contacts allow.
                            let (hl, hh, hb) = (half(low)[k], half(high)[k], half(q.prim)[k]);
                            let closest = hl + hh + SIDE_GAP_M;
                            let widest = 2.0 * hb - 2.0 * settings.planner.min_contact_m + hl + hh;
                            at[k] + sign * closest.max((closest + widest) / 2.0) / 2.0
                        }
                    };
                    let e = &mut sum[leg as usize];
                    *e = (e.0 + xy, e.1 + 1);
                }
            }
        }
    }
    let mut used = vec![0u64; problem.types.len()];
    for q in &state.steps {
        if estimate[q.prim as usize].is_some() {
            continue;
        }
        let (s, c) = q
            .support
            .supports()
            .filter_map(|b| estimate[b as usize])
            .fold((Vector2::zeros(), 0usize), |(s, c), xy| (s + xy, c + 1));
        estimate[q.prim as usize] = Some(if c > 0 {
            s / c as f64
        } else {
            let ty = problem.prims[q.prim as usize].ty;
            problem.free_spot(ty, q.rotated, &mut used[ty])
        });
    }
    estimate.into_iter().map(|e| e.unwrap_or(problem.aside)).collect()
}

/// The positions of the complete build `state` nearest `goals` (one per primitive, every
/// weight positive) under the same constraints.
pub fn place_towards(
    problem: &Problem,
    settings: &Settings,
    state: &State,
    goals: &[Goal],
    rigour: Rigour,
) -> Result<Placement, PlacementError> {
    let rules = Rules::new(problem, settings);
    let n = problem.n();
    let mut diffs = stability_constraints(problem, state, &rules, rigour);
    let weight: Vec<f64> = goals.iter().map(|g| g.weight).collect();
    let goal: Vec<Vector2<f64>> = goals.iter().map(|g| g.xy).collect();
    let z: Vec<f64> = (0..n as u8).map(|p| state.z(p)).collect();
    let mut xy: [Vec<f64>; 2] = [vec![0.0; n], vec![0.0; n]];
    let mut solves = 0;
    let mut dirty = [true, true];
    for _round in 0..=MAX_ROUNDS {
        match settings.qp {
            QpForm::Decoupled | QpForm::DecoupledClarabel => {
                let exact = settings.qp == QpForm::Decoupled;
                for k in 0..2 {
                    if dirty[k] {
                        let g: Vec<f64> = goal.iter().map(|g| g[k]).collect();
                        xy[k] = solve_axis(&diffs[k], &weight, &g, exact, &mut solves)?;
                    }
                }
            }
            QpForm::Coupled => {
                if dirty[0] || dirty[1] {
                    let (x, y) = solve_coupled(problem, state, &diffs, &weight, &goal)?;
                    xy = [x, y];
                    solves += 1;
                }
            }
        }
        let centers: Vec<Vector3<f64>> = (0..n).map(|i| Vector3::new(xy[0][i], xy[1][i], z[i])).collect();
        let identity: Vec<usize> = (0..state.steps.len()).collect();
        let mut placement = Placement { centers, order: identity.clone(), solves };
        let mut separations = penetrations(problem, state, &placement);
        if !separations.is_empty() && !settings.planner.penetration_removal {
            return Err(PlacementError::Penetrating);
        }
        if separations.is_empty() {
            if !settings.planner.gripper_clearance {
                return Ok(placement);
            }
            if let Some(order) = sequence(problem, settings, state, &placement) {
                placement.order = order;
                return Ok(placement);
            }
            // No order keeps the fingers clear: make room for them in the operators' order.
            separations = finger_conflicts(problem, settings, state, &placement, &identity);
        }
        dirty = [false, false];
        for sep in separations {
            if sep.options.iter().any(|(k, d)| diffs[*k].contains(d)) {
                continue;
            }
            let mut separated = false;
            for (k, d) in sep.options {
                diffs[k].push(d);
                if consistent(&diffs[k], n) {
                    dirty[k] = true;
                    separated = true;
                    break;
                }
                diffs[k].pop();
            }
            if !separated {
                return Err(PlacementError::Infeasible);
            }
        }
        if !dirty[0] && !dirty[1] {
            break;
        }
    }
    Err(PlacementError::Penetrating)
}

/// The linear stability constraints of every operator, per axis.
fn stability_constraints(problem: &Problem, state: &State, rules: &Rules, rigour: Rigour) -> [Vec<Diff>; 2] {
    let mut d: [Vec<Diff>; 2] = [Vec::new(), Vec::new()];
    let half = |p: u8| problem.types[problem.prims[p as usize].ty].half(state.rotated(p));
    let within = |d: &mut [Vec<Diff>; 2], k: usize, a: u8, b: u8, reach: f64| {
        d[k].push(Diff { i: a, j: b, bound: reach });
        d[k].push(Diff { i: b, j: a, bound: reach });
    };
    // A primitive carries at most one other (supports must be Clear): what rests on each.
    let mut carried = vec![None; problem.n()];
    for step in &state.steps {
        if let Support::On(b) = step.support {
            carried[b as usize] = Some(step.prim);
        }
    }
    let m = rules.margin;
    for step in &state.steps {
        let a = step.prim;
        match step.support {
            Support::Table => {}
            Support::On(b) => {
                // The centre of mass lies over every primitive below it in its column.
                for c in state.column(b) {
                    let hc = half(c);
                    for k in 0..2 {
                        within(&mut d, k, a, c, hc[k] - m);
                    }
                }
            }
            Support::Along { axis, low, high } => {
                let (k, o) = (axis.index(), axis.other().index());
                let (ha, hl, hh) = (half(a), half(low), half(high));
                let ov = rules.min_contact;
                // It reaches onto each support by at least the minimum contact.
                d[k].push(Diff { i: a, j: low, bound: hl[k] + ha[k] - ov });
                d[k].push(Diff { i: high, j: a, bound: hh[k] + ha[k] - ov });
                // The supports stand apart, low below high.
                d[k].push(Diff { i: low, j: high, bound: -(hl[k] + hh[k]) });
                // Its centre of mass (with LoadPaths, the centre of each primitive resting on
                // it) lies between the outer edges of the two contacts.
                let loads: Vec<u8> = match rigour {
                    Rigour::Paper => vec![a],
                    Rigour::LoadPaths => std::iter::successors(Some(a), |&q| carried[q as usize]).collect(),
                };
                for &q in &loads {
                    d[k].push(Diff { i: low, j: q, bound: hl[k] - m });
                    d[k].push(Diff { i: q, j: high, bound: hh[k] - m });
                    within(&mut d, o, q, low, hl[o] - m);
                    within(&mut d, o, q, high, hh[o] - m);
                }
                if rigour == Rigour::Paper {
                    continue;
                }
                // A support standing on a column carries its share at its inner edge (kept
                // the margin inside it): the loads lie beyond that point, and the point lies
                // inside every primitive below.
                for (s, inward) in [(low, 1.0), (high, -1.0)] {
                    if state.column(s).nth(1).is_none() {
                        continue;
                    }
                    let reach = half(s)[k] - m;
                    for c in state.column(s).skip(1) {
                        let hc = half(c);
                        // The point u_s + inward·reach within [u_c − hc + m, u_c + hc − m].
                        d[k].push(Diff { i: s, j: c, bound: hc[k] - m - inward * reach });
                        d[k].push(Diff { i: c, j: s, bound: hc[k] - m + inward * reach });
                        for &q in &loads {
                            within(&mut d, o, q, c, hc[o] - m);
                        }
                    }
                    for &q in &loads {
                        // inward·(u_q − u_s) ≥ reach.
                        let (i, j) = if inward > 0.0 { (s, q) } else { (q, s) };
                        d[k].push(Diff { i, j, bound: -reach });
                    }
                }
            }
        }
    }
    d
}

/// Every conflict of a finished build in its own order: interpenetrating pairs, and with
/// `gripper_clearance` the open fingers of each primitive against those placed before it.
pub fn separations(problem: &Problem, settings: &Settings, state: &State, placement: &Placement) -> Vec<Separation> {
    let mut out = penetrations(problem, state, placement);
    if settings.planner.gripper_clearance {
        out.extend(finger_conflicts(problem, settings, state, placement, &placement.order));
    }
    out
}

/// Separating constraints for the pairs of placed primitives that interpenetrate.
pub fn penetrations(problem: &Problem, state: &State, placement: &Placement) -> Vec<Separation> {
    let mut out = Vec::new();
    let boxes = placement.world_boxes(problem, state);
    let n = problem.n();
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&boxes[i], &boxes[j]);
            let too_close = a.overlap(b, 2) > PENETRATION_TOLERANCE
                && (0..2).all(|k| a.overlap(b, k) > PENETRATION_TOLERANCE - SIDE_GAP_M);
            if state.is_placed(i as u8) && state.is_placed(j as u8) && too_close {
                let spaced = a.grown(0, SIDE_GAP_M).grown(1, SIDE_GAP_M);
                out.push(separate(i as u8, a, &spaced, j as u8, b, b));
            }
        }
    }
    out
}

/// What must be clear of the primitives built before each step (none if it cannot be held):
/// the open fingers at the place pose, with `palm_clearance` the palm above them, and all of
/// it, with the held primitive's own column, swept up by `descent_clearance_m` (the hand
/// comes straight down).
fn fingers(problem: &Problem, settings: &Settings, state: &State, boxes: &[WorldBox]) -> Vec<HandBoxes> {
    let hand = Hand::new(settings);
    state
        .steps
        .iter()
        .map(|step| {
            let ty = &problem.types[problem.prims[step.prim as usize].ty];
            hand.around(&ty.size, step.rotated, &boxes[step.prim as usize])
        })
        .collect()
}

/// Separating constraints for the open fingers of each step (in `order`) that touch a
/// primitive placed before it.
pub fn finger_conflicts(
    problem: &Problem,
    settings: &Settings,
    state: &State,
    placement: &Placement,
    order: &[usize],
) -> Vec<Separation> {
    let boxes = placement.world_boxes(problem, state);
    let fingers = fingers(problem, settings, state, &boxes);
    let mut out = Vec::new();
    for (at, &s) in order.iter().enumerate() {
        let j = state.steps[s].prim;
        for finger in fingers[s].as_slice() {
            for &e in &order[..at] {
                let k = state.steps[e].prim;
                if finger.intersects(&boxes[k as usize], PENETRATION_TOLERANCE) {
                    out.push(separate(j, &boxes[j as usize], finger, k, &boxes[k as usize], &boxes[k as usize]));
                }
            }
        }
    }
    out
}

/// A build order in which the open fingers never touch a primitive already placed, if one
/// exists: the operators' order where it can be kept, any other step whose supports are
/// built where it cannot (the operators fix what rests on what, not when it is placed).
pub fn sequence(problem: &Problem, settings: &Settings, state: &State, placement: &Placement) -> Option<Vec<usize>> {
    let boxes = placement.world_boxes(problem, state);
    let fingers = fingers(problem, settings, state, &boxes);
    let n = state.steps.len();
    // Per step, the primitives its fingers would touch (bit k for primitive k): it may go
    // only before all of them.
    let blocked: Vec<u64> = fingers
        .iter()
        .map(|hand| {
            (0..problem.n())
                .filter(|&k| hand.as_slice().iter().any(|f| f.intersects(&boxes[k], PENETRATION_TOLERANCE)))
                .fold(0, |bits, k| bits | 1 << k)
        })
        .collect();
    let mut order = Vec::with_capacity(n);
    let mut done = vec![false; n];
    let mut built: u64 = 0;
    for _ in 0..n {
        let next = (0..n).find(|&s| {
            let step = &state.steps[s];
            !done[s] && step.support.supports().all(|b| built & (1 << b) != 0) && blocked[s] & built == 0
        })?;
        done[next] = true;
        built |= 1 << state.steps[next].prim;
        order.push(next);
    }
    Some(order)
}

/// The constraints that would separate box `a_box` (moving with primitive `a`, whose own
/// box is `a_prim`) from `b_box` (moving with `b`), in the order they are tried: along the
/// horizontal axis where they overlap least (the paper's rule), then along the other one,
/// both keeping the boxes' current order.
fn separate(a: u8, a_prim: &WorldBox, a_box: &WorldBox, b: u8, b_prim: &WorldBox, b_box: &WorldBox) -> Separation {
    let along = |k: usize| {
        let (oa, ob) = (a_box.center[k] - a_prim.center[k], b_box.center[k] - b_prim.center[k]);
        let reach = a_box.half[k] + b_box.half[k];
        if a_box.center[k] <= b_box.center[k] {
            (k, Diff { i: a, j: b, bound: ob - oa - reach })
        } else {
            (k, Diff { i: b, j: a, bound: oa - ob - reach })
        }
    };
    let first = if a_box.overlap(b_box, 0) <= a_box.overlap(b_box, 1) { 0 } else { 1 };
    Separation { options: [along(first), along(1 - first)] }
}

/// Linearised separating constraints for one pair, per axis, in the order they are tried:
/// the first that the other constraints allow is added.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Separation {
    pub options: [(usize, Diff); 2],
}

/// Whether difference constraints `u_i − u_j ≤ b` can all hold: exactly when their graph
/// (an edge j → i of length b for each) has no negative cycle (Bellman-Ford).
fn consistent(diffs: &[Diff], n: usize) -> bool {
    let mut dist = vec![0.0f64; n];
    for _ in 0..=n {
        let mut changed = false;
        for d in diffs {
            let via = dist[d.j as usize] + d.bound;
            if via < dist[d.i as usize] - 1e-12 {
                dist[d.i as usize] = via;
                changed = true;
            }
        }
        if !changed {
            return true;
        }
    }
    false
}

/// One axis: min Σ wᵢ (uᵢ − gᵢ)² subject to the differences, group by group.
fn solve_axis(
    diffs: &[Diff],
    weight: &[f64],
    goal: &[f64],
    exact: bool,
    solves: &mut usize,
) -> Result<Vec<f64>, PlacementError> {
    let n = weight.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn find(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for d in diffs {
        let (a, b) = (find(&mut group, d.i as usize), find(&mut group, d.j as usize));
        if a != b {
            group[a.max(b)] = a.min(b);
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| find(&mut group, i)).collect();
    let mut u = goal.to_vec();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, &r) in roots.iter().enumerate() {
        members[r].push(i);
    }
    for (root, vars) in members.iter().enumerate() {
        if vars.len() < 2 {
            continue;
        }
        let mut local = vec![usize::MAX; n];
        for (l, &v) in vars.iter().enumerate() {
            local[v] = l;
        }
        let qp = DiffQp {
            h: vars.iter().map(|&v| 2.0 * weight[v]).collect(),
            c: vars.iter().map(|&v| -2.0 * weight[v] * goal[v]).collect(),
            constraints: diffs
                .iter()
                .filter(|d| roots[d.i as usize] == root)
                .map(|d| (local[d.i as usize], local[d.j as usize], d.bound))
                .collect(),
        };
        let x = if exact {
            qp.solve().map_err(|e| match e {
                ActiveSetError::Infeasible => PlacementError::Infeasible,
                ActiveSetError::IterationLimit => PlacementError::Solver(SolveError::Numerical("iteration limit")),
                ActiveSetError::Numerical => PlacementError::Solver(SolveError::Numerical("rounding")),
            })?
        } else {
            let mut prog = Program::new(vars.len());
            prog.p_diag = qp.h.clone();
            prog.q = qp.c.clone();
            for &(i, j, b) in &qp.constraints {
                prog.inequalities.push(Row::new(&[(i, 1.0), (j, -1.0)], b));
            }
            prog.solve().map_err(solve_error)?
        };
        *solves += 1;
        for (l, &v) in vars.iter().enumerate() {
            u[v] = x[l];
        }
    }
    Ok(u)
}

fn solve_error(e: SolveError) -> PlacementError {
    match e {
        SolveError::Infeasible => PlacementError::Infeasible,
        other => PlacementError::Solver(other),
    }
}

/// The paper's single problem over every coordinate, heights included as equality
/// constraints: the baseline the decoupled form is measured against.
fn solve_coupled(
    problem: &Problem,
    state: &State,
    diffs: &[Vec<Diff>; 2],
    weight: &[f64],
    goal: &[Vector2<f64>],
) -> Result<(Vec<f64>, Vec<f64>), PlacementError> {
    let n = problem.n();
    let var = |p: usize, k: usize| 3 * p + k;
    let mut prog = Program::new(3 * n);
    for (p, (w, g)) in weight.iter().zip(goal).enumerate() {
        for k in 0..2 {
            prog.p_diag[var(p, k)] = 2.0 * w;
            prog.q[var(p, k)] = -2.0 * w * g[k];
        }
    }
    for step in &state.steps {
        let a = step.prim as usize;
        if let Some(t) = step.target {
            let tz = problem.targets[t as usize].position.z;
            prog.p_diag[var(a, 2)] = 2.0;
            prog.q[var(a, 2)] = -2.0 * tz;
        }
        let own = problem.types[problem.prims[a].ty].size.z / 2.0;
        match step.support {
            Support::Table => prog.equalities.push(Row::new(&[(var(a, 2), 1.0)], problem.table_z + own)),
            Support::On(_) | Support::Along { .. } => {
                for s in step.support.supports() {
                    let below = problem.types[problem.prims[s as usize].ty].size.z / 2.0;
                    prog.equalities.push(Row::new(&[(var(a, 2), 1.0), (var(s as usize, 2), -1.0)], own + below));
                }
            }
        }
    }
    for (k, list) in diffs.iter().enumerate() {
        for d in list {
            prog.inequalities.push(Row::new(&[(var(d.i as usize, k), 1.0), (var(d.j as usize, k), -1.0)], d.bound));
        }
    }
    let x = prog.solve().map_err(solve_error)?;
    Ok(((0..n).map(|p| x[var(p, 0)]).collect(), (0..n).map(|p| x[var(p, 1)]).collect()))
}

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

use copycell_geometry::{Grasp, WorldBox};
use nalgebra::{Vector2, Vector3};

use crate::active_set::{ActiveSetError, DiffQp};
use crate::convex::{Program, Row, SolveError};
use crate::problem::Problem;
use crate::settings::{QpForm, Settings};
use crate::strips::{Rules, State, Support};

/// Weight of the pull of an inferred primitive towards the detections' centroid, relative to
/// a matched primitive's pull onto its detection: enough to make the problem strictly convex
/// (one answer, deterministic), too little to move a matched primitive measurably.
const INFERRED_WEIGHT: f64 = 1e-4;
/// Two boxes interpenetrate when they share more than this depth on every axis (m).
pub const PENETRATION_TOLERANCE: f64 = 1e-6;
/// Separating constraints are added at most this many times.
const MAX_ROUNDS: usize = 6;

/// `u_i − u_j ≤ bound` along one horizontal axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Diff {
    i: u8,
    j: u8,
    bound: f64,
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

/// Every primitive's centre, indexed like `Problem::prims`.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    pub centers: Vec<Vector3<f64>>,
    /// How many times the problem was solved (penetration removal re-solves).
    pub solves: usize,
}

impl Placement {
    pub fn world_box(&self, problem: &Problem, state: &State, prim: u8) -> WorldBox {
        let ty = &problem.types[problem.prims[prim as usize].ty];
        WorldBox::primitive(&ty.size, state.rotated(prim), self.centers[prim as usize])
    }
}

/// Where the objective pulls one primitive, and how hard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    pub weight: f64,
    pub xy: Vector2<f64>,
}

/// The positions of the complete build `state`: the paper's objective pulls each matched
/// primitive onto its detection.
pub fn place(problem: &Problem, settings: &Settings, state: &State) -> Result<Placement, PlacementError> {
    let mut goals = vec![Goal { weight: INFERRED_WEIGHT, xy: problem.anchor }; problem.n()];
    for a in &state.steps {
        if let Some(t) = a.target {
            goals[a.prim as usize] = Goal { weight: 1.0, xy: problem.targets[t as usize].position.xy() };
        }
    }
    place_towards(problem, settings, state, &goals)
}

/// The positions of the complete build `state` nearest `goals` (one per primitive, every
/// weight positive) under the same constraints.
pub fn place_towards(
    problem: &Problem,
    settings: &Settings,
    state: &State,
    goals: &[Goal],
) -> Result<Placement, PlacementError> {
    let rules = Rules::new(problem, settings);
    let n = problem.n();
    let mut diffs = stability_constraints(problem, state, &rules);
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
        let placement = Placement { centers, solves };
        let separations = separations(problem, settings, state, &placement);
        if separations.is_empty() {
            return Ok(placement);
        }
        if !settings.penetration_removal {
            return Err(PlacementError::Penetrating);
        }
        dirty = [false, false];
        for (k, d) in separations {
            if !diffs[k].contains(&d) {
                diffs[k].push(d);
                dirty[k] = true;
            }
        }
        if !dirty[0] && !dirty[1] {
            break;
        }
    }
    Err(PlacementError::Penetrating)
}

/// The paper's linear stability constraints of every operator, per axis.
fn stability_constraints(problem: &Problem, state: &State, rules: &Rules) -> [Vec<Diff>; 2] {
    let mut d: [Vec<Diff>; 2] = [Vec::new(), Vec::new()];
    let half = |p: u8| problem.types[problem.prims[p as usize].ty].half(state.rotated(p));
    let within = |d: &mut [Vec<Diff>; 2], k: usize, a: u8, b: u8, reach: f64| {
        d[k].push(Diff { i: a, j: b, bound: reach });
        d[k].push(Diff { i: b, j: a, bound: reach });
    };
    for step in &state.steps {
        let a = step.prim;
        match step.support {
            Support::Table => {}
            Support::On(b) => {
                // The centre of mass lies over every primitive below it in its column.
                for c in state.column(b) {
                    let hc = half(c);
                    for k in 0..2 {
                        within(&mut d, k, a, c, hc[k] - rules.margin);
                    }
                }
            }
            Support::Along { axis, low, high } => {
                let (k, o) = (axis.index(), axis.other().index());
                let (ha, hl, hh) = (half(a), half(low), half(high));
                let ov = rules.min_contact;
                // Centre of mass between the outer edges of the two contacts.
                d[k].push(Diff { i: low, j: a, bound: hl[k] - rules.margin });
                d[k].push(Diff { i: a, j: high, bound: hh[k] - rules.margin });
                // It reaches onto each support by at least the minimum contact.
                d[k].push(Diff { i: a, j: low, bound: hl[k] + ha[k] - ov });
                d[k].push(Diff { i: high, j: a, bound: hh[k] + ha[k] - ov });
                // The supports stand apart, low below high.
                d[k].push(Diff { i: low, j: high, bound: -(hl[k] + hh[k]) });
                within(&mut d, o, a, low, hl[o] - rules.margin);
                within(&mut d, o, a, high, hh[o] - rules.margin);
            }
        }
    }
    d
}

/// Separating constraints for what interpenetrates now: pairs of primitives, and with
/// `gripper_clearance` the open fingers of each primitive against those placed before it.
fn separations(problem: &Problem, settings: &Settings, state: &State, placement: &Placement) -> Vec<(usize, Diff)> {
    let mut out = Vec::new();
    let boxes: Vec<WorldBox> = (0..problem.n() as u8).map(|p| placement.world_box(problem, state, p)).collect();
    let n = problem.n();
    for i in 0..n {
        for j in i + 1..n {
            if state.is_placed(i as u8)
                && state.is_placed(j as u8)
                && boxes[i].intersects(&boxes[j], PENETRATION_TOLERANCE)
            {
                out.push(separate(i as u8, &boxes[i], &boxes[i], j as u8, &boxes[j], &boxes[j]));
            }
        }
    }
    if settings.gripper_clearance {
        for (order, step) in state.steps.iter().enumerate() {
            let j = step.prim;
            let ty = &problem.types[problem.prims[j as usize].ty];
            let Ok(grasp) = Grasp::of(&settings.gripper, &ty.size, step.rotated) else { continue };
            let held = &boxes[j as usize];
            for finger in grasp.finger_boxes(&settings.gripper, held) {
                for earlier in &state.steps[..order] {
                    let k = earlier.prim;
                    if finger.intersects(&boxes[k as usize], PENETRATION_TOLERANCE) {
                        out.push(separate(j, held, &finger, k, &boxes[k as usize], &boxes[k as usize]));
                    }
                }
            }
        }
    }
    out
}

/// The constraint that separates box `a_box` (moving with primitive `a`, whose own box is
/// `a_prim`) from `b_box` (moving with `b`) along the horizontal axis where they overlap
/// least, keeping their current order.
fn separate(a: u8, a_prim: &WorldBox, a_box: &WorldBox, b: u8, b_prim: &WorldBox, b_box: &WorldBox) -> (usize, Diff) {
    let k = if a_box.overlap(b_box, 0) <= a_box.overlap(b_box, 1) { 0 } else { 1 };
    let (oa, ob) = (a_box.center[k] - a_prim.center[k], b_box.center[k] - b_prim.center[k]);
    let reach = a_box.half[k] + b_box.half[k];
    if a_box.center[k] <= b_box.center[k] {
        (k, Diff { i: a, j: b, bound: ob - oa - reach })
    } else {
        (k, Diff { i: b, j: a, bound: oa - ob - reach })
    }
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

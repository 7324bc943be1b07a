//! The exact static check, beyond the paper's linear constraints: does a structure stand?
//!
//! Each primitive is a rigid body under gravity, resting on its supports (the table, or the
//! primitives its operator named) over the rectangle where its bottom face meets their top
//! faces. The structure stands if contact forces exist at the corners of those rectangles,
//! pushing (never pulling) and within the friction cone, that hold every body in
//! equilibrium: a linear feasibility problem, solved by clarabel. The rectangles are first
//! shrunk by the stability margin, so a structure that passes keeps its centres of mass at
//! least that far inside their support regions. With `check_prefixes` every intermediate
//! structure of the build order is checked, since the arm builds them all. Bodies that do not
//! touch share no force, so each prefix needs an LP only over the group of touching
//! primitives its newest step joins; a search remembers the prefixes found standing
//! ([`Standing`]).

use std::collections::HashSet;

use nalgebra::Vector3;

use crate::convex::{Program, Row, SolveError};
use crate::positions::Placement;
use crate::problem::Problem;
use crate::strips::{State, Support};

const GRAVITY: f64 = 9.81;

/// The answer of the check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stability {
    Stands,
    /// The structure made of the first `steps` steps falls (or its contacts are missing).
    Falls {
        steps: usize,
    },
}

/// Checks the complete structure, and with `prefixes` every structure on the way to it.
pub fn check(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    friction: f64,
    margin: f64,
    prefixes: bool,
) -> Stability {
    Standing::new(friction, margin, prefixes).check(problem, state, placement)
}

/// [`check`] for many candidates of one problem, remembering the structures found standing,
/// each by its exact contents: the steps' primitives, supports and yaws, and their centres to
/// the bit. One search checks many candidates that share their first steps (a polished build
/// differs from the one it came from in one primitive), and an unchanged prefix needs no
/// second LP.
#[derive(Clone, Debug)]
pub struct Standing {
    friction: f64,
    margin: f64,
    prefixes: bool,
    standing: HashSet<Vec<u64>>,
}

/// Words describing one step of a placed build, for [`Standing`].
const WORDS_PER_STEP: usize = 5;

impl Standing {
    pub fn new(friction: f64, margin: f64, prefixes: bool) -> Standing {
        Standing { friction, margin, prefixes, standing: HashSet::new() }
    }

    /// [`check`], skipping the structures already found standing and remembering those
    /// found now.
    pub fn check(&mut self, problem: &Problem, state: &State, placement: &Placement) -> Stability {
        let (friction, margin) = (self.friction, self.margin);
        let n = state.steps.len();
        if !self.prefixes {
            return if stands(problem, state, placement, n, friction, margin) {
                Stability::Stands
            } else {
                Stability::Falls { steps: n }
            };
        }
        let mut key = Vec::with_capacity(WORDS_PER_STEP * n);
        for step in &state.steps {
            let (kind, a, b) = match step.support {
                Support::Table => (0, 0, 0),
                Support::On(b) => (1, b, 0),
                Support::Along { axis, low, high } => (2 + axis.index() as u64, low, high),
            };
            let c = placement.centers[step.prim as usize];
            key.extend([
                u64::from(step.prim) | kind << 8 | u64::from(a) << 16 | u64::from(b) << 24,
                u64::from(step.rotated),
                c.x.to_bits(),
                c.y.to_bits(),
                c.z.to_bits(),
            ]);
        }
        // A prefix of k steps is known by its first k steps' words.
        // Bodies in different groups of touching primitives share no force: a structure stands
        // if each group does. So once the first k − 1 steps stand, the first k do if the group
        // the k-th step joins does; the others are as they were. One on the table is alone in
        // its group (nothing rests on the newest step yet), and stands: its centre of mass is
        // the middle of its contact.
        for k in 1..=n {
            let prefix = &key[..WORDS_PER_STEP * k];
            if self.standing.contains(prefix) {
                continue;
            }
            let on_table = state.steps[k - 1].support == Support::Table;
            if !on_table && !stands_in(problem, state, placement, k, Some(&group_of(state, k)), friction, margin) {
                return Stability::Falls { steps: k };
            }
            self.standing.insert(prefix.to_vec());
        }
        Stability::Stands
    }
}

/// Which of the first `k` steps touch the `k`-th, through the primitives they rest on or
/// that rest on them (not through the table).
fn group_of(state: &State, k: usize) -> Vec<bool> {
    let steps = &state.steps[..k];
    let step_of = |prim: u8| steps.iter().position(|s| s.prim == prim);
    let mut group = vec![false; k];
    group[k - 1] = true;
    let mut grew = true;
    while grew {
        grew = false;
        for (i, step) in steps.iter().enumerate() {
            for j in step.support.supports().filter_map(step_of) {
                if group[i] != group[j] {
                    (group[i], group[j]) = (true, true);
                    grew = true;
                }
            }
        }
    }
    group
}

struct Contact {
    upper: usize,
    /// `None`: the table.
    lower: Option<usize>,
    corners: [Vector3<f64>; 4],
}

/// Whether the first `k` steps stand.
pub fn stands(problem: &Problem, state: &State, placement: &Placement, k: usize, friction: f64, margin: f64) -> bool {
    stands_in(problem, state, placement, k, None, friction, margin)
}

/// Whether the bodies of `group` (all of the first `k` steps if `None`) stand, given that
/// none of them touches a body outside it except the table.
fn stands_in(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    k: usize,
    group: Option<&[bool]>,
    friction: f64,
    margin: f64,
) -> bool {
    let steps = &state.steps[..k];
    let body_of = |prim: u8| steps.iter().position(|s| s.prim == prim);
    let member = |b: usize| group.is_none_or(|g| g[b]);
    let mut contacts = Vec::new();
    for (b, step) in steps.iter().enumerate().filter(|&(b, _)| member(b)) {
        let upper = placement.world_box(problem, state, step.prim);
        let lowers: Vec<Option<u8>> = match step.support {
            Support::Table => vec![None],
            _ => step.support.supports().map(Some).collect(),
        };
        for lower in lowers {
            let (lo, hi) = match lower {
                None => ([upper.min(0), upper.min(1)], [upper.max(0), upper.max(1)]),
                Some(l) => {
                    let lb = placement.world_box(problem, state, l);
                    (
                        [upper.min(0).max(lb.min(0)), upper.min(1).max(lb.min(1))],
                        [upper.max(0).min(lb.max(0)), upper.max(1).min(lb.max(1))],
                    )
                }
            };
            if hi[0] - lo[0] <= 0.0 || hi[1] - lo[1] <= 0.0 {
                return false;
            }
            let lower_body = match lower {
                None => None,
                Some(l) => match body_of(l) {
                    Some(i) => Some(i),
                    None => return false,
                },
            };
            let shrink = |k: usize| margin.min(0.45 * (hi[k] - lo[k]));
            let (x0, x1) = (lo[0] + shrink(0), hi[0] - shrink(0));
            let (y0, y1) = (lo[1] + shrink(1), hi[1] - shrink(1));
            let z = upper.bottom();
            contacts.push(Contact {
                upper: b,
                lower: lower_body,
                corners: [
                    Vector3::new(x0, y0, z),
                    Vector3::new(x1, y0, z),
                    Vector3::new(x1, y1, z),
                    Vector3::new(x0, y1, z),
                ],
            });
        }
    }
    // Variables: (fx, fy, fn) per corner, the force the lower body exerts on the upper one.
    let var = |c: usize, corner: usize, axis: usize| 3 * (4 * c + corner) + axis;
    let mut prog = Program::new(3 * 4 * contacts.len());
    prog.p_diag = vec![1e-3; prog.n];
    let mu = friction / std::f64::consts::SQRT_2;
    for c in 0..contacts.len() {
        for corner in 0..4 {
            let (fx, fy, fz) = (var(c, corner, 0), var(c, corner, 1), var(c, corner, 2));
            prog.inequalities.push(Row::new(&[(fz, -1.0)], 0.0));
            for f in [fx, fy] {
                prog.inequalities.push(Row::new(&[(f, 1.0), (fz, -mu)], 0.0));
                prog.inequalities.push(Row::new(&[(f, -1.0), (fz, -mu)], 0.0));
            }
        }
    }
    for (b, step) in steps.iter().enumerate().filter(|&(b, _)| member(b)) {
        let prim = step.prim as usize;
        let mass = problem.types[problem.prims[prim].ty].mass_kg;
        let com = placement.centers[prim];
        let mut rows: [Vec<(usize, f64)>; 6] = Default::default();
        for (c, contact) in contacts.iter().enumerate() {
            let sign = if contact.upper == b {
                1.0
            } else if contact.lower == Some(b) {
                -1.0
            } else {
                continue;
            };
            for (corner, p) in contact.corners.iter().enumerate() {
                let r = p - com;
                let (fx, fy, fz) = (var(c, corner, 0), var(c, corner, 1), var(c, corner, 2));
                rows[0].push((fx, sign));
                rows[1].push((fy, sign));
                rows[2].push((fz, sign));
                // r × F = (ry fz − rz fy, rz fx − rx fz, rx fy − ry fx)
                rows[3].extend([(fz, sign * r.y), (fy, -sign * r.z)]);
                rows[4].extend([(fx, sign * r.z), (fz, -sign * r.x)]);
                rows[5].extend([(fy, sign * r.x), (fx, -sign * r.y)]);
            }
        }
        for (i, terms) in rows.into_iter().enumerate() {
            let rhs = if i == 2 { mass * GRAVITY } else { 0.0 };
            prog.equalities.push(Row { terms, rhs });
        }
    }
    match prog.solve() {
        Ok(_) => true,
        Err(SolveError::Infeasible) | Err(SolveError::Numerical(_)) => false,
    }
}

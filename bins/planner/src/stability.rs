//! The exact static check, beyond the paper's linear constraints: does a structure stand?
//!
//! Each primitive is a rigid body under gravity, resting on its supports (the table, or the
//! primitives its operator named) over the rectangle where its bottom face meets their top
//! faces. The structure stands if contact forces exist at the corners of those rectangles,
//! pushing (never pulling) and within the friction cone, that hold every body in
//! equilibrium: a linear feasibility problem, solved by the simplex method
//! ([`crate::simplex`]). The rectangles are first shrunk by the stability margin, so a
//! structure that passes keeps its centres of mass at least that far inside their support
//! regions. With `check_prefixes` every intermediate
//! structure of the build order is checked, since the arm builds them all. Bodies that do not
//! touch share no force, so each prefix needs checking only over the group of touching
//! primitives its newest step joins; a search remembers the prefixes found standing
//! ([`Standing`]).
//!
//! Most groups need no LP: before it, each body's load is passed down by vertical pushes
//! alone, a bridge's split between its two supports ([`stands_without_friction`]). A
//! structure held up that way stands (friction only adds to what the LP may use), so only
//! those it cannot hold go to the LP. On the rollouts' builds it answers for 98 % of the
//! structures that stand.

use std::collections::HashSet;

use nalgebra::{Vector2, Vector3};

use crate::positions::Placement;
use crate::problem::Problem;
use crate::simplex::Equations;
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
/// second check.
#[derive(Clone, Debug)]
pub struct Standing {
    friction: f64,
    margin: f64,
    prefixes: bool,
    /// Every group by the LP, without the test without friction first: the baseline the
    /// benches compare against.
    lp_only: bool,
    standing: HashSet<Vec<u64>>,
}

/// Words describing one step of a placed build, for [`Standing`].
const WORDS_PER_STEP: usize = 5;

impl Standing {
    pub fn new(friction: f64, margin: f64, prefixes: bool) -> Standing {
        Standing { friction, margin, prefixes, lp_only: false, standing: HashSet::new() }
    }

    /// [`Standing::new`], deciding every group by the LP alone: the baseline of the
    /// test without friction, for the benches.
    pub fn lp_only(friction: f64, margin: f64, prefixes: bool) -> Standing {
        Standing { lp_only: true, ..Standing::new(friction, margin, prefixes) }
    }

    /// [`check`], skipping the structures already found standing and remembering those
    /// found now.
    pub fn check(&mut self, problem: &Problem, state: &State, placement: &Placement) -> Stability {
        let (friction, margin, lp_only) = (self.friction, self.margin, self.lp_only);
        let n = state.steps.len();
        if !self.prefixes {
            return if stands_in(problem, state, placement, n, None, friction, margin, lp_only) {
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
            let group = group_of(state, k);
            if !on_table && !stands_in(problem, state, placement, k, Some(&group), friction, margin, lp_only) {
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
    /// Where the forces act: the contact rectangle shrunk by the margin,
    /// `(x0, y0)..(x1, y1)`, at height `z`.
    lo: Vector2<f64>,
    hi: Vector2<f64>,
    z: f64,
}

impl Contact {
    fn corners(&self) -> [Vector3<f64>; 4] {
        let (lo, hi, z) = (self.lo, self.hi, self.z);
        [
            Vector3::new(lo.x, lo.y, z),
            Vector3::new(hi.x, lo.y, z),
            Vector3::new(hi.x, hi.y, z),
            Vector3::new(lo.x, hi.y, z),
        ]
    }

    /// The sign of its force on body `b`: the lower body pushes the upper one up (+1) and is
    /// pushed down (−1); `None` if `b` is neither.
    fn sign_on(&self, b: usize) -> Option<f64> {
        if self.upper == b {
            Some(1.0)
        } else if self.lower == Some(b) {
            Some(-1.0)
        } else {
            None
        }
    }

    /// Whether a vertical force at `p` can be made of pushes at the corners (to within
    /// [`EDGE_TOLERANCE_M`]).
    fn holds(&self, p: &Vector2<f64>) -> bool {
        let t = EDGE_TOLERANCE_M;
        self.lo.x - t <= p.x && p.x <= self.hi.x + t && self.lo.y - t <= p.y && p.y <= self.hi.y + t
    }
}

/// Whether the first `k` steps stand.
pub fn stands(problem: &Problem, state: &State, placement: &Placement, k: usize, friction: f64, margin: f64) -> bool {
    stands_in(problem, state, placement, k, None, friction, margin, false)
}

/// Whether the bodies of `group` (all of the first `k` steps if `None`) stand, given that
/// none of them touches a body outside it except the table: first without friction
/// ([`stands_without_friction`], no LP) unless `lp_only`, and failing that by the LP.
#[allow(clippy::too_many_arguments)]
fn stands_in(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    k: usize,
    group: Option<&[bool]>,
    friction: f64,
    margin: f64,
    lp_only: bool,
) -> bool {
    let steps = &state.steps[..k];
    let member = |b: usize| group.is_none_or(|g| g[b]);
    let Some(contacts) = contacts(problem, state, placement, k, &member, margin) else { return false };
    (!lp_only && stands_without_friction(problem, state, placement, k, &member, &contacts))
        || stands_by_lp(problem, steps, placement, &member, &contacts, friction)
}

/// The contacts of the bodies of the first `k` steps for which `member` holds, each with
/// what carries it; `None` if one misses its support (no overlap, or a support not built).
fn contacts(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    k: usize,
    member: &dyn Fn(usize) -> bool,
    margin: f64,
) -> Option<Vec<Contact>> {
    let steps = &state.steps[..k];
    let body_of = |prim: u8| steps.iter().position(|s| s.prim == prim);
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
                return None;
            }
            let lower_body = match lower {
                None => None,
                Some(l) => Some(body_of(l)?),
            };
            let shrink = |k: usize| margin.min(0.45 * (hi[k] - lo[k]));
            contacts.push(Contact {
                upper: b,
                lower: lower_body,
                lo: Vector2::new(lo[0] + shrink(0), lo[1] + shrink(1)),
                hi: Vector2::new(hi[0] - shrink(0), hi[1] - shrink(1)),
                z: upper.bottom(),
            });
        }
    }
    Some(contacts)
}

/// Whether the bodies stand on vertical pushes alone, passing each body's load (its weight
/// and what it carries) down to what carries it: a sufficient test, without an LP. Friction
/// only adds to what vertical pushes can hold (a solution without friction is one of the
/// LP's), so a structure that passes stands; one that fails may still stand, by friction or
/// by another split of a bridge's load, and goes to the LP.
///
/// The bodies are taken from the last built down (what a body carries was built after it).
/// A body on one support stands if its load's centre lies in the contact; a bridge, if the
/// centre lies in the convex hull of its two, between which its load is then split
/// ([`split`]).
fn stands_without_friction(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    k: usize,
    member: &dyn Fn(usize) -> bool,
    contacts: &[Contact],
) -> bool {
    // Per body: the load's mass and its first moment (mass times horizontal position).
    let mut mass = vec![0.0; k];
    let mut moment = vec![Vector2::zeros(); k];
    for (b, step) in state.steps[..k].iter().enumerate().filter(|&(b, _)| member(b)) {
        let prim = step.prim as usize;
        mass[b] = problem.types[problem.prims[prim].ty].mass_kg;
        moment[b] = placement.centers[prim].xy() * mass[b];
    }
    for b in (0..k).rev().filter(|&b| member(b)) {
        let under: Vec<&Contact> = contacts.iter().filter(|c| c.upper == b).collect();
        let (m, centre) = (mass[b], moment[b] / mass[b]);
        let shares: Vec<(&Contact, f64, Vector2<f64>)> = match under[..] {
            [one] if one.holds(&centre) => vec![(one, m, centre)],
            [first, second] => match split(first, second, &centre) {
                Some((share, p, q)) => vec![(first, m * share, p), (second, m * (1.0 - share), q)],
                None => return false,
            },
            _ => return false,
        };
        for (contact, m, at) in shares {
            if let Some(l) = contact.lower {
                mass[l] += m;
                moment[l] += at * m;
            }
        }
    }
    true
}

/// A bridge's load at `centre` split between its two contacts: the share the first takes,
/// and where on each it acts, if the centre lies in their convex hull. The shares that can
/// be are those `λ` for which the centre lies in the rectangle `λ·first + (1 − λ)·second`
/// (a Minkowski sum, axis by axis); of them the middle one is taken, and each contact's
/// force acts at the same relative place in its rectangle.
fn split(first: &Contact, second: &Contact, centre: &Vector2<f64>) -> Option<(f64, Vector2<f64>, Vector2<f64>)> {
    let t = EDGE_TOLERANCE_M;
    let (mut low, mut high) = (0.0f64, 1.0f64);
    // λ·a ≤ r, for each edge of the sum: its low edge below the centre, its high above.
    let mut bound = |a: f64, r: f64| {
        if a > 0.0 {
            high = high.min(r / a);
        } else if a < 0.0 {
            low = low.max(r / a);
        } else if r < 0.0 {
            high = -1.0;
        }
    };
    for k in 0..2 {
        bound(first.lo[k] - second.lo[k], centre[k] - second.lo[k] + t);
        bound(second.hi[k] - first.hi[k], second.hi[k] - centre[k] + t);
    }
    if low > high {
        return None;
    }
    let share = (low + high) / 2.0;
    let (mut p, mut q) = (first.lo, second.lo);
    for k in 0..2 {
        let sum_lo = share * first.lo[k] + (1.0 - share) * second.lo[k];
        let sum_hi = share * first.hi[k] + (1.0 - share) * second.hi[k];
        let at = if sum_hi > sum_lo { ((centre[k] - sum_lo) / (sum_hi - sum_lo)).clamp(0.0, 1.0) } else { 0.0 };
        p[k] = first.lo[k] + at * (first.hi[k] - first.lo[k]);
        q[k] = second.lo[k] + at * (second.hi[k] - second.lo[k]);
    }
    Some((share, p, q))
}

/// How far outside a contact (already shrunk by the margin) a load's centre may fall and
/// still count as inside it (m). The position QP puts centres of mass on the margin's edge,
/// and rounding lands them 1e-17 m either side; a nanometre is nothing beside a margin of
/// millimetres.
const EDGE_TOLERANCE_M: f64 = 1e-9;

/// Whether contact forces within the friction cones hold every member body in equilibrium:
/// the LP, as a system in nonnegative unknowns ([`crate::simplex`]). The force a lower body
/// exerts on an upper one at a corner of their contact lies in the friction pyramid
/// `|fx|, |fy| ≤ μ/√2 · fz`, the cone spanned by its four edges `(±μ/√2, ±μ/√2, 1)`: the
/// unknowns are each corner's pushes along those four.
fn stands_by_lp(
    problem: &Problem,
    steps: &[crate::strips::Action],
    placement: &Placement,
    member: &dyn Fn(usize) -> bool,
    contacts: &[Contact],
    friction: f64,
) -> bool {
    let mu = friction / std::f64::consts::SQRT_2;
    let edges = [
        Vector3::new(mu, mu, 1.0),
        Vector3::new(mu, -mu, 1.0),
        Vector3::new(-mu, mu, 1.0),
        Vector3::new(-mu, -mu, 1.0),
    ];
    let unknown = |c: usize, corner: usize, edge: usize| 16 * c + 4 * corner + edge;
    let mut system = Equations::new(16 * contacts.len());
    for (b, step) in steps.iter().enumerate().filter(|&(b, _)| member(b)) {
        let prim = step.prim as usize;
        let mass = problem.types[problem.prims[prim].ty].mass_kg;
        let com = placement.centers[prim];
        // Per unknown touching the body: the force and the torque about its centre of mass
        // that a unit push along it gives the body.
        let mut wrenches: Vec<(usize, Vector3<f64>, Vector3<f64>)> = Vec::new();
        for (c, contact) in contacts.iter().enumerate() {
            let Some(sign) = contact.sign_on(b) else { continue };
            for (corner, p) in contact.corners().iter().enumerate() {
                let r = p - com;
                for (e, edge) in edges.iter().enumerate() {
                    let force = edge * sign;
                    wrenches.push((unknown(c, corner, e), force, r.cross(&force)));
                }
            }
        }
        for axis in 0..3 {
            let weight = if axis == 2 { mass * GRAVITY } else { 0.0 };
            system.push(wrenches.iter().map(|w| (w.0, w.1[axis])), weight);
        }
        for axis in 0..3 {
            system.push(wrenches.iter().map(|w| (w.0, w.2[axis])), 0.0);
        }
    }
    system.solvable()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::positions::{Rigour, place_as};
    use crate::search::random_build;
    use crate::settings::Settings;
    use crate::suite;

    /// Every prefix of 40 random builds of each of `scenes` that the positions place, with its
    /// contacts: `visit(problem, build, placement, k, contacts)`, `k` the prefix's steps.
    fn each_prefix(
        scenes: &[crate::synth::Synthesized],
        settings: &Settings,
        mut visit: impl FnMut(&Problem, &State, &Placement, usize, &[Contact]),
    ) {
        let margin = settings.planner.stability_margin_m;
        for scene in scenes {
            let problem = Problem::new(&scene.scene, settings).unwrap();
            for seed in 0..40 {
                let state = random_build(&problem, settings, seed);
                let Ok(p) = place_as(&problem, settings, &state, Rigour::Paper) else { continue };
                let built = state.reordered(&problem, &p.order);
                let p = Placement { order: (0..built.steps.len()).collect(), ..p };
                for k in 1..=built.steps.len() {
                    let all = |_: usize| true;
                    let Some(contacts) = contacts(&problem, &built, &p, k, &all, margin) else { continue };
                    visit(&problem, &built, &p, k, &contacts);
                }
            }
        }
    }

    /// The test without friction is sufficient: whatever it finds standing, the LP does too.
    /// And it answers for most of what stands, bridges included, so that most checks need
    /// no LP.
    #[test]
    fn what_stands_without_friction_stands_by_the_lp() {
        let settings = Settings::default().with(|p| p.use_foreground_mask = false);
        let friction = settings.planner.friction;
        let (mut checked, mut by_lp, mut without_friction, mut bridged) = (0, 0, 0, 0);
        let scenes =
            [suite::paper_structures().swap_remove(2).synth, suite::generated(29).synth, suite::generated(17).synth];
        each_prefix(&scenes, &settings, |problem, built, p, k, contacts| {
            let all = |_: usize| true;
            let lp = stands_by_lp(problem, &built.steps[..k], p, &all, contacts, friction);
            let vertical = stands_without_friction(problem, built, p, k, &all, contacts);
            assert!(lp || !vertical, "{k} steps of {built:?}: stands without friction, falls by the LP");
            checked += 1;
            by_lp += usize::from(lp);
            without_friction += usize::from(vertical);
            let has_bridge = built.steps[..k].iter().any(|s| s.support.supports().count() == 2);
            bridged += usize::from(vertical && has_bridge);
        });
        assert!(by_lp + 100 < checked, "too few fall: {by_lp} of {checked} stand");
        assert!(10 * without_friction >= 9 * by_lp, "{without_friction} of {by_lp} answered without the LP");
        assert!(bridged > 50, "only {bridged} bridged structures answered without the LP");
    }

    /// The LP as this check first posed it, for clarabel's interior-point method: each
    /// corner's force `(fx, fy, fz)` with `fz ≥ 0` and `|fx|, |fy| ≤ μ/√2 · fz`.
    fn stands_by_clarabel(
        problem: &Problem,
        steps: &[crate::strips::Action],
        placement: &Placement,
        contacts: &[Contact],
        friction: f64,
    ) -> bool {
        use crate::convex::{Program, Row};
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
        for (b, step) in steps.iter().enumerate() {
            let prim = step.prim as usize;
            let mass = problem.types[problem.prims[prim].ty].mass_kg;
            let com = placement.centers[prim];
            let mut rows: [Vec<(usize, f64)>; 6] = Default::default();
            for (c, contact) in contacts.iter().enumerate() {
                let Some(sign) = contact.sign_on(b) else { continue };
                for (corner, p) in contact.corners().iter().enumerate() {
                    let r = p - com;
                    let (fx, fy, fz) = (var(c, corner, 0), var(c, corner, 1), var(c, corner, 2));
                    rows[0].push((fx, sign));
                    rows[1].push((fy, sign));
                    rows[2].push((fz, sign));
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
        prog.solve().is_ok()
    }

    /// The simplex method gives the LP's answer, as clarabel does, on every structure of
    /// random builds of three scenes (1 688 stand, 49 of them by friction alone, and 112 fall).
    #[test]
    fn the_simplex_answers_as_the_interior_point_method_does() {
        let settings = Settings::default().with(|p| p.use_foreground_mask = false);
        let friction = settings.planner.friction;
        let (mut stand, mut fall, mut by_friction) = (0, 0, 0);
        let scenes =
            [suite::paper_structures().swap_remove(1).synth, suite::generated(6).synth, suite::generated(17).synth];
        each_prefix(&scenes, &settings, |problem, built, p, k, contacts| {
            let all = |_: usize| true;
            let steps = &built.steps[..k];
            let simplex = stands_by_lp(problem, steps, p, &all, contacts, friction);
            let clarabel = stands_by_clarabel(problem, steps, p, contacts, friction);
            assert_eq!(simplex, clarabel, "{k} steps of {built:?}");
            stand += usize::from(simplex);
            fall += usize::from(!simplex);
            by_friction += usize::from(simplex && !stands_without_friction(problem, built, p, k, &all, contacts));
        });
        assert!(stand > 100 && fall > 100, "{stand} stand, {fall} fall");
        assert!(by_friction >= 10, "only {by_friction} of {stand} stand by friction alone");
    }
}

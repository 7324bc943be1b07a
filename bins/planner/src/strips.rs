//! The STRIPS domain of the paper: predicates over the primitives and the operators that
//! change them.
//!
//! A state is the build so far. Its predicates are read off it: OnTable(a) (`Support::Table`),
//! On(a, b), OnAlongX(a, b, c) and OnAlongY(a, b, c) (a step's support), Rot(a) (the step's
//! `rotated`), and Clear(b) (nothing rests on b yet). The operators PutOn(a, table),
//! PutOn(a, b), PutOnAlongX(a, b, c) and PutOnAlongY(a, b, c) apply to a primitive not moved
//! yet, and Rotate(a) is folded into them as their `rotated` flag, so that one operator moves
//! one primitive. Supports must be Clear. Each operator also says which detection, if any,
//! the primitive matches.
//!
//! Operators that give a physically infeasible structure, or contradict the detections, are
//! filtered out as the paper does. Only tests that are certain are used: the height of a
//! primitive follows exactly from its supports, and positions may move by at most
//! `epsilon_m` from a detection they match. With `gripper_clearance`, a bridge is refused
//! whose supports the hand cannot place as far apart as the bridge lets them stand
//! ([`crate::hand::Hand::room_beside`]): the fingers that place the second would touch the
//! first.

use copycell_geometry::{Axis, WorldBox};
use nalgebra::{Vector2, Vector3};

use crate::hand::Hand;
use crate::problem::{MAX_PRIMITIVES, Problem, subset_sums};
use crate::settings::Settings;

const NONE: u8 = u8::MAX;

/// What a primitive rests on. For a bridge, `low` is the support at the lower coordinate
/// along `axis`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Support {
    Table,
    On(u8),
    Along { axis: Axis, low: u8, high: u8 },
}

impl Support {
    pub fn supports(&self) -> impl Iterator<Item = u8> {
        let (a, b) = match *self {
            Support::Table => (None, None),
            Support::On(b) => (Some(b), None),
            Support::Along { low, high, .. } => (Some(low), Some(high)),
        };
        a.into_iter().chain(b)
    }

    /// The same support with each primitive `p` it names replaced by `f(p)`.
    pub fn renamed(self, f: impl Fn(u8) -> u8) -> Support {
        match self {
            Support::Table => Support::Table,
            Support::On(b) => Support::On(f(b)),
            Support::Along { axis, low, high } => Support::Along { axis, low: f(low), high: f(high) },
        }
    }
}

/// One operator: move primitive `prim`, rotated or not, onto `support`, matching `target`
/// (an index into `Problem::targets`) or inferred.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Action {
    pub prim: u8,
    pub target: Option<u8>,
    pub rotated: bool,
    pub support: Support,
}

/// A primitive to move next, with the detection it will match and its yaw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    pub prim: u8,
    pub target: Option<u8>,
    pub rotated: bool,
}

/// The three shapes of support.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SupportKind {
    Table,
    On,
    Along,
}

impl SupportKind {
    pub const ALL: [SupportKind; 3] = [SupportKind::Table, SupportKind::On, SupportKind::Along];
}

/// The limits the operator filter applies.
#[derive(Clone, Copy, Debug)]
pub struct Rules {
    pub margin: f64,
    pub min_contact: f64,
    pub epsilon: f64,
    /// The hand whose fingers the supports must leave room for (`gripper_clearance`).
    pub hand: Option<Hand>,
}

impl Rules {
    pub fn new(problem: &Problem, settings: &Settings) -> Rules {
        Rules {
            margin: settings.planner.stability_margin_m,
            min_contact: settings.planner.min_contact_m,
            epsilon: problem.epsilon_m,
            hand: settings.planner.gripper_clearance.then(|| Hand::new(settings)),
        }
    }
}

/// The build so far.
#[derive(Clone, Debug)]
pub struct State {
    pub steps: Vec<Action>,
    placed: u64,
    claimed: u64,
    clear: u64,
    /// Centre heights of placed primitives.
    z: [f64; MAX_PRIMITIVES],
    rotated: [bool; MAX_PRIMITIVES],
    /// For a primitive put on one other, that one (the paper's column).
    below: [u8; MAX_PRIMITIVES],
    /// The target a placed primitive matches.
    target: [u8; MAX_PRIMITIVES],
}

impl State {
    pub fn new() -> State {
        State {
            steps: Vec::new(),
            placed: 0,
            claimed: 0,
            clear: 0,
            z: [0.0; MAX_PRIMITIVES],
            rotated: [false; MAX_PRIMITIVES],
            below: [NONE; MAX_PRIMITIVES],
            target: [NONE; MAX_PRIMITIVES],
        }
    }

    pub fn is_complete(&self, problem: &Problem) -> bool {
        self.steps.len() == problem.n()
    }

    pub fn is_placed(&self, prim: u8) -> bool {
        self.placed & (1 << prim) != 0
    }

    /// The centre height of a placed primitive.
    pub fn z(&self, prim: u8) -> f64 {
        self.z[prim as usize]
    }

    pub fn rotated(&self, prim: u8) -> bool {
        self.rotated[prim as usize]
    }

    /// Whether `prim` is placed with nothing resting on it yet (the paper's Clear).
    pub fn is_clear(&self, prim: u8) -> bool {
        self.clear & (1 << prim) != 0
    }

    /// The chain of primitives under `prim` reached through single supports, `prim` first.
    pub fn column(&self, prim: u8) -> impl Iterator<Item = u8> + '_ {
        std::iter::successors(Some(prim), |&p| Some(self.below[p as usize]).filter(|&b| b != NONE))
    }

    /// The height of a placed primitive's top.
    pub fn top(&self, problem: &Problem, prim: u8) -> f64 {
        self.z[prim as usize] + problem.types[problem.prims[prim as usize].ty].size.z / 2.0
    }

    fn half(&self, problem: &Problem, prim: u8) -> Vector3<f64> {
        problem.types[problem.prims[prim as usize].ty].half(self.rotated[prim as usize])
    }

    /// The target a placed primitive matches, if any.
    pub fn target_of(&self, prim: u8) -> Option<u8> {
        Some(self.target[prim as usize]).filter(|&t| t != NONE)
    }

    /// The step that placed `prim`, if one did.
    pub fn step_of(&self, prim: u8) -> Option<Action> {
        self.steps.iter().find(|a| a.prim == prim).copied()
    }

    /// The primitives resting on `prim`, in order.
    pub fn resting_on(&self, prim: u8) -> Vec<u8> {
        let mut on: Vec<u8> =
            self.steps.iter().filter(|a| a.support.supports().any(|b| b == prim)).map(|a| a.prim).collect();
        on.sort_unstable();
        on
    }

    /// How far `action`'s detection would sit, horizontally, from the middle of its supports
    /// when all of them are detected primitives; 0 when one is inferred (its place is free
    /// to follow) or the action matches nothing.
    pub fn off_centre(&self, problem: &Problem, action: &Action) -> f64 {
        let Some(t) = action.target else { return 0.0 };
        let (mut sum, mut n) = (Vector2::zeros(), 0usize);
        for b in action.support.supports() {
            match self.anchor(problem, b) {
                Some(xy) => sum += xy,
                None => return 0.0,
            }
            n += 1;
        }
        if n == 0 { 0.0 } else { (problem.targets[t as usize].position.xy() - sum / n as f64).norm() }
    }

    fn anchor(&self, problem: &Problem, prim: u8) -> Option<Vector2<f64>> {
        let t = self.target[prim as usize];
        (t != NONE).then(|| problem.targets[t as usize].position.xy())
    }

    /// The same build with its steps in `order` (indices into `steps`; supports first).
    pub fn reordered(&self, problem: &Problem, order: &[usize]) -> State {
        let mut state = State::new();
        for &i in order {
            state.apply(problem, self.steps[i]);
        }
        state
    }

    /// The centre height `action` would give its primitive.
    pub fn height_of(&self, problem: &Problem, action: &Action) -> f64 {
        let own = problem.types[problem.prims[action.prim as usize].ty].size.z / 2.0;
        match action.support {
            Support::Table => problem.table_z + own,
            Support::On(b) | Support::Along { low: b, .. } => self.top(problem, b) + own,
        }
    }

    pub fn apply(&mut self, problem: &Problem, action: Action) {
        let p = action.prim as usize;
        self.z[p] = self.height_of(problem, &action);
        self.rotated[p] = action.rotated;
        self.placed |= 1 << p;
        self.clear |= 1 << p;
        for s in action.support.supports() {
            self.clear &= !(1 << s);
        }
        if let Support::On(b) = action.support {
            self.below[p] = b;
        }
        if let Some(t) = action.target {
            self.target[p] = t;
            self.claimed |= 1 << t;
        }
        self.steps.push(action);
    }

    /// What can be moved next: the first unplaced primitive of each type, matching each
    /// unclaimed target of its type, or inferred (either way round, unless its footprint is
    /// square). In a fixed order.
    pub fn items(&self, problem: &Problem, out: &mut Vec<Item>) {
        out.clear();
        for (ty, prims) in problem.prims_of_type.iter().enumerate() {
            let Some(&prim) = prims.iter().find(|&&p| !self.is_placed(p)) else { continue };
            let square = problem.types[ty].square;
            for (t, target) in problem.targets.iter().enumerate() {
                if target.ty == ty && self.claimed & (1 << t) == 0 {
                    out.push(Item { prim, target: Some(t as u8), rotated: target.rotated && !square });
                }
            }
            out.push(Item { prim, target: None, rotated: false });
            if !square {
                out.push(Item { prim, target: None, rotated: true });
            }
        }
    }

    /// How many unplaced primitives of type `ty` are left over once each open detection of
    /// the type has one: the ones free to be inferred without giving a detection up. A
    /// detection no stack can lift a primitive to ([`Problem::reachable`]) keeps none.
    pub fn spare(&self, problem: &Problem, ty: usize) -> usize {
        let unplaced = problem.prims_of_type[ty].iter().filter(|&&p| !self.is_placed(p)).count();
        let open = (0..problem.targets.len())
            .filter(|&t| problem.targets[t].ty == ty && self.claimed & (1 << t) == 0 && problem.is_reachable(t))
            .count();
        unplaced.saturating_sub(open)
    }

    /// Whether `action` places a primitive as inferred that an open detection of its type
    /// needs (its type has no spare primitive): allowed, but it gives a detection up.
    pub fn gives_up_a_detection(&self, problem: &Problem, action: &Action) -> bool {
        action.target.is_none() && self.spare(problem, problem.prims[action.prim as usize].ty) == 0
    }

    /// The tops an inferred primitive could usefully give a support: the bottom of a
    /// detection not placed yet (with `lowest_only`, of the lowest ones), less the height of
    /// some stack of the inferred primitives still to place. Empty when there are too many
    /// stacks to list.
    pub fn wanted_tops(&self, problem: &Problem, lowest_only: bool, out: &mut Vec<f64>) {
        out.clear();
        // The inferred primitives left: per type, the unplaced ones beyond its open detections.
        let mut spare = Vec::new();
        for ty in 0..problem.types.len() {
            spare.extend(std::iter::repeat_n(problem.types[ty].size.z, self.spare(problem, ty)));
        }
        let bottoms = problem
            .targets
            .iter()
            .enumerate()
            .filter(|&(t, _)| self.claimed & (1 << t) == 0)
            .map(|(_, target)| target.position.z - problem.types[target.ty].size.z / 2.0);
        let highest = bottoms.clone().fold(problem.table_z, f64::max);
        let lowest = bottoms.clone().fold(f64::INFINITY, f64::min);
        let Some(stacks) = subset_sums(&spare, highest - problem.table_z) else { return };
        for bottom in bottoms.filter(|b| !lowest_only || *b <= lowest + 1e-3) {
            out.extend(stacks.iter().map(|s| bottom - s).filter(|&top| top > problem.table_z));
        }
    }

    /// The top `action` would give its primitive.
    pub fn top_after(&self, problem: &Problem, action: &Action) -> f64 {
        self.height_of(problem, action) + problem.types[problem.prims[action.prim as usize].ty].size.z / 2.0
    }

    /// The admissible operators that move `item`, of one kind of support or of all, in a
    /// fixed order, appended to `out`. A matched primitive's height is known, so only
    /// supports at the right height are tried.
    pub fn supports_for(
        &self,
        problem: &Problem,
        rules: &Rules,
        item: Item,
        kind: Option<SupportKind>,
        out: &mut Vec<Action>,
    ) {
        let own = problem.types[problem.prims[item.prim as usize].ty].size.z / 2.0;
        let bottom = item.target.map(|t| problem.targets[t as usize].position.z - own);
        let at_height = |h: f64| bottom.is_none_or(|b| (h - b).abs() <= rules.epsilon);
        let mut clear = [0u8; MAX_PRIMITIVES];
        let mut count = 0;
        for b in 0..problem.n() as u8 {
            if self.clear & (1 << b) != 0 && at_height(self.top(problem, b)) {
                clear[count] = b;
                count += 1;
            }
        }
        let clear = &clear[..count];
        let mut consider = |support: Support| {
            let action = Action { prim: item.prim, target: item.target, rotated: item.rotated, support };
            if self.admissible(problem, rules, &action) {
                out.push(action);
            }
        };
        if kind.is_none_or(|k| k == SupportKind::Table) && at_height(problem.table_z) {
            consider(Support::Table);
        }
        if kind.is_none_or(|k| k == SupportKind::On) {
            for &b in clear {
                consider(Support::On(b));
            }
        }
        if kind.is_none_or(|k| k == SupportKind::Along) {
            for &low in clear {
                for &high in clear {
                    if low != high && (self.top(problem, low) - self.top(problem, high)).abs() <= 1e-9 {
                        for axis in Axis::BOTH {
                            consider(Support::Along { axis, low, high });
                        }
                    }
                }
            }
        }
    }

    /// Every admissible operator, in a fixed order, into `out`.
    pub fn actions(&self, problem: &Problem, rules: &Rules, out: &mut Vec<Action>) {
        out.clear();
        let mut items = Vec::new();
        self.items(problem, &mut items);
        for item in items {
            self.supports_for(problem, rules, item, None, out);
        }
    }

    /// Whether the rules' hand (every hand, without one) can place the two supports of a
    /// bridge along `axis`, `low` and `high`, one after the other in some order, standing as
    /// the stability constraints of a bridge reaching `reach` either way of its centre along
    /// the axis let them: side by side along it, no farther apart than the bridge spans less
    /// the minimum contact at each end, and across it within both supports' margins of the
    /// bridge's centre.
    fn supports_leave_room(&self, problem: &Problem, rules: &Rules, reach: f64, axis: Axis, low: u8, high: u8) -> bool {
        let Some(hand) = &rules.hand else { return true };
        let (k, o) = (axis.index(), axis.other().index());
        let (hl, hh) = (self.half(problem, low), self.half(problem, high));
        let nearest = hl[k] + hh[k];
        let farthest = nearest + 2.0 * (reach - rules.min_contact);
        let skew = hl[o] + hh[o] - 2.0 * rules.margin;
        // Quick, and most often enough: the supports can stand apart beyond the hand's reach.
        // (A problem built without gripper clearance has no reaches: the exact test then.)
        let reach_of = |p: u8| {
            problem
                .hand_reach
                .get(problem.prims[p as usize].ty)
                .map_or(f64::INFINITY, |r| r[usize::from(self.rotated[p as usize])][k])
        };
        if farthest >= (reach_of(high) + hl[k]).min(reach_of(low) + hh[k]) {
            return true;
        }
        let placed = |p: u8| WorldBox::new(Vector3::new(0.0, 0.0, self.z[p as usize]), self.half(problem, p));
        // The offset of the support placed first from the one placed second.
        [(high, low, (-farthest, -nearest)), (low, high, (nearest, farthest))].into_iter().any(
            |(second, first, along)| {
                let mut offsets = [(0.0, 0.0); 2];
                offsets[k] = along;
                offsets[o] = (-skew, skew);
                let size = &problem.types[problem.prims[second as usize].ty].size;
                hand.room_beside(size, self.rotated[second as usize], &placed(second), &placed(first), offsets)
            },
        )
    }

    /// The operator filter (see the module header).
    pub fn admissible(&self, problem: &Problem, rules: &Rules, action: &Action) -> bool {
        let eps = rules.epsilon;
        let slack = 2.0 * eps;
        let ty = problem.prims[action.prim as usize].ty;
        let half = problem.types[ty].half(action.rotated);
        let z = self.height_of(problem, action);
        let target = action.target.map(|t| &problem.targets[t as usize]);
        if let Some(t) = target
            && (z - t.position.z).abs() > eps
        {
            return false;
        }
        let at = target.map(|t| t.position.xy());
        match action.support {
            Support::Table => {}
            Support::On(b) => {
                let hb = self.half(problem, b);
                if hb.x <= rules.margin || hb.y <= rules.margin {
                    return false;
                }
                if let Some(p) = at {
                    for c in self.column(b) {
                        let hc = self.half(problem, c);
                        if let Some(e) = self.anchor(problem, c)
                            && (0..2).any(|k| (p[k] - e[k]).abs() > hc[k] - rules.margin + slack)
                        {
                            return false;
                        }
                    }
                }
            }
            Support::Along { axis, low, high } => {
                if (self.top(problem, low) - self.top(problem, high)).abs() > 1e-9 {
                    return false;
                }
                let (k, o) = (axis.index(), axis.other().index());
                let (hl, hh) = (self.half(problem, low), self.half(problem, high));
                if half[k] < rules.min_contact
                    || 2.0 * hl[k] < rules.min_contact
                    || 2.0 * hh[k] < rules.min_contact
                    || hl[o] <= rules.margin
                    || hh[o] <= rules.margin
                {
                    return false;
                }
                let (el, eh) = (self.anchor(problem, low), self.anchor(problem, high));
                if let (Some(el), Some(eh)) = (el, eh)
                    && eh[k] - el[k] < hl[k] + hh[k] - slack
                {
                    return false;
                }
                if let Some(p) = at {
                    if let Some(e) = el
                        && (p[k] < e[k] - hl[k] + rules.margin - slack
                            || (p[o] - e[o]).abs() > hl[o] - rules.margin + slack)
                    {
                        return false;
                    }
                    if let Some(e) = eh
                        && (p[k] > e[k] + hh[k] - rules.margin + slack
                            || (p[o] - e[o]).abs() > hh[o] - rules.margin + slack)
                    {
                        return false;
                    }
                }
                if !self.supports_leave_room(problem, rules, half[k], axis, low, high) {
                    return false;
                }
            }
        }
        // A matched primitive may not interpenetrate another matched one.
        if let Some(p) = at {
            let shrink = |h: Vector3<f64>| Vector3::new((h.x - eps).max(0.0), (h.y - eps).max(0.0), h.z);
            let new_box = WorldBox::new(Vector3::new(p.x, p.y, z), shrink(half));
            for q in 0..problem.n() as u8 {
                if let Some(e) = self.anchor(problem, q) {
                    let other = WorldBox::new(Vector3::new(e.x, e.y, self.z(q)), shrink(self.half(problem, q)));
                    if new_box.intersects(&other, 1e-9) {
                        return false;
                    }
                }
            }
        }
        true
    }
}

impl Default for State {
    fn default() -> Self {
        State::new()
    }
}

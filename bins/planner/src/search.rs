//! The search over build orders: Monte-Carlo tree search with UCT (the paper's §III-B), or
//! random search, both evaluating each complete candidate with [`crate::positions::place`]
//! and scoring it with [`crate::reward`].
//!
//! A rollout descends the tree by UCT (C = √2), expands one untried operator, then applies
//! random operators until every primitive is placed. Its reward is backpropagated. The search
//! stops at the first valid plan that matches every target that can be matched without
//! contradicting the image ([`crate::evidence`]), when the rollout budget is spent, when the
//! tree is exhausted, with `patience_rollouts` when no plan has matched more detections
//! for that many rollouts, or with `evidence_patience_rollouts` (once every target that can
//! be matched is) when the best plan has not improved for that many. Candidates that would
//! become the best
//! plan pass the exact static check first; one that falls is placed once more under the
//! stricter [`Rigour::LoadPaths`] constraints, and scores 0 if it still falls.
//!
//! Guided rollouts take an operator that matches a detection whenever one is admissible (the
//! paper's guidance). Beyond the paper, when every detection left is blocked for want of a
//! support, the inferred primitive placed next is one whose top a blocked detection could
//! rest on, directly or on a stack of the inferred primitives left ([`State::wanted_tops`]),
//! the lowest detection first: the hidden supports of a structure get built, bottom up,
//! where a random operator rarely builds them. A detection that could only rest on one
//! inferred support, and is long enough to bridge two, waits half the time for a second
//! ([`waits_for_a_second_leg`]): otherwise the first hidden leg built always carries it
//! alone (structure B, two hidden pillars under a brick: 38±32 rollouts against 70±44).
//!
//! Everything random comes from one generator seeded with `seed`, and nothing depends on the
//! clock unless a time limit is set, so the same inputs give the same plan.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use nalgebra::Vector2;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use crate::evidence;
use crate::fitting::{Background, Fitter, Neighbour, Placed, Work, judge_all};
use crate::foreground_fit::Judgement;
use crate::polish::{self, Reach};
use crate::positions::{Placement, PlacementError, Rigour};
use crate::problem::Problem;
use crate::reward::Matches;
use crate::settings::{Search, Settings};
use crate::stability::{self, Stability};
use crate::strips::{Action, Item, Rules, State, Support, SupportKind};

const UCT_C: f64 = std::f64::consts::SQRT_2;

/// Hidden supports within this of the best fit to a wanted top are equally good (m).
const NEAR_MISS_M: f64 = 0.002;

/// Polish neighbours judged at a time ([`crate::fitting::judge_all`]): between batches, the
/// polish sees whether the caller cancelled or the time limit passed.
const NEIGHBOUR_BATCH: usize = 16;

/// Builds whose untidiness ([`untidiness`]) differs by less than this are equally tidy (m²):
/// half a centimetre squared, far above what the solvers' tolerances move an inferred
/// primitive, so that every solver ranks builds alike.
const UNTIDY_TIE_M2: f64 = 2.5e-5;

/// A complete, physically valid candidate.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub state: State,
    pub placement: Placement,
    pub matches: Matches,
    /// What contradicts the image: inferred primitives the scene's camera would plainly see,
    /// detected ones it would not ([`crate::evidence`]), and solid patches where its
    /// silhouette and the foreground mask disagree ([`crate::foreground_fit`]).
    pub contradictions: usize,
    /// How far its stacked primitives sit from the middle of what carries them ([`OffCentre`]).
    pub off_centre: OffCentre,
    /// What ranks candidates that explain the image equally well ([`untidiness`]).
    pub untidiness: f64,
    /// Cells where its silhouette and the scene's foreground mask disagree (0 without one).
    pub disagreement: usize,
    /// The inferred primitives the mask fit pulled to a spot, and the spot
    /// ([`crate::fitting::Fitter::fit`]): every later fit of the build, and the polish's
    /// neighbours of it that leave such a primitive as it was, start with the positions' QP
    /// pulling them there as hard as a detection pulls.
    pub fitted_to: Vec<(u8, Vector2<f64>)>,
    /// The inferred primitives the mask fit that made this placement tried, moved or not, or
    /// took as settled from the parent it is a neighbour of ([`Fitter::judge_neighbour`]): a
    /// neighbour of the polish that leaves one as it was and within
    /// [`crate::fitting::SETTLED_M`] of where it stands here need not try it again.
    pub fit_tried: Vec<u8>,
}

impl Candidate {
    /// A placed build (its steps in the order `placement` builds them) as a candidate: what
    /// the camera says of it ([`evidence::judge`]) and what the foreground mask does
    /// ([`crate::foreground_fit::MaskEvidence::judge`]; with `mask_overrules_visibility`, it
    /// alone judges inferred primitives in plain view), and its untidiness with the inferred
    /// primitives' visibility and the mask's disagreement counted in.
    pub fn judged(
        problem: &Problem,
        settings: &Settings,
        state: State,
        placement: Placement,
        matches: Matches,
        off_centre: OffCentre,
    ) -> Candidate {
        let masked = problem.mask.as_ref().map(|mask| mask.judge(&placement.world_boxes(problem, &state)));
        Candidate::judged_with(problem, settings, state, placement, matches, off_centre, masked)
    }

    /// [`Candidate::judged`], with what the mask says of it already known (`None` without a
    /// mask).
    pub(crate) fn judged_with(
        problem: &Problem,
        settings: &Settings,
        state: State,
        placement: Placement,
        matches: Matches,
        off_centre: OffCentre,
        masked: Option<Judgement>,
    ) -> Candidate {
        let p = &settings.planner;
        let seen = evidence::judge(problem, &state, &placement, p.inferred_visible_max, p.detected_visible_min);
        let mut untidiness = untidiness(&off_centre, &matches) + p.inferred_seen_cost_m2 * seen.inferred_seen;
        let mut disagreement = 0;
        let mut contradictions = seen.contradictions();
        if let Some(judged) = masked {
            disagreement = judged.disagreement;
            // The mask says whether an inferred primitive in plain view is there: where it
            // shows the structure, the estimator missed one; where it shows table, the
            // primitive leaves a patch.
            if p.mask_overrules_visibility {
                contradictions -= seen.inferred_in_view;
            }
            contradictions += judged.patches;
            untidiness += p.foreground_cost_m2 * disagreement as f64;
        }
        Candidate {
            state,
            placement,
            matches,
            contradictions,
            off_centre,
            untidiness,
            disagreement,
            fitted_to: Vec::new(),
            fit_tried: Vec::new(),
        }
    }
}

/// `state` with its steps in the order `placement` builds them, and `placement` saying so.
pub fn in_build_order(problem: &Problem, state: &State, placement: Placement) -> (State, Placement) {
    if placement.in_operator_order() {
        return (state.clone(), placement);
    }
    let reordered = state.reordered(problem, &placement.order);
    let order = (0..reordered.steps.len()).collect();
    (reordered, Placement { order, ..placement })
}

/// How untidy a build is (m²): its stacked primitives' squared off-centre sum ([`OffCentre`])
/// plus its matched primitives' squared distances from their detections. Of two builds that
/// match as many detections with as few contradictions, the tidier one is the likelier copy:
/// people build centred, and the true structure puts each detected primitive where it was
/// seen (a hidden cube under a detection explains its height exactly, a brick a centimetre
/// short only within the tolerance).
pub fn untidiness(off_centre: &OffCentre, matches: &Matches) -> f64 {
    off_centre.squared_sum + matches.residual_m2
}

/// Whether candidate `c` ranks above `b` ([`Rank::above`]): it matches more detections, or
/// as many with fewer contradictions, or as many with as few and is tidier.
pub fn ranks_above(c: &Candidate, b: &Candidate) -> bool {
    Rank::of(c).above(Rank::of(b))
}

/// What ranks a candidate: the detections it matches, its contradictions and its untidiness.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rank {
    matched: usize,
    contradictions: usize,
    untidiness: f64,
}

impl Rank {
    fn of(c: &Candidate) -> Rank {
        Rank { matched: c.matches.count(), contradictions: c.contradictions, untidiness: c.untidiness }
    }

    /// Whether it ranks above `b`: it matches more detections, or as many with fewer
    /// contradictions, or as many with as few and is tidier.
    fn above(self, b: Rank) -> bool {
        self.matched > b.matched
            || (self.matched == b.matched
                && (self.contradictions < b.contradictions
                    || (self.contradictions == b.contradictions && tidier(self.untidiness, b.untidiness))))
    }
}

/// Whether untidiness `a` is below `b` beyond [`UNTIDY_TIE_M2`].
fn tidier(a: f64, b: f64) -> bool {
    a < b - UNTIDY_TIE_M2
}

/// How far a build's stacked primitives sit, horizontally, from the middle of their
/// supports (the centre of one, midway between a bridge's two). People build centred where
/// nothing stops them; of two builds that explain the image as well, the more centred one is
/// the likelier copy (a pillar bridging two supports rather than standing off the edge of
/// one, a hidden support under what it carries).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OffCentre {
    /// The sum of the squared offsets (m²): what ranks builds.
    pub squared_sum: f64,
    /// The largest offset (m): what tells a build settled.
    pub max: f64,
}

impl OffCentre {
    pub fn of(state: &State, placement: &Placement) -> OffCentre {
        let mut off = OffCentre::default();
        for a in &state.steps {
            if let Some(mid) = placement.middle_of(a.support) {
                let d = (placement.centers[a.prim as usize].xy() - mid).norm();
                off.squared_sum += d * d;
                off.max = off.max.max(d);
            }
        }
        off
    }
}

/// Why the search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// Every target that can be matched is.
    Matched,
    Budget,
    TimeLimit,
    /// The caller asked (a newer scene arrived).
    Cancelled,
    /// Every build order the filter admits was tried.
    Exhausted,
    /// No better plan for `patience_rollouts` rollouts.
    Patience,
}

/// Counters of one search, for the benchmark and the logs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub rollouts: u64,
    pub reward_sum: f64,
    pub infeasible: u64,
    pub penetrating: u64,
    pub stability_checks: u64,
    /// Candidates whose inferred primitives were ray-cast against the scene's camera.
    pub visibility_checks: u64,
    pub fell: u64,
    /// Candidates that fell, then stood once placed under the load-path constraints.
    pub repaired: u64,
    pub solves: u64,
    pub tree_nodes: usize,
    /// Builds the polish placed ([`crate::polish`]), and how many of them became the best.
    pub polish_moves: u64,
    pub polished: u64,
    /// The polish's neighbours judged (with the mask, those not met before in the search),
    /// and how many of them for the earlier bests it polished (`polish_earlier_judged`).
    pub judged: u64,
    pub earlier_judged: u64,
    /// Inferred primitives the foreground fit moved ([`crate::foreground_fit`]).
    pub fitted: u64,
    /// The search's candidates fitted to the mask to be set aside ([`Run::set_aside`]).
    pub search_fits: u64,
    /// The rollout at which the search's best came to match as many detections as it does:
    /// what `patience_rollouts` counts from (after the search, the polish may set it again,
    /// to the last rollout, when a climb from an earlier best matches more than it). A tidier
    /// build, or one contradicting the image less, improves the best without resetting it;
    /// the search for those has a patience of its own (`evidence_patience_rollouts`).
    pub matched_at: u64,
}

#[derive(Clone, Debug)]
pub struct Outcome {
    pub best: Option<Candidate>,
    pub stats: Stats,
    pub stop: StopReason,
    pub elapsed_ms: f64,
}

/// Runs the configured search on `problem`. `cancel` is polled between rollouts.
pub fn search(problem: &Problem, settings: &Settings, cancel: &mut dyn FnMut() -> bool) -> Outcome {
    let started = Instant::now();
    std::thread::scope(|scope| {
        let mut run = Run::new(problem, settings, settings.planner.seed);
        if settings.planner.threads > 1 {
            run.asides = Background::on_thread(run.fitter(), scope);
        }
        let stop = match settings.planner.search {
            Search::Mcts => run.mcts(started, cancel),
            Search::Random => run.random(started, cancel),
        };
        let stop = match stop {
            StopReason::Cancelled | StopReason::TimeLimit => stop,
            _ => run.finish(started, cancel).unwrap_or(stop),
        };
        Outcome { best: run.best, stats: run.stats, stop, elapsed_ms: started.elapsed().as_secs_f64() * 1e3 }
    })
}

#[derive(Default)]
struct Scratch {
    items: Vec<Item>,
    actions: Vec<Action>,
    wanted: Vec<f64>,
    useful: Vec<Action>,
}

struct Node {
    action: Option<Action>,
    children: Vec<u32>,
    /// Operators not expanded yet; `None` until first visited.
    untried: Option<Vec<Action>>,
    visits: u32,
    total: f64,
    exhausted: bool,
}

impl Node {
    fn new(action: Option<Action>) -> Node {
        Node { action, children: Vec::new(), untried: None, visits: 0, total: 0.0, exhausted: false }
    }
}

struct Run<'a> {
    problem: &'a Problem,
    settings: &'a Settings,
    rules: Rules,
    rng: SmallRng,
    best: Option<Candidate>,
    best_at: u64,
    /// The rollout that first found a plan matching every detection that can be matched
    /// without contradicting the image.
    success_at: Option<u64>,
    /// How many candidates have become the best.
    kept: u64,
    /// The best before the present one.
    runner_up: Option<Candidate>,
    /// The bests before the runner-up, the search's and the polish's, most recent first, at
    /// most `polish_earlier_bests` of them: more starts for the polish ([`Run::polish_both`]).
    earlier: Vec<Candidate>,
    /// The best of the search's candidates that beat the best once fitted to the mask
    /// ([`Run::set_aside`]), polished too when the search stops.
    aside: Option<Candidate>,
    /// The candidates set aside, being fitted ([`Run::set_aside`]), and the rank of the best
    /// when each was.
    asides: Background<'a>,
    aside_bests: Vec<Rank>,
    /// The polish's neighbours judged so far, by their steps, with the floor each was judged
    /// at ([`Fitter::judge_neighbour`]); the judgement started from the fit of the parent
    /// that met the neighbour first.
    met: HashMap<Vec<Action>, (usize, Neighbour)>,
    /// The structures the exact check found standing.
    standing: stability::Standing,
    stats: Stats,
    scratch: Scratch,
}

impl<'a> Run<'a> {
    /// A search from nothing, its generator seeded with `seed`.
    fn new(problem: &'a Problem, settings: &'a Settings, seed: u64) -> Run<'a> {
        let p = &settings.planner;
        Run {
            problem,
            settings,
            rules: Rules::new(problem, settings),
            rng: SmallRng::seed_from_u64(seed),
            best: None,
            best_at: 0,
            success_at: None,
            kept: 0,
            runner_up: None,
            earlier: Vec::new(),
            aside: None,
            asides: Background::here(Fitter { problem, settings }),
            aside_bests: Vec::new(),
            met: HashMap::new(),
            standing: stability::Standing::new(p.friction, p.stability_margin_m, p.check_prefixes),
            stats: Stats::default(),
            scratch: Scratch::default(),
        }
    }

    /// Whether the search should stop before the next rollout.
    fn should_stop(&self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        let s = self.settings;
        // A plan matching every detection that can be matched stops the search (the paper's
        // reward 1, or the bound on what can be matched), unless it contradicts the image: a
        // plan with a plainly visible inferred primitive is not a success.
        // Such a plan found, the search goes on a while for a more centred one.
        if let (Some(best), Some(at)) = (&self.best, self.success_at)
            && (best.off_centre.max <= self.problem.epsilon_m || self.stats.rollouts - at >= s.planner.refine_rollouts)
        {
            return Some(StopReason::Matched);
        }
        if self.stats.rollouts >= s.planner.max_rollouts {
            return Some(StopReason::Budget);
        }
        if cancel() {
            return Some(StopReason::Cancelled);
        }
        if let Some(best) = &self.best {
            let since = self.stats.rollouts - self.best_at;
            let since_matched = self.stats.rollouts - self.stats.matched_at;
            let patience = s.planner.patience_rollouts;
            let evidence = s.planner.evidence_patience_rollouts;
            if (patience > 0 && since_matched >= patience)
                || (evidence > 0 && best.matches.count() >= self.problem.matchable && since >= evidence)
            {
                return Some(StopReason::Patience);
            }
        }
        if let Some(limit) = s.time_limit
            && started.elapsed() >= limit
        {
            return Some(StopReason::TimeLimit);
        }
        None
    }

    fn random(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> StopReason {
        loop {
            if let Some(stop) = self.should_stop(started, cancel) {
                return stop;
            }
            let mut state = State::new();
            self.complete_randomly(&mut state);
            self.evaluate(state);
        }
    }

    fn mcts(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> StopReason {
        let mut nodes = vec![Node::new(None)];
        let mut path: Vec<u32> = Vec::new();
        loop {
            if let Some(stop) = self.should_stop(started, cancel) {
                self.stats.tree_nodes = nodes.len();
                return stop;
            }
            if nodes[0].exhausted {
                self.stats.tree_nodes = nodes.len();
                return StopReason::Exhausted;
            }
            let mut state = State::new();
            path.clear();
            path.push(0);
            let mut node = 0usize;
            // Selection and expansion.
            while !state.is_complete(self.problem) {
                if nodes[node].untried.is_none() {
                    let mut actions = Vec::new();
                    state.actions(self.problem, &self.rules, &mut actions);
                    // Guided, the tree gives a detection up (infers a primitive an open
                    // detection needs) only where nothing else can move, as rollouts do.
                    if self.settings.planner.guided
                        && actions.iter().any(|a| !state.gives_up_a_detection(self.problem, a))
                    {
                        actions.retain(|a| !state.gives_up_a_detection(self.problem, a));
                    }
                    nodes[node].untried = Some(actions);
                }
                let untried = nodes[node].untried.as_mut().map_or(0, |u| u.len());
                if untried > 0 {
                    let pick = {
                        let list = nodes[node].untried.as_deref().unwrap_or(&[]);
                        pick_guided(self.problem, &state, list, self.settings.planner.guided, &mut self.rng)
                    };
                    let action = nodes[node].untried.as_mut().map(|u| u.swap_remove(pick));
                    let Some(action) = action else { break };
                    let child = nodes.len() as u32;
                    nodes.push(Node::new(Some(action)));
                    nodes[node].children.push(child);
                    state.apply(self.problem, action);
                    path.push(child);
                    break;
                }
                let parent_visits = nodes[node].visits.max(1) as f64;
                let chosen =
                    nodes[node].children.iter().copied().filter(|&c| !nodes[c as usize].exhausted).max_by(|&a, &b| {
                        uct(&nodes[a as usize], parent_visits).total_cmp(&uct(&nodes[b as usize], parent_visits))
                    });
                let Some(child) = chosen else {
                    // Every child is exhausted: so is this node (marked below).
                    break;
                };
                if let Some(action) = nodes[child as usize].action {
                    state.apply(self.problem, action);
                }
                path.push(child);
                node = child as usize;
            }
            let leaf = *path.last().unwrap_or(&0) as usize;
            let leaf_is_terminal = state.is_complete(self.problem);
            let reward = if leaf_is_terminal && nodes[leaf].visits > 0 {
                // Revisiting an evaluated terminal: its value is known.
                nodes[leaf].total / nodes[leaf].visits as f64
            } else {
                self.complete_randomly(&mut state);
                self.evaluate(state)
            };
            for &p in &path {
                let n = &mut nodes[p as usize];
                n.visits += 1;
                n.total += reward;
            }
            if leaf_is_terminal {
                nodes[leaf].exhausted = true;
            }
            // Exhaustion climbs while every option below a node is spent.
            for &p in path.iter().rev() {
                let n = &nodes[p as usize];
                let spent = n.untried.as_ref().is_some_and(|u| u.is_empty())
                    && n.children.iter().all(|&c| nodes[c as usize].exhausted);
                if spent || nodes[p as usize].exhausted {
                    nodes[p as usize].exhausted = true;
                } else {
                    break;
                }
            }
        }
    }

    /// Applies random admissible operators until every primitive is placed. Guided, an
    /// operator that matches a detection is taken whenever there is one, and otherwise one
    /// that builds towards a support a detection is waiting for, if any does.
    fn complete_randomly(&mut self, state: &mut State) {
        let problem = self.problem;
        while !state.is_complete(problem) {
            state.items(problem, &mut self.scratch.items);
            let items = &mut self.scratch.items;
            shuffle(items, &mut self.rng);
            let mut chosen = None;
            // A detection that could only stand off the middle of detected supports waits,
            // half the time, for a hidden support to be built under it first.
            let mut off_centre = None;
            if self.settings.planner.guided {
                for item in items.iter().filter(|i| i.target.is_some()) {
                    self.scratch.actions.clear();
                    state.supports_for(problem, &self.rules, *item, None, &mut self.scratch.actions);
                    let actions = &mut self.scratch.actions;
                    if actions.is_empty() {
                        continue;
                    }
                    // One that could only rest on a single inferred support, and could bridge
                    // two, waits half the time for a second to be built beside it: hidden
                    // supports are often a bridge's legs, and the first leg built would
                    // otherwise always carry the detection alone.
                    if waits_for_a_second_leg(problem, state, actions) && self.rng.random_bool(0.5) {
                        continue;
                    }
                    let pick = actions[self.rng.random_range(0..actions.len())];
                    actions.retain(|a| state.off_centre(problem, a) <= problem.epsilon_m);
                    if let Some(&a) = actions.get(self.rng.random_range(0..actions.len().max(1))) {
                        chosen = Some(a);
                        break;
                    }
                    if off_centre.is_none() {
                        if self.rng.random_bool(0.5) {
                            chosen = Some(pick);
                            break;
                        }
                        off_centre = Some(pick);
                    }
                }
            }
            if chosen.is_none() && self.settings.planner.guided {
                // Every detection left is blocked: build what one of them could rest on, the
                // lowest first (what is higher usually rests on it).
                for lowest_only in [true, false] {
                    state.wanted_tops(problem, lowest_only, &mut self.scratch.wanted);
                    let (actions, wanted, useful) =
                        (&mut self.scratch.actions, &self.scratch.wanted, &mut self.scratch.useful);
                    useful.clear();
                    let spare =
                        |i: &&Item| i.target.is_none() && state.spare(problem, problem.prims[i.prim as usize].ty) > 0;
                    for item in items.iter().filter(spare) {
                        actions.clear();
                        state.supports_for(problem, &self.rules, *item, None, actions);
                        useful.extend(actions.iter().copied().filter(|a| {
                            let top = state.top_after(problem, a);
                            wanted.iter().any(|w| (w - top).abs() <= self.rules.epsilon)
                        }));
                    }
                    // The supports that give a wanted top most nearly: within the match
                    // tolerance, a centimetre of error carries up into all that stands on it.
                    let miss = |a: &Action| {
                        let top = state.top_after(problem, a);
                        wanted.iter().map(|w| (w - top).abs()).fold(f64::INFINITY, f64::min)
                    };
                    let best = useful.iter().map(miss).fold(f64::INFINITY, f64::min);
                    useful.retain(|a| miss(a) <= best + NEAR_MISS_M);
                    if !useful.is_empty() {
                        break;
                    }
                }
                let useful = &self.scratch.useful;
                if !useful.is_empty() {
                    chosen = Some(useful[self.rng.random_range(0..useful.len())]);
                }
            }
            chosen = chosen.or(off_centre);
            // Guided, a primitive an open detection of its type needs is inferred only when
            // nothing else can move.
            let guided = self.settings.planner.guided;
            for allow_giving_up in [!guided, true] {
                if chosen.is_some() {
                    break;
                }
                let eligible = |i: &&Item| {
                    !(guided && i.target.is_some())
                        && (allow_giving_up
                            || i.target.is_some()
                            || state.spare(problem, problem.prims[i.prim as usize].ty) > 0)
                };
                'items: for item in items.iter().filter(eligible) {
                    let mut kinds = SupportKind::ALL;
                    shuffle(&mut kinds, &mut self.rng);
                    if guided {
                        // No detection waits for it: a primitive left over goes on the table
                        // where it can (its spot out of the camera's view), as people put
                        // what is spare, not on top where the camera would have seen it.
                        kinds.sort_by_key(|k| *k != SupportKind::Table);
                    }
                    for kind in kinds {
                        self.scratch.actions.clear();
                        state.supports_for(problem, &self.rules, *item, Some(kind), &mut self.scratch.actions);
                        if !self.scratch.actions.is_empty() {
                            chosen = Some(self.scratch.actions[self.rng.random_range(0..self.scratch.actions.len())]);
                            break 'items;
                        }
                    }
                }
            }
            match chosen {
                Some(action) => state.apply(problem, action),
                // Cannot happen: an inferred primitive can always go on the table.
                None => break,
            }
        }
    }

    /// Places, scores and (if it would be the best so far) checks one complete candidate;
    /// returns the reward to backpropagate.
    fn evaluate(&mut self, state: State) -> f64 {
        self.stats.rollouts += 1;
        let reward = self.judge(&state);
        self.stats.reward_sum += reward;
        reward
    }

    /// Places and scores a complete candidate, and keeps it if it beats the best so far and
    /// stands; returns its reward. A candidate that would be the best but falls gets one
    /// repair: the same operators placed under [`Rigour::LoadPaths`].
    fn judge(&mut self, state: &State) -> f64 {
        if !state.is_complete(self.problem) {
            return 0.0;
        }
        let (built, placement, matches) = match self.positioned(state, Rigour::Paper) {
            Ok(c) => c,
            Err(PlacementError::Penetrating) => {
                self.stats.penetrating += 1;
                return 0.0;
            }
            Err(_) => {
                self.stats.infeasible += 1;
                return 0.0;
            }
        };
        let mut reward = matches.reward(self.settings.planner.reward);
        let Some(candidate) = self.scored(built, placement, matches) else { return reward };
        reward = self.penalised(&candidate.matches, candidate.contradictions);
        if !self.beats(&candidate) {
            self.set_aside(candidate);
            return reward;
        }
        if self.stability(&candidate.state, &candidate.placement) == Stability::Stands {
            self.keep(candidate);
            return reward;
        }
        self.stats.fell += 1;
        if let Ok((built, placement, matches)) = self.positioned(state, Rigour::LoadPaths)
            && let Some(repaired) = self.scored(built, placement, matches)
            && self.beats(&repaired)
            && self.stability(&repaired.state, &repaired.placement) == Stability::Stands
        {
            self.stats.repaired += 1;
            let reward = self.penalised(&repaired.matches, repaired.contradictions);
            self.keep(repaired);
            return reward;
        }
        0.0
    }

    /// A placed build as a candidate, with its contradictions of the image, if they can
    /// decide whether it beats the best so far. One that matches fewer detections cannot,
    /// nor one matching as many as a best without contradictions that is no tidier; for those
    /// the camera is not consulted (ray casting costs far more than a rollout), and their
    /// reward is what they match.
    fn scored(&mut self, state: State, placement: Placement, matches: Matches) -> Option<Candidate> {
        let off_centre = OffCentre::of(&state, &placement);
        let untidiness = untidiness(&off_centre, &matches);
        if let Some(b) = &self.best {
            let (count, best) = (matches.count(), b.matches.count());
            let tied_with_clean = count == best && b.contradictions == 0 && !tidier(untidiness, b.untidiness);
            if count < best || tied_with_clean {
                return None;
            }
        }
        self.stats.visibility_checks += 1;
        Some(Candidate::judged(self.problem, self.settings, state, placement, matches, off_centre))
    }

    /// Whether a candidate beats the best so far ([`ranks_above`]).
    fn beats(&self, c: &Candidate) -> bool {
        self.best.as_ref().is_none_or(|b| ranks_above(c, b))
    }

    /// What places and fits builds for this search ([`Fitter`]).
    fn fitter(&self) -> Fitter<'a> {
        Fitter { problem: self.problem, settings: self.settings }
    }

    /// Adds work done for this search to its counters.
    fn count(&mut self, work: Work) {
        self.stats.solves += work.solves;
        self.stats.fitted += work.fitted;
    }

    /// Positions for a complete build, in the build order they need, and what they match
    /// ([`Fitter::positioned`]).
    fn positioned(&mut self, state: &State, rigour: Rigour) -> Result<Placed, PlacementError> {
        let mut work = Work::default();
        let placed = self.fitter().positioned(state, rigour, &mut work);
        self.count(work);
        placed
    }

    /// The reward of a candidate with `contradictions`.
    fn penalised(&self, matches: &Matches, contradictions: usize) -> f64 {
        let p = &self.settings.planner;
        matches.reward_with(p.reward, contradictions, p.contradiction_penalty)
    }

    /// The exact static check of a candidate (and, by the settings, of its prefixes).
    fn stability(&mut self, state: &State, placement: &Placement) -> Stability {
        self.stats.stability_checks += 1;
        self.standing.check(self.problem, state, placement)
    }

    fn keep(&mut self, candidate: Candidate) {
        if self.success_at.is_none()
            && candidate.matches.count() >= self.problem.matchable
            && candidate.contradictions == 0
        {
            self.success_at = Some(self.stats.rollouts);
        }
        if self.best.as_ref().is_none_or(|b| candidate.matches.count() > b.matches.count()) {
            self.stats.matched_at = self.stats.rollouts;
        }
        let kept_earlier = self.settings.planner.polish_earlier_bests as usize;
        if let Some(earlier) = self.runner_up.take().filter(|_| kept_earlier > 0) {
            self.earlier.insert(0, earlier);
            self.earlier.truncate(kept_earlier);
        }
        self.runner_up = self.best.replace(candidate);
        self.best_at = self.stats.rollouts;
        self.kept += 1;
    }

    /// With the mask, fits to it ([`Run::fit_candidate`]) a candidate that matches as many
    /// detections as the best but contradicts the image more, up to `search_fits` of them.
    /// Nothing pulls a hidden primitive that carries nothing and rests on nothing detected,
    /// and the QP leaves it wherever the constraints allow, often where the mask shows
    /// table: a build the search judges worse is often the true one with its hidden
    /// primitives out of place. If, fitted, it beats the best (as the best was then) and
    /// stands, it is set aside (the best of such) and polished when the search stops
    /// ([`Run::finish`]); nothing before depends on its fit, which is made on a thread of its
    /// own while the search goes on, if there is one ([`Background`]). It does not
    /// become the best: made the best, it stopped the search sooner, and the copies were
    /// worse (seeds 0 to 5 of the generated suite: 46.3 hidden primitives recovered of 84
    /// with 20 fits, against 48.2 without; set aside, 49.3 with 10 fits and 49.5 with 30).
    /// Set aside but not polished, it gained nothing (48.2).
    fn set_aside(&mut self, candidate: Candidate) {
        let worth = self.problem.mask.is_some()
            && self.stats.search_fits < self.settings.planner.search_fits
            && self.best.as_ref().is_some_and(|b| {
                candidate.matches.count() == b.matches.count() && candidate.contradictions > b.contradictions
            });
        if !worth {
            return;
        }
        self.stats.search_fits += 1;
        self.aside_bests.extend(self.best.as_ref().map(Rank::of));
        self.asides.submit(candidate);
    }

    /// Ranks the candidates set aside, fitted ([`Run::set_aside`]), in the order they were:
    /// the best of those that beat the best of their time and stand is kept aside.
    fn settle_asides(&mut self) {
        let bests = std::mem::take(&mut self.aside_bests);
        for ((fitted, work), best) in self.asides.fits().into_iter().zip(bests) {
            self.count(work);
            if Rank::of(&fitted).above(best)
                && self.aside.as_ref().is_none_or(|a| ranks_above(&fitted, a))
                && self.stability(&fitted.state, &fitted.placement) == Stability::Stands
            {
                self.aside = Some(fitted);
            }
        }
    }

    /// The work after the search: polishes and fits the best ([`Run::polish_both`],
    /// [`Run::fit`]), then the candidate set aside ([`Run::set_aside`]) if there is one that
    /// matches at most one detection fewer, and keeps the better of the two (the first on a
    /// tie). Says why it stopped early, if it did.
    fn finish(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        if let Some(stop) = self.polish_both(started, cancel).or_else(|| self.fit(started, cancel)) {
            return Some(stop);
        }
        // One set aside before the search found a plan matching two detections more seldom
        // catches up with it; the polish claims one open detection at a time.
        self.settle_asides();
        let count = self.best.as_ref().map_or(0, |b| b.matches.count());
        let aside = self.aside.take().filter(|a| a.matches.count() + 1 >= count)?;
        let done = self.best.replace(aside);
        self.runner_up = None;
        let stop = self.polish_both(started, cancel).or_else(|| self.fit(started, cancel));
        if let Some(done) = done
            && self.best.as_ref().is_none_or(|b| !ranks_above(b, &done))
        {
            self.best = Some(done);
        }
        stop
    }

    /// Polishes the best build ([`Run::polish`]) and, with `polish_runner_up`, the search's
    /// runner-up as well, keeping the better of the two (the best's on a tie). Two starts
    /// reach more: the runner-up is often another structure, one move from builds that the
    /// best's neighbours are not. Then, when the best infers at least
    /// `polish_earlier_min_inferred` primitives, it polishes the bests before those
    /// ([`Run::earlier`]), most recent first, keeping the best of all, until
    /// `polish_earlier_judged` neighbours not met before have been judged for them.
    /// Polished from an earlier best, the climb takes neighbours that the best itself beats,
    /// and so passes where a climb from the best cannot: its neighbours are all worse. The
    /// history goes on through the polish: the bests it left along its climbs are starts too
    /// (with the mask they cost little, as a neighbour met before is not judged again, though
    /// each start not fitted yet is fitted first), and what the first call leaves of it
    /// serves the second, for the candidate set aside ([`Run::finish`]), within the same
    /// budget. Measured, keeping them copies more than
    /// skipping a start whose steps were polished already, with or without the polish's own
    /// bests (twelve seeds of the generated suite, relocating and with no budget: 50.3 of 84
    /// hidden primitives recovered, against 48.9 with them and 48.3 without).
    fn polish_both(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        let p = &self.settings.planner;
        let runner_up = self.runner_up.take().filter(|_| p.polish_runner_up);
        if let Some(stop) = self.polish(started, cancel) {
            return Some(stop);
        }
        let inferred = self.best.as_ref().map_or(0, |b| b.state.steps.iter().filter(|a| a.target.is_none()).count());
        let earlier = if inferred as u64 >= p.polish_earlier_min_inferred {
            std::mem::take(&mut self.earlier)
        } else {
            Vec::new()
        };
        let starts = runner_up.into_iter().map(|c| (c, false)).chain(earlier.into_iter().map(|c| (c, true)));
        for (start, is_earlier) in starts {
            if is_earlier && self.stats.earlier_judged >= p.polish_earlier_judged {
                break;
            }
            let polished = self.best.replace(start);
            let stop = self.polish_from(is_earlier, started, cancel);
            if let Some(polished) = polished
                && self.best.as_ref().is_none_or(|b| !ranks_above(b, &polished))
            {
                self.best = Some(polished);
            }
            if stop.is_some() {
                return stop;
            }
        }
        None
    }

    /// Climbs from the best build by local moves ([`crate::polish`]): with the mask, fits it
    /// first ([`Run::fitted_parent`]); places every neighbour of it, keeps the best of those
    /// that beat it (and stand), and goes on from there, until none does or `polish_moves`
    /// more builds were placed (0: none, and no fit either). Like the search, it stops when
    /// the caller cancels or the time limit passes (and says so), keeping the best so far.
    fn polish(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        self.polish_from(false, started, cancel)
    }

    /// [`Run::polish`]; from an earlier best (`earlier`), it also stops once
    /// `polish_earlier_judged` neighbours not met before have been judged for such.
    fn polish_from(&mut self, earlier: bool, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        let budget = self.stats.polish_moves + self.settings.planner.polish_moves;
        let reach = if self.settings.planner.polish_relocate { Reach::RelocateLeaves } else { Reach::Local };
        while let Some(best) = self.best.clone() {
            if self.stats.polish_moves >= budget {
                return None;
            }
            // The neighbours start from the best fitted to the mask ([`Fitter::judge_neighbour`]):
            // a best the search kept, or a neighbour kept unfitted, is fitted here first.
            let (parent, stop) = self.fitted_parent(best, started, cancel);
            if stop.is_some() {
                return stop;
            }
            let state = &parent.state;
            let moves = polish::moves(self.problem, state, &parent.placement, reach);
            let kept = self.kept;
            // The neighbours, in the moves' order, as many as the budget allows.
            let mut neighbours = Vec::new();
            let mut cut_short = false;
            for mv in moves {
                if self.stats.polish_moves + neighbours.len() as u64 >= budget {
                    cut_short = true;
                    break;
                }
                let Some(next) = polish::apply(self.problem, &self.rules, state, mv) else { continue };
                // And the same with a detection left open matched, if the move lets one be.
                let claimed = polish::claim(self.problem, &self.rules, &next);
                neighbours.push(next);
                if let Some(claimed) = claimed
                    && self.stats.polish_moves + (neighbours.len() as u64) < budget
                {
                    neighbours.push(claimed);
                }
            }
            for batch in neighbours.chunks(NEIGHBOUR_BATCH) {
                let judged = self.stats.judged;
                if let Some(stop) = self.judge_neighbours(batch, &parent, started, cancel) {
                    return Some(stop);
                }
                if earlier {
                    self.stats.earlier_judged += self.stats.judged - judged;
                    if self.stats.earlier_judged >= self.settings.planner.polish_earlier_judged {
                        return None;
                    }
                }
            }
            if cut_short {
                return None;
            }
            if self.kept == kept {
                break;
            }
            self.stats.polished += 1;
        }
        None
    }
}

impl Run<'_> {
    /// Moves the best plan's inferred primitives, one at a time in build order, to where the
    /// scene's foreground mask shows them ([`crate::foreground_fit`]): each is pulled there
    /// by the position QP as hard as a detection pulls, and the plan is kept only if its
    /// silhouette agrees with the mask better, it matches as many detections, contradicts
    /// the image no more and stands. Like the polish, it stops when the caller cancels or the
    /// time limit passes, keeping what it fitted so far.
    fn fit(&mut self, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
        let best = self.best.take()?;
        let (fitted, stop) = self.fit_until_stopped(best, started, cancel);
        self.best = Some(fitted);
        stop
    }

    /// `current` fitted to the mask, each move checked ([`Run::fit_candidate`]), until the
    /// caller cancels or the time limit passes, and why it stopped, if it did.
    fn fit_until_stopped(
        &mut self,
        current: Candidate,
        started: Instant,
        cancel: &mut dyn FnMut() -> bool,
    ) -> (Candidate, Option<StopReason>) {
        let limit = self.settings.time_limit;
        let mut stop = None;
        let mut poll = || {
            stop = interruption(limit, started, cancel);
            stop.is_some()
        };
        let fitted = self.fit_candidate(current, true, &mut poll);
        (fitted, stop)
    }

    /// `best`, the build the polish's next neighbours come from, fitted to the mask
    /// ([`Run::fit_candidate`], each move checked) unless every inferred primitive of it was
    /// tried already ([`Candidate::fit_tried`]); the fitted build becomes the best if it
    /// ranks above it, and the neighbours come from it either way. Like the polish, the fit
    /// stops when the caller cancels or the time limit passes, and says so.
    fn fitted_parent(
        &mut self,
        best: Candidate,
        started: Instant,
        cancel: &mut dyn FnMut() -> bool,
    ) -> (Candidate, Option<StopReason>) {
        let untried =
            |c: &Candidate| c.state.steps.iter().any(|a| a.target.is_none() && !c.fit_tried.contains(&a.prim));
        if self.problem.mask.is_none() || !untried(&best) {
            return (best, None);
        }
        let (fitted, stop) = self.fit_until_stopped(best, started, cancel);
        if self.beats(&fitted) {
            self.best = Some(fitted.clone());
        }
        (fitted, stop)
    }

    /// `current` fitted to the mask ([`Fitter::fit`]), each move kept only if (when
    /// `checked`) the exact static check finds it standing.
    fn fit_candidate(&mut self, current: Candidate, checked: bool, interrupted: &mut dyn FnMut() -> bool) -> Candidate {
        let mut work = Work::default();
        let fitter = self.fitter();
        let mut stands = |c: &Candidate| !checked || self.stability(&c.state, &c.placement) == Stability::Stands;
        let fitted = fitter.fit(current, &[], &mut stands, interrupted, &mut work);
        self.count(work);
        fitted
    }

    /// Judges neighbours of the polish, in their order: each fitted to the mask first when
    /// the scene has one, starting from the fit of `parent`, the build they are neighbours
    /// of ([`Fitter::judge_neighbour`], [`Run::rank_neighbour`]), and otherwise as the search
    /// judges its rollouts. A neighbour met again, from another parent, keeps the judgement
    /// it had. Before each, it stops if the caller cancelled or the time limit passed (and
    /// says so); the neighbours judged before count as placed.
    fn judge_neighbours(
        &mut self,
        states: &[State],
        parent: &Candidate,
        started: Instant,
        cancel: &mut dyn FnMut() -> bool,
    ) -> Option<StopReason> {
        let limit = self.settings.time_limit;
        if self.problem.mask.is_none() {
            for state in states {
                if let Some(stop) = interruption(limit, started, cancel) {
                    return Some(stop);
                }
                self.stats.polish_moves += 1;
                self.stats.judged += 1;
                self.judge(state);
            }
            return None;
        }
        if let Some(stop) = interruption(limit, started, cancel) {
            return Some(stop);
        }
        // The best only gets better as the batch is ranked: a neighbour matching fewer
        // detections than it does now is not worth fitting.
        let floor = self.best.as_ref().map_or(0, |b| b.matches.count());
        // A neighbour is judged once in a search: the runner-up's polish, and the next round
        // of one, meet many again. Those not met yet are judged together, on the threads.
        let met =
            |run: &Run, steps: &[Action]| run.met.get(steps).is_some_and(|(at, n)| n.judged.is_some() || *at <= floor);
        let mut fresh: Vec<&State> = Vec::new();
        for state in states {
            if !met(self, &state.steps) && fresh.iter().all(|f| f.steps != state.steps) {
                fresh.push(state);
            }
        }
        let judged = judge_all(self.fitter(), &fresh, floor, Some(parent), self.settings.planner.threads);
        self.stats.judged += fresh.len() as u64;
        // The work is counted once, where the neighbour was judged.
        let mut unpaid: Vec<Option<Neighbour>> = Vec::with_capacity(fresh.len());
        for (state, neighbour) in fresh.iter().zip(judged) {
            self.met.insert(state.steps.clone(), (floor, neighbour.again()));
            unpaid.push(Some(neighbour));
        }
        let mut neighbours = Vec::with_capacity(states.len());
        for state in states {
            let paid = fresh.iter().position(|f| f.steps == state.steps).and_then(|i| unpaid[i].take());
            neighbours.extend(paid.or_else(|| self.met.get(&state.steps).map(|(_, n)| n.again())));
        }
        for (i, neighbour) in neighbours.into_iter().enumerate() {
            if i > 0
                && let Some(stop) = interruption(limit, started, cancel)
            {
                return Some(stop);
            }
            self.stats.polish_moves += 1;
            self.rank_neighbour(neighbour);
        }
        None
    }

    /// Keeps a placed, judged and fitted neighbour of the polish ([`Fitter::judge_neighbour`])
    /// if it beats the best and stands; failing that, the neighbour before its own fit
    /// (placed with the pulls it inherited from its parent), if it does. A
    /// neighbour often frees a hidden primitive (a support it no longer needs), which the fit
    /// then puts where the mask shows one.
    fn rank_neighbour(&mut self, neighbour: Neighbour) {
        self.count(neighbour.placing);
        let Some(judged) = neighbour.judged else { return };
        if self.best.as_ref().is_some_and(|b| judged.candidate.matches.count() < b.matches.count()) {
            return;
        }
        self.stats.visibility_checks += 1;
        self.count(judged.fitting);
        for c in [judged.fitted, judged.candidate] {
            if self.beats(&c) && self.stability(&c.state, &c.placement) == Stability::Stands {
                self.keep(c);
                return;
            }
        }
    }
}

/// Why the work after the search (the polish, the fit) stops before its next step: the
/// caller cancelled, or the time limit passed.
fn interruption(limit: Option<Duration>, started: Instant, cancel: &mut dyn FnMut() -> bool) -> Option<StopReason> {
    if cancel() {
        Some(StopReason::Cancelled)
    } else if limit.is_some_and(|limit| started.elapsed() >= limit) {
        Some(StopReason::TimeLimit)
    } else {
        None
    }
}

/// `candidate` with its inferred primitives fitted to the scene's foreground mask, as the
/// search fits its best ([`Run::fit`]).
pub fn fitted(problem: &Problem, settings: &Settings, candidate: Candidate) -> Candidate {
    Run::new(problem, settings, settings.planner.seed).fit_candidate(candidate, true, &mut || false)
}

/// One random rollout from the empty build, as the search's rollouts make them.
pub fn random_build(problem: &Problem, settings: &Settings, seed: u64) -> State {
    let mut run = Run::new(problem, settings, seed);
    let mut state = State::new();
    run.complete_randomly(&mut state);
    state
}

/// Whether a detection whose admissible operators are `actions` could only rest on one
/// inferred support, of a type with a primitive to spare, narrower than half the detection
/// is long: it could bridge two such.
fn waits_for_a_second_leg(problem: &Problem, state: &State, actions: &[Action]) -> bool {
    // Widths and lengths in plan view, whichever way each is turned.
    let size = |p: u8| problem.types[problem.prims[p as usize].ty].size;
    actions.iter().all(|a| match a.support {
        Support::On(s) => {
            let (leg, long) = (size(s), size(a.prim));
            state.target_of(s).is_none()
                && state.spare(problem, problem.prims[s as usize].ty) > 0
                && leg.x.min(leg.y) < long.x.max(long.y) / 2.0
        }
        _ => false,
    })
}

fn uct(node: &Node, parent_visits: f64) -> f64 {
    let n = node.visits.max(1) as f64;
    node.total / n + UCT_C * (parent_visits.ln() / n).sqrt()
}

/// A random index into `actions`. Guided, among those that match a detection if any do, and
/// otherwise among those that give no detection up, if any do.
fn pick_guided(problem: &Problem, state: &State, actions: &[Action], guided: bool, rng: &mut SmallRng) -> usize {
    if guided {
        let tiers: [&dyn Fn(&Action) -> bool; 2] =
            [&|a| a.target.is_some(), &|a| !state.gives_up_a_detection(problem, a)];
        for tier in tiers {
            let count = actions.iter().filter(|a| tier(a)).count();
            if count > 0 {
                let k = rng.random_range(0..count);
                return actions.iter().enumerate().filter(|(_, a)| tier(a)).nth(k).map_or(0, |(i, _)| i);
            }
        }
    }
    rng.random_range(0..actions.len())
}

/// Fisher-Yates, driven by the search's own generator.
fn shuffle<T>(items: &mut [T], rng: &mut SmallRng) {
    for i in (1..items.len()).rev() {
        let j = rng.random_range(0..=i);
        items.swap(i, j);
    }
}

//! Placing builds and fitting their inferred primitives to the foreground mask, apart from
//! the search's own state, so that threads can share the work.
//!
//! The polish ([`crate::search`]) fits its best build to the mask, then places every neighbour
//! of it, judges it against the image and fits it to the mask before it ranks it. A neighbour
//! starts from its parent's fit: a hidden primitive the move leaves as it was starts pulled
//! where the parent's fit pulled it, and only what the move changed is fitted again
//! ([`Fitter::judge_neighbour`]). Those steps read only the problem, the settings and the
//! parent, and they are most of a plan's time; ranking and the exact static check are not
//! (and the check keeps a cache). So [`judge_all`] places, judges and fits a batch of
//! neighbours on up to `threads` threads, and the search ranks them in their order, one by
//! one, as if it had judged each in turn. The candidates the search sets aside to fit are
//! fitted on a thread of their own while it goes on ([`Background`]). What each thread does
//! depends on nothing the others do, and the results come back in order: the plan is the
//! same, bit for bit, whatever the number of threads.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::Scope;

use crate::foreground_fit::MaskEvidence;
use crate::positions::{self, Goal, Placement, PlacementError, Rigour, place_towards};
use crate::problem::Problem;
use crate::reward::Matches;
use crate::search::{Candidate, OffCentre, in_build_order};
use crate::settings::Settings;
use crate::strips::{State, Support};
use nalgebra::Vector2;

/// How many spots the fit tries for each inferred primitive, best first, until the QP takes
/// it to one that agrees with the mask better ([`Fitter::fit`]).
pub const FIT_SPOTS: usize = 3;

/// Counters of the work done, added to the search's [`crate::search::Stats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Work {
    /// Position problems solved.
    pub solves: u64,
    /// Inferred primitives moved by the fit.
    pub fitted: u64,
}

/// A build placed, in its build order, and what it matches.
pub type Placed = (State, Placement, Matches);

/// What places and fits builds: the problem and the settings, nothing more.
#[derive(Clone, Copy)]
pub struct Fitter<'a> {
    pub problem: &'a Problem,
    pub settings: &'a Settings,
}

impl Fitter<'_> {
    /// Positions for a complete build, in the build order they need, and what they match.
    pub fn positioned(&self, state: &State, rigour: Rigour, work: &mut Work) -> Result<Placed, PlacementError> {
        self.positioned_towards(state, &positions::goals(self.problem, self.settings, state), rigour, work)
    }

    /// [`Fitter::positioned`] with the objective pulling towards `goals`.
    pub fn positioned_towards(
        &self,
        state: &State,
        goals: &[Goal],
        rigour: Rigour,
        work: &mut Work,
    ) -> Result<Placed, PlacementError> {
        let placement = place_towards(self.problem, self.settings, state, goals, rigour)?;
        work.solves += placement.solves as u64;
        let (state, placement) = in_build_order(self.problem, state, placement);
        let matches = Matches::of(self.problem, &state, &placement);
        Ok((state, placement, matches))
    }

    /// `current` with each inferred primitive, in build order, pulled to where it best
    /// agrees with the mask ([`MaskEvidence::best_spots`]: anywhere when it neither carries
    /// nor rests on anything, else near where it stands) as hard as a detection pulls; a
    /// move is kept only if the silhouette then agrees better, the plan matches as many
    /// detections, contradicts the image no more and `stands` says it stands. Up to
    /// [`FIT_SPOTS`] spots are tried for each primitive, best first, until one is kept: the
    /// QP cannot take a primitive everywhere (what stands between may push it aside).
    /// The primitives of `settled` are not tried. Those `current` was fitted to before
    /// ([`Candidate::fitted_to`]) start pulled to their spots, and unless settled are tried
    /// again. The result says which were tried ([`Candidate::fit_tried`]: `settled`, and
    /// every other inferred primitive reached before an interruption). `interrupted` is
    /// polled before each primitive; it stops the fit, keeping what was fitted. Without a
    /// mask, `current` as it is, `fit_tried` and all.
    pub fn fit(
        &self,
        mut current: Candidate,
        settled: &[u8],
        stands: &mut dyn FnMut(&Candidate) -> bool,
        interrupted: &mut dyn FnMut() -> bool,
        work: &mut Work,
    ) -> Candidate {
        let problem = self.problem;
        let Some(mask) = &problem.mask else { return current };
        let mut goals = self.goals_with(&current.state, &current.fitted_to);
        let mut tried = settled.to_vec();
        let inferred: Vec<u8> = current
            .state
            .steps
            .iter()
            .filter(|a| a.target.is_none() && !settled.contains(&a.prim))
            .map(|a| a.prim)
            .collect();
        for p in inferred {
            if interrupted() {
                break;
            }
            tried.push(p);
            let state = &current.state;
            let free = state.step_of(p).is_some_and(|a| a.support == Support::Table) && state.resting_on(p).is_empty();
            let boxes = current.placement.world_boxes(problem, state);
            'spots: for xy in mask.best_spots(&boxes, p as usize, free, FIT_SPOTS) {
                let mut trial = goals.clone();
                trial[p as usize] = Goal { weight: 1.0, xy };
                for rigour in [Rigour::Paper, Rigour::LoadPaths] {
                    let Ok(placed) = self.positioned_towards(&current.state, &trial, rigour, work) else { continue };
                    let Some(mut candidate) = self.better_fit(mask, &current, placed) else { continue };
                    candidate.fitted_to = current.fitted_to.iter().copied().filter(|f| f.0 != p).collect();
                    candidate.fitted_to.push((p, xy));
                    if stands(&candidate) {
                        current = candidate;
                        goals = trial;
                        work.fitted += 1;
                        break 'spots;
                    }
                }
            }
        }
        current.fit_tried = tried;
        current
    }

    /// The objective's pulls for `state` ([`positions::goals`]), with each inferred primitive
    /// of `pulls` pulled to its spot as hard as a detection pulls.
    fn goals_with(&self, state: &State, pulls: &[(u8, Vector2<f64>)]) -> Vec<Goal> {
        let mut goals = positions::goals(self.problem, self.settings, state);
        for &(p, xy) in pulls.iter().filter(|f| state.target_of(f.0).is_none()) {
            goals[p as usize] = Goal { weight: 1.0, xy };
        }
        goals
    }

    /// `placed` as a candidate, if it agrees with the mask better than `current`, matches as
    /// many detections and contradicts the image no more.
    fn better_fit(&self, mask: &MaskEvidence, current: &Candidate, placed: Placed) -> Option<Candidate> {
        let (built, placement, matches) = placed;
        // The mask first: most spots agree with it no better, and the camera's ray casts
        // need not be paid for them.
        let masked = mask.judge(&placement.world_boxes(self.problem, &built));
        if matches.count() < current.matches.count() || masked.disagreement >= current.disagreement {
            return None;
        }
        let off_centre = OffCentre::of(&built, &placement);
        let candidate =
            Candidate::judged_with(self.problem, self.settings, built, placement, matches, off_centre, Some(masked));
        (candidate.contradictions <= current.contradictions).then_some(candidate)
    }

    /// A neighbour of the polish placed and judged, then fitted to the mask (unchecked), if
    /// it matches at least `floor` detections; [`Neighbour::judged`] says what came of it.
    ///
    /// It starts from `parent`, the build it is a neighbour of (fitted, as the polish's
    /// parents are). An inferred primitive the move leaves as it was (the same step, and the
    /// same steps resting on it: one a move frees, or loads, the fit searches otherwise)
    /// starts pulled to the spot the parent's fit pulled it to, if it did
    /// ([`Candidate::fitted_to`]), and is not fitted again if the parent's fit tried it
    /// ([`Candidate::fit_tried`]) and it stands within [`SETTLED_M`] of where it stood there.
    /// The fit tries only what the move changed: most of a neighbour's fit would repeat its
    /// parent's.
    pub fn judge_neighbour(&self, state: &State, floor: usize, parent: Option<&Candidate>) -> Neighbour {
        let mut placing = Work::default();
        let unchanged = |parent: &Candidate, p: u8| {
            state.step_of(p).is_some_and(|a| a.target.is_none() && Some(a) == parent.state.step_of(p))
                && state.resting_on(p) == parent.state.resting_on(p)
        };
        let inherited: Vec<(u8, Vector2<f64>)> =
            parent.map_or(Vec::new(), |c| c.fitted_to.iter().copied().filter(|f| unchanged(c, f.0)).collect());
        let goals = self.goals_with(state, &inherited);
        let Ok((built, placement, matches)) = self.positioned_towards(state, &goals, Rigour::Paper, &mut placing)
        else {
            return Neighbour { placing, judged: None };
        };
        if matches.count() < floor {
            return Neighbour { placing, judged: None };
        }
        let settled: Vec<u8> = parent.map_or(Vec::new(), |parent| {
            let moved = |p: u8| (placement.centers[p as usize] - parent.placement.centers[p as usize]).norm();
            parent.fit_tried.iter().copied().filter(|&p| unchanged(parent, p) && moved(p) <= SETTLED_M).collect()
        });
        let off_centre = OffCentre::of(&built, &placement);
        let mut candidate = Candidate::judged(self.problem, self.settings, built, placement, matches, off_centre);
        candidate.fitted_to = inherited;
        candidate.fit_tried = settled.clone();
        let mut fitting = Work::default();
        let fitted = self.fit(candidate.clone(), &settled, &mut |_| true, &mut || false, &mut fitting);
        Neighbour { placing, judged: Some(Judged { candidate, fitted, fitting }) }
    }
}

/// A neighbour's inferred primitive that its parent's fit tried is not fitted again if it
/// stands within this of where it stood in the parent (m) ([`Fitter::judge_neighbour`]).
pub const SETTLED_M: f64 = 0.001;

/// A neighbour of the polish, judged ([`Fitter::judge_neighbour`]).
#[derive(Clone)]
pub struct Neighbour {
    /// The work of placing it.
    pub placing: Work,
    /// `None` when it has no valid positions, or matches fewer detections than asked.
    pub judged: Option<Judged>,
}

impl Neighbour {
    /// The same neighbour met again: its judgement, and no work.
    pub fn again(&self) -> Neighbour {
        let judged = self.judged.as_ref().map(|j| Judged { fitting: Work::default(), ..j.clone() });
        Neighbour { placing: Work::default(), judged }
    }
}

/// A placed neighbour as it is and fitted to the mask.
#[derive(Clone)]
pub struct Judged {
    pub candidate: Candidate,
    pub fitted: Candidate,
    /// The work of judging and fitting it.
    pub fitting: Work,
}

/// [`Fitter::judge_neighbour`] of each of `states`, in their order, on up to `threads`
/// threads (this one among them). Each thread takes the next state not yet taken, so a
/// slow neighbour holds up only its own thread.
pub fn judge_all(
    fitter: Fitter<'_>,
    states: &[&State],
    floor: usize,
    parent: Option<&Candidate>,
    threads: usize,
) -> Vec<Neighbour> {
    let threads = threads.clamp(1, states.len().max(1));
    if threads == 1 {
        return states.iter().map(|s| fitter.judge_neighbour(s, floor, parent)).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(state) = states.get(i) else { return done };
            done.push((i, fitter.judge_neighbour(state, floor, parent)));
        }
    };
    let mut slots: Vec<Option<Neighbour>> = std::iter::repeat_with(|| None).take(states.len()).collect();
    std::thread::scope(|scope| {
        let helpers: Vec<_> = (1..threads).map(|_| scope.spawn(work)).collect();
        let mut all = work();
        for helper in helpers {
            // A panic in a helper is a bug: raise it here, as the work would have in turn.
            all.extend(helper.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)));
        }
        for (i, neighbour) in all {
            slots[i] = Some(neighbour);
        }
    });
    // Every index below the count was taken by exactly one thread.
    slots.into_iter().map(|n| n.unwrap_or(Neighbour { placing: Work::default(), judged: None })).collect()
}

/// What starts the thread of a [`Background`], and gives its two ends.
type Spawn<'a> = Box<dyn FnOnce() -> Ends + 'a>;
/// Where candidates go to the thread, and where their fits come back.
type Ends = (Sender<Candidate>, Receiver<(Candidate, Work)>);

/// Candidates fitted to the mask (unchecked) while the search goes on: the search sets aside
/// some of its candidates to fit and rank when it stops ([`crate::search`]), and nothing it
/// does before then depends on their fits. With a thread to spare they are fitted on it, the
/// thread started at the first; otherwise each is fitted when the fits are asked for. Either
/// way the fits come back in the order the candidates went in.
pub struct Background<'a> {
    fitter: Fitter<'a>,
    spawn: Option<Spawn<'a>>,
    ends: Option<Ends>,
    /// Sent to the thread, not yet asked for.
    sent: usize,
    /// To fit here when asked for: there is no thread, or it ended.
    queued: Vec<Candidate>,
    /// Tells the thread to fit no more: nobody will ask for the fits.
    abandoned: Arc<AtomicBool>,
}

impl<'a> Background<'a> {
    /// Fits made here, when asked for.
    pub fn here(fitter: Fitter<'a>) -> Background<'a> {
        Background { fitter, spawn: None, ends: None, sent: 0, queued: Vec::new(), abandoned: Arc::default() }
    }

    /// Fits made on a thread of `scope`, started when the first candidate comes.
    pub fn on_thread<'env>(fitter: Fitter<'a>, scope: &'a Scope<'a, 'env>) -> Background<'a> {
        let abandoned = Arc::new(AtomicBool::new(false));
        let stop = Arc::clone(&abandoned);
        let spawn: Spawn<'a> = Box::new(move || {
            let (jobs, inbox) = mpsc::channel::<Candidate>();
            let (outbox, done) = mpsc::channel();
            scope.spawn(move || {
                for candidate in inbox {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let mut work = Work::default();
                    let fitted = fitter.fit(candidate, &[], &mut |_| true, &mut || false, &mut work);
                    if outbox.send((fitted, work)).is_err() {
                        return;
                    }
                }
            });
            (jobs, done)
        });
        Background { fitter, spawn: Some(spawn), ends: None, sent: 0, queued: Vec::new(), abandoned }
    }

    /// Starts fitting `candidate`.
    pub fn submit(&mut self, candidate: Candidate) {
        if let Some(spawn) = self.spawn.take() {
            self.ends = Some(spawn());
        }
        // Once one is fitted here, all after it are, to keep their order.
        let candidate = match &self.ends {
            Some((jobs, _)) if self.queued.is_empty() => match jobs.send(candidate) {
                Ok(()) => {
                    self.sent += 1;
                    return;
                }
                Err(unsent) => unsent.0,
            },
            _ => candidate,
        };
        self.queued.push(candidate);
    }

    /// The fits of every candidate submitted since last asked, in their order, and the work
    /// each took.
    pub fn fits(&mut self) -> Vec<(Candidate, Work)> {
        let mut out = Vec::new();
        if let Some((_, done)) = &self.ends {
            for _ in 0..std::mem::take(&mut self.sent) {
                // Only a panic on the thread ends it before it answers; the scope raises that
                // panic when the search returns.
                let Ok(fit) = done.recv() else { break };
                out.push(fit);
            }
        }
        for candidate in std::mem::take(&mut self.queued) {
            let mut work = Work::default();
            let fitted = self.fitter.fit(candidate, &[], &mut |_| true, &mut || false, &mut work);
            out.push((fitted, work));
        }
        out
    }
}

impl Drop for Background<'_> {
    fn drop(&mut self) {
        self.abandoned.store(true, Ordering::Relaxed);
    }
}

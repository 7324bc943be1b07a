//! `planner bench`: the paper's tables for this repository's suite, measured on this machine.
//!
//! A plan counts as a success when every true detection is matched (false positives and
//! outliers may stay unmatched), and [`crate::verify`] finds nothing wrong: nothing
//! interpenetrates, the fingers stay clear, and every prefix passes the exact static check.
//! Built with the `physics` feature, each plan is also built step by step in rapier, and a
//! plan where any primitive moves more than 5 mm is a failure.

use std::fmt::Write;
use std::time::Instant;

use copycell_model::Plan;

use crate::fidelity::{Fidelity, TOLERANCE_M, fidelity, true_build};
use crate::plan_output::solve;
use crate::positions;
use crate::problem::Problem;
use crate::search::{self, Candidate, Outcome, ranks_above};
use crate::settings::{QpForm, Reward, Search, Settings};
use crate::suite::{self, BenchScene};
use crate::verify::verify;

/// The paper's figures (Tables I–III), for the ratio columns.
const PAPER_TIME_S: [f64; 3] = [0.04, 3.0, 34.0];

#[derive(Clone, Debug, Default)]
pub struct Run {
    pub success: bool,
    pub rollouts: f64,
    pub time_ms: f64,
    pub reward_per_rollout: f64,
    pub failure: Option<String>,
    /// What the plan recovers of the ground truth ([`crate::fidelity`]).
    pub fidelity: Fidelity,
    /// The candidate the plan came from.
    pub best: Option<Candidate>,
}

/// Plans `scene` once and judges the plan by the same settings.
pub fn run_one(scene: &BenchScene, settings: &Settings) -> Run {
    run_judged(scene, settings, &[settings]).swap_remove(0)
}

/// Plans `scene` once with `settings`, and judges the plan by each of `judges`' rules.
pub fn run_judged(scene: &BenchScene, settings: &Settings, judges: &[&Settings]) -> Vec<Run> {
    let (plan, outcome): (Plan, Outcome) = match solve(&scene.synth.scene, settings, &mut || false) {
        Ok(r) => r,
        Err(e) => return judges.iter().map(|_| Run { failure: Some(e.to_string()), ..Run::default() }).collect(),
    };
    let rollouts = outcome.stats.rollouts.max(1) as f64;
    judges
        .iter()
        .map(|judge| {
            let failure = judge_plan(scene, &plan, &outcome, judge);
            Run {
                success: failure.is_none(),
                rollouts: outcome.stats.rollouts as f64,
                time_ms: outcome.elapsed_ms,
                reward_per_rollout: outcome.stats.reward_sum / rollouts,
                failure,
                fidelity: fidelity(&scene.synth, &plan, TOLERANCE_M),
                best: outcome.best.clone(),
            }
        })
        .collect()
}

/// Why `plan` is not a success by `judge`'s rules, if it is not.
fn judge_plan(scene: &BenchScene, plan: &Plan, outcome: &Outcome, judge: &Settings) -> Option<String> {
    let matched: Vec<usize> = plan.steps.iter().filter_map(|s| s.detection).collect();
    let missing: Vec<usize> = scene.synth.true_detections().into_iter().filter(|d| !matched.contains(d)).collect();
    if plan.steps.is_empty() {
        return Some(format!("no plan ({:?})", outcome.stop));
    }
    if !missing.is_empty() {
        return Some(format!("true detections {missing:?} unmatched"));
    }
    if let Err(flaw) = verify(&scene.synth.scene, plan, judge) {
        return Some(flaw.to_string());
    }
    #[cfg(feature = "physics")]
    {
        let moved = crate::physics::max_displacement(&scene.synth.scene, plan, judge.planner.friction);
        if moved.horizontal > crate::physics::FALL_THRESHOLD_M {
            return Some(format!(
                "moved {:.1} mm sideways ({:.1} mm down) in the physics check",
                moved.horizontal * 1e3,
                moved.vertical * 1e3
            ));
        }
    }
    None
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

/// The summary of one configuration over several seeds.
pub struct Summary {
    pub runs: Vec<Run>,
}

impl Summary {
    pub fn of(scene: &BenchScene, settings: &Settings, seeds: u64) -> Summary {
        Summary { runs: (0..seeds).map(|seed| run_one(scene, &settings.seeded(seed))).collect() }
    }
    /// One summary per judge, of the same plans.
    pub fn judged(scene: &BenchScene, settings: &Settings, judges: &[&Settings], seeds: u64) -> Vec<Summary> {
        let mut summaries: Vec<Summary> = judges.iter().map(|_| Summary { runs: Vec::new() }).collect();
        for seed in 0..seeds {
            for (summary, run) in summaries.iter_mut().zip(run_judged(scene, &settings.seeded(seed), judges)) {
                summary.runs.push(run);
            }
        }
        summaries
    }
    fn field(&self, f: impl Fn(&Run) -> f64) -> Vec<f64> {
        self.runs.iter().map(f).collect()
    }
    pub fn success_pct(&self) -> f64 {
        100.0 * self.runs.iter().filter(|r| r.success).count() as f64 / self.runs.len().max(1) as f64
    }
    pub fn rollouts(&self) -> String {
        let (m, s) = mean_std(&self.field(|r| r.rollouts));
        format!("{m:.0}±{s:.0}")
    }
    pub fn time(&self) -> String {
        let (m, s) = mean_std(&self.field(|r| r.time_ms));
        format!("{m:.1}±{s:.1}")
    }
    pub fn median_ms(&self) -> f64 {
        median(&self.field(|r| r.time_ms))
    }
    pub fn reward(&self) -> String {
        let (m, s) = mean_std(&self.field(|r| r.reward_per_rollout));
        format!("{m:.3}±{s:.3}")
    }
    pub fn failures(&self) -> Vec<String> {
        self.runs.iter().filter_map(|r| r.failure.clone()).collect()
    }
}

/// The median time (µs) of one rollout's evaluation (the position QP with penetration
/// removal and the reward) and of operator generation, for each QP form, on scene C.
pub fn rollout_timing(scene: &BenchScene, settings: &Settings, samples: u64) -> Vec<(QpForm, f64, f64)> {
    let Ok(problem) = Problem::new(&scene.synth.scene, settings) else { return Vec::new() };
    let mut out = Vec::new();
    for form in [QpForm::Decoupled, QpForm::DecoupledClarabel, QpForm::Coupled] {
        let s = Settings { qp: form, ..settings.clone() };
        let mut total = Vec::with_capacity(samples as usize);
        let mut build = Vec::with_capacity(samples as usize);
        for seed in 0..samples {
            let t0 = Instant::now();
            let state = search::random_build(&problem, &s, seed);
            let t1 = Instant::now();
            if let Ok(p) = positions::place(&problem, &s, &state) {
                std::hint::black_box(crate::reward::Matches::of(&problem, &state, &p).count());
            }
            let t2 = Instant::now();
            build.push((t1 - t0).as_secs_f64() * 1e6);
            total.push((t2 - t0).as_secs_f64() * 1e6);
        }
        out.push((form, median(&build), median(&total)));
    }
    out
}

/// What `planner bench` measures.
pub struct BenchOptions {
    pub seeds: u64,
    pub generated: usize,
    pub ablations: bool,
    /// How many planner seeds the generated suite's copy is measured over (the configured
    /// seed and the ones after it); 1 measures the configured seed only.
    pub suite_seeds: u64,
}

/// What a configuration's runs over the generated suite add up to.
struct SuiteTotals {
    scenes: usize,
    successes: usize,
    fidelity: f64,
    hidden: usize,
    hidden_total: usize,
    median_ms: f64,
    slowest_ms: f64,
}

impl SuiteTotals {
    fn of(runs: &[Run]) -> SuiteTotals {
        let fid: Vec<f64> = runs.iter().map(|r| r.fidelity.copy()).collect();
        let (hidden, hidden_total) =
            runs.iter().fold((0, 0), |(a, b), r| (a + r.fidelity.hidden_recovered, b + r.fidelity.hidden_total));
        let times: Vec<f64> = runs.iter().map(|r| r.time_ms).collect();
        SuiteTotals {
            scenes: runs.len(),
            successes: runs.iter().filter(|r| r.success).count(),
            fidelity: mean_std(&fid).0,
            hidden,
            hidden_total,
            median_ms: median(&times),
            slowest_ms: times.iter().copied().fold(0.0, f64::max),
        }
    }

    /// Its cells: success, copy fidelity, hidden recovered, median and slowest ms.
    fn cells(&self) -> String {
        format!(
            "{}/{} | {:.3} | {}/{} ({:.0} %) | {:.1} | {:.0}",
            self.successes,
            self.scenes,
            self.fidelity,
            self.hidden,
            self.hidden_total,
            100.0 * self.hidden as f64 / self.hidden_total.max(1) as f64,
            self.median_ms,
            self.slowest_ms
        )
    }
}

/// Runs the benchmark and returns the tables as text.
pub fn bench(options: &BenchOptions, base: &Settings) -> String {
    let mut out = String::new();
    let paper = suite::paper_structures();
    let seeds = options.seeds;
    let _ =
        writeln!(out, "# planner bench: {seeds} seeds per structure, budget {} rollouts", base.planner.max_rollouts);
    let _ = writeln!(
        out,
        "physics check: {}",
        if cfg!(feature = "physics") {
            "rapier, every step, fail above 5 mm sideways"
        } else {
            "not built (--features physics)"
        }
    );
    let _ = writeln!(out, "\n## Table I: planning on the suite's A, B, C (MCTS, dense reward, guided)\n");
    let _ = writeln!(out, "| | A | B | C |\n|---|---|---|---|");
    let summaries: Vec<Summary> = paper.iter().map(|s| Summary::of(s, base, seeds)).collect();
    let row = |name: &str, f: &dyn Fn(usize, &Summary) -> String| {
        let cells: Vec<String> = summaries.iter().enumerate().map(|(i, s)| f(i, s)).collect();
        format!("| {name} | {} |\n", cells.join(" | "))
    };
    out += &row("detected / primitives", &|i, _| {
        format!("{} / {}", paper[i].synth.true_detections().len(), paper[i].synth.truth.prims.len())
    });
    out += &row("success (%)", &|_, s| format!("{:.0}", s.success_pct()));
    out += &row("rollouts", &|_, s| s.rollouts());
    out += &row("time (ms), mean±std", &|_, s| s.time());
    out += &row("time (ms), median", &|_, s| format!("{:.1}", s.median_ms()));
    out +=
        &row("paper's time ÷ our median", &|i, s| format!("{:.0}×", PAPER_TIME_S[i] * 1e3 / s.median_ms().max(1e-3)));
    out += &row("reward per rollout", &|_, s| s.reward());
    for (i, s) in summaries.iter().enumerate() {
        for f in s.failures().iter().take(3) {
            let _ = writeln!(out, "- {} failure: {f}", paper[i].name);
        }
    }
    let c = &paper[2];
    let _ = writeln!(out, "\n## One rollout at N = 11 (structure C), median over 2000 random rollouts\n");
    let _ =
        writeln!(out, "| QP form | operators (µs) | operators + QP + reward (µs) | vs decoupled |\n|---|---|---|---|");
    let timing = rollout_timing(c, base, 2000);
    let fastest = timing.first().map_or(1.0, |t| t.2);
    for (form, build, total) in &timing {
        let _ = writeln!(out, "| {form:?} | {build:.1} | {total:.1} | {:.1}× |", total / fastest);
    }
    if options.ablations {
        let _ = writeln!(out, "\n## Table II: penetration removal\n");
        let _ = writeln!(
            out,
            "| removal | A success | A rollouts | A ms | B success | B rollouts | B ms | C success | C rollouts | C ms |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for removal in [false, true] {
            let s = base.with(|p| p.penetration_removal = removal);
            let cells: Vec<String> = paper
                .iter()
                .map(|p| {
                    let sum = Summary::of(p, &s, seeds);
                    format!("{:.0} | {} | {}", sum.success_pct(), sum.rollouts(), sum.time())
                })
                .collect();
            let _ = writeln!(out, "| {} | {} |", if removal { "on" } else { "off" }, cells.join(" | "));
        }
        let _ = writeln!(out, "\n## Table III: search method, reward and guidance (rollouts; success %)\n");
        let _ = writeln!(out, "| search | reward | guided | A | B | C |\n|---|---|---|---|---|---|");
        for (search, reward, guided) in [
            (Search::Random, Reward::Dense, false),
            (Search::Random, Reward::Dense, true),
            (Search::Mcts, Reward::Sparse, false),
            (Search::Mcts, Reward::Sparse, true),
            (Search::Mcts, Reward::Dense, false),
            (Search::Mcts, Reward::Dense, true),
        ] {
            let s = base.with(|p| {
                p.search = search;
                p.reward = reward;
                p.guided = guided;
            });
            let cells: Vec<String> = paper
                .iter()
                .map(|p| {
                    let sum = Summary::of(p, &s, seeds);
                    format!("{} ({:.0}%)", sum.rollouts(), sum.success_pct())
                })
                .collect();
            let reward = if search == Search::Random { "—".to_string() } else { format!("{reward:?}") };
            let _ = writeln!(
                out,
                "| {search:?} | {reward} | {} | {} |",
                if guided { "yes" } else { "no" },
                cells.join(" | ")
            );
        }
        let _ = writeln!(
            out,
            "\n## The paper's method without this project's three additions (margin, prefixes, fingers)\n"
        );
        let _ = writeln!(out, "| | A | B | C |\n|---|---|---|---|");
        let paper_settings = base.paper();
        let (mut own, mut ours, mut why) = (Vec::new(), Vec::new(), Vec::new());
        for p in &paper {
            let judged = Summary::judged(p, &paper_settings, &[&paper_settings, base], seeds);
            own.push(format!("{:.0}", judged[0].success_pct()));
            ours.push(format!("{:.0}", judged[1].success_pct()));
            for (rules, summary) in ["its own", "this project's"].iter().zip(&judged) {
                if let Some(f) = summary.failures().first() {
                    why.push(format!("- {} by {rules} rules: {f}", p.name));
                }
            }
        }
        let _ = writeln!(out, "| success by the paper's rules (%) | {} |", own.join(" | "));
        let _ = writeln!(out, "| success by this project's rules (%) | {} |", ours.join(" | "));
        for w in why {
            let _ = writeln!(out, "{w}");
        }
    }
    if options.generated > 0 {
        let seed = base.planner.seed;
        let _ = writeln!(out, "\n## Generated suite ({} scenes, seed {seed})\n", options.generated);
        let _ = writeln!(
            out,
            "| scene | N | detected | fp | outlier | success | rollouts | ms | copy fidelity | hidden recovered | note |\n|---|---|---|---|---|---|---|---|---|---|---|"
        );
        let mut ok = 0;
        let mut worst: f64 = 0.0;
        let mut runs = Vec::new();
        for k in 0..options.generated {
            let g = suite::generated(k);
            let r = run_one(&g, base);
            ok += usize::from(r.success);
            worst = worst.max(r.time_ms);
            let fp = g.synth.sources.iter().filter(|s| matches!(s, crate::synth::Source::FalsePositive)).count();
            let outliers = g.synth.sources.iter().filter(|s| matches!(s, crate::synth::Source::Outlier(_))).count();
            let f = r.fidelity;
            let _ = writeln!(
                out,
                "| {} | {} | {} | {fp} | {outliers} | {} | {:.0} | {:.1} | {:.2} | {}/{} | {} |",
                g.name,
                g.synth.truth.prims.len(),
                g.synth.true_detections().len(),
                if r.success { "yes" } else { "NO" },
                r.rollouts,
                r.time_ms,
                f.copy(),
                f.hidden_recovered,
                f.hidden_total,
                r.failure.clone().unwrap_or_default()
            );
            runs.push(r);
        }
        let _ = writeln!(
            out,
            "\ngenerated: {ok}/{} successes ({:.0} %), slowest {worst:.0} ms",
            options.generated,
            100.0 * ok as f64 / options.generated as f64
        );
        // The same scenes without the foreground mask, and without any negative evidence
        // (neither the camera nor the mask consulted).
        let unmasked = base.with(|p| p.use_foreground_mask = false);
        let blind = unmasked.with(|p| {
            p.inferred_visible_max = 1.0;
            p.detected_visible_min = 0.0;
        });
        let on_all = |settings: &Settings| -> Vec<Run> {
            (0..options.generated).map(|k| run_one(&suite::generated(k), settings)).collect()
        };
        let unmasked_runs = on_all(&unmasked);
        let blind_runs = on_all(&blind);
        // And with all of it, but without the polish of the best build.
        let rough_runs = on_all(&base.with(|p| p.polish_moves = 0));
        let _ = writeln!(
            out,
            "\n### Copy fidelity on the generated suite (within {:.0} cm, one to one by type and turn)\n",
            TOLERANCE_M * 100.0
        );
        let _ = writeln!(
            out,
            "| negative evidence | success | copy fidelity, mean | hidden recovered | median ms | slowest ms |\n|---|---|---|---|---|---|"
        );
        let rows = [
            ("camera and foreground mask (the default)", &runs),
            ("camera and mask, no polish (`polish_moves = 0`)", &rough_runs),
            ("camera only (`use_foreground_mask = false`)", &unmasked_runs),
            ("off: neither camera nor mask", &blind_runs),
        ];
        for (name, runs) in rows {
            let _ = writeln!(out, "| {name} | {} |", SuiteTotals::of(runs).cells());
        }
        // The ceiling: the true build, placed (and fitted to the mask) as this planner
        // places any build, with and without the mask.
        // Of the scenes whose plan misses a hidden primitive, those where the planner's own
        // ranking puts the true build above the plan: there the search did not reach it.
        for (name, settings, planned) in [("with the mask", base, &runs), ("camera only", &unmasked, &unmasked_runs)] {
            let (mut fid, mut hidden, mut hidden_total, mut unplaced) = (Vec::new(), 0, 0, Vec::new());
            let (mut missing, mut unreached) = (0, 0);
            for (k, ran) in planned.iter().enumerate().take(options.generated) {
                let g = suite::generated(k);
                match true_build(&g.synth, settings) {
                    Some((plan, truth)) => {
                        let f = fidelity(&g.synth, &plan, TOLERANCE_M);
                        fid.push(f.copy());
                        (hidden, hidden_total) = (hidden + f.hidden_recovered, hidden_total + f.hidden_total);
                        if ran.fidelity.hidden_recovered < ran.fidelity.hidden_total {
                            missing += 1;
                            unreached += usize::from(ran.best.as_ref().is_some_and(|b| ranks_above(&truth, b)));
                        }
                    }
                    None => unplaced.push(g.name),
                }
            }
            let _ = writeln!(
                out,
                "| the true build, placed by this planner ({name}: its ceiling) | — | {:.3} | {hidden}/{hidden_total} ({:.0} %) | — | — |",
                mean_std(&fid).0,
                100.0 * hidden as f64 / hidden_total.max(1) as f64
            );
            if !unplaced.is_empty() {
                let _ = writeln!(
                    out,
                    "({name}: the QP could not place the true build of {unplaced:?}, left out of its ceiling)"
                );
            }
            let _ = writeln!(
                out,
                "({name}: of the {missing} plans that miss a hidden primitive, {unreached} rank below the true build \
                 by the planner's own ranking: the search did not reach it)"
            );
        }
        if options.suite_seeds > 1 {
            out += &over_seeds(options, base, runs);
        }
        if base.planner.palm_clearance {
            let fingers_only = base.with(|p| p.palm_clearance = false);
            let ok = (0..options.generated).filter(|&k| run_one(&suite::generated(k), &fingers_only).success).count();
            let _ = writeln!(
                out,
                "the same scenes keeping only the fingers clear (`--no-palm-clearance`): {ok}/{} successes",
                options.generated
            );
        }
    }
    out
}

/// The default configuration's copy of the generated suite over `options.suite_seeds`
/// planner seeds: the scenes are the same for every seed, only the search's generator
/// differs, so the spread says how much a copy owes to one seed's luck. `first` holds the
/// configured seed's runs, measured already.
fn over_seeds(options: &BenchOptions, base: &Settings, first: Vec<Run>) -> String {
    let mut out = String::new();
    let seed = base.planner.seed;
    let last = seed + options.suite_seeds - 1;
    let _ = writeln!(out, "\n### The same, over planner seeds {seed} to {last} (camera and mask, the default)\n");
    let _ = writeln!(
        out,
        "| seed | success | copy fidelity, mean | hidden recovered | median ms | slowest ms |\n|---|---|---|---|---|---|"
    );
    let mut totals = Vec::new();
    let mut runs = first;
    for s in seed..=last {
        if s != seed {
            let seeded = base.seeded(s);
            runs = (0..options.generated).map(|k| run_one(&suite::generated(k), &seeded)).collect();
        }
        let t = SuiteTotals::of(&runs);
        let _ = writeln!(out, "| {s} | {} |", t.cells());
        totals.push(t);
    }
    let n = totals.len().max(1) as f64;
    let mean = |f: &dyn Fn(&SuiteTotals) -> f64| totals.iter().map(f).sum::<f64>() / n;
    let (hidden, hidden_total) = (mean(&|t| t.hidden as f64), mean(&|t| t.hidden_total as f64));
    let _ = writeln!(
        out,
        "| mean | {:.1}/{} | {:.3} | {hidden:.1}/{hidden_total:.0} ({:.0} %) | {:.1} | {:.0} |",
        mean(&|t| t.successes as f64),
        options.generated,
        mean(&|t| t.fidelity),
        100.0 * hidden / hidden_total.max(1.0),
        mean(&|t| t.median_ms),
        mean(&|t| t.slowest_ms)
    );
    out
}

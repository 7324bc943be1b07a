//! Criterion benches of the planner's inner loop on the suite's structure C (N = 11):
//! one position solve with penetration removal, one whole rollout (operators, positions,
//! reward), and the exact static check of every prefix of a finished plan (with the LP
//! alone as its baseline).

use copycell_planner::positions::place;
use copycell_planner::reward::Matches;
use copycell_planner::search::random_build;
use copycell_planner::stability::{self, Standing};
use copycell_planner::{Problem, QpForm, Settings, suite};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let scene = suite::paper_structures().swap_remove(2).synth.scene;
    let settings = Settings::default();
    let problem = Problem::new(&scene, &settings).expect("structure C is a valid problem");
    // A rollout whose positions exist, to time the QP on.
    let state = (0..10_000)
        .map(|seed| random_build(&problem, &settings, seed))
        .find(|s| place(&problem, &settings, s).is_ok())
        .expect("some rollout of C is feasible");
    for (name, qp) in [
        ("decoupled", QpForm::Decoupled),
        ("decoupled-clarabel", QpForm::DecoupledClarabel),
        ("coupled", QpForm::Coupled),
    ] {
        let s = Settings { qp, ..settings.clone() };
        c.bench_function(&format!("qp with penetration removal, C, {name}"), |b| {
            b.iter(|| black_box(place(&problem, &s, black_box(&state)).is_ok()))
        });
    }
    let mut seed = 0;
    c.bench_function("one rollout, C (operators + QP + reward)", |b| {
        b.iter(|| {
            seed += 1;
            let state = random_build(&problem, &settings, seed);
            black_box(place(&problem, &settings, &state).map(|p| Matches::of(&problem, &state, &p).count()).ok())
        })
    });
    let (plan, outcome) = copycell_planner::solve(&scene, &settings, &mut || false).expect("C plans");
    assert_eq!(plan.steps.len(), 11);
    let best = outcome.best.expect("C is solved");
    let (friction, margin) = (settings.planner.friction, settings.planner.stability_margin_m);
    c.bench_function("exact static check of every prefix, C (11 primitives)", |b| {
        b.iter(|| black_box(stability::check(&problem, &best.state, &best.placement, friction, margin, true)))
    });
    // The baseline: every group by the LP, without the test without friction first.
    c.bench_function("exact static check of every prefix, C, by the LP alone", |b| {
        b.iter(|| black_box(Standing::lp_only(friction, margin, true).check(&problem, &best.state, &best.placement)))
    });
}

criterion_group!(planner, benches);
criterion_main!(planner);

//! `cargo bench -p copycell-motion --bench build`: planning every motion of a plan (grasps,
//! eight phases per step with RRT-Connect transfers and straight lines, the way home) for
//! the planner's plans of the suite's A, B and C over seeds 0–4, median and worst. Plans
//! motion refuses are counted, with the first reason. Then one RRT-Connect query at a time,
//! p50 and p99, among C's target structure and ten of its primitives already placed.

use std::path::Path;
use std::time::Instant;

use copycell_config::CellConfig;
use copycell_kinematics::Joints;
use copycell_motion::build::{Cell, plan_build};
use copycell_motion::collision::Obstacle;
use copycell_motion::rrt;
use copycell_planner::suite;
use copycell_planner::{Settings, solve};
use nalgebra::Translation3;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cell.toml");
    let config = CellConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let cell = Cell::from_config(&config).unwrap_or_else(|e| panic!("{e}"));
    println!("| structure | primitives | built | median (ms) | worst (ms) | first refusal |");
    println!("|---|---|---|---|---|---|");
    for s in suite::paper_structures() {
        let (mut times, mut built, mut refusal) = (Vec::new(), 0, String::new());
        for seed in 0..5 {
            let Ok((plan, _)) = solve(&s.synth.scene, &Settings::default().seeded(seed), &mut || false) else {
                continue;
            };
            let t = Instant::now();
            match plan_build(&cell, &s.synth.scene, &plan, &cell.home) {
                Ok(_) => built += 1,
                Err(e) if refusal.is_empty() => refusal = e.to_string(),
                Err(_) => {}
            }
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "| {} | {} | {built}/{} | {:.1} | {:.1} | {refusal} |",
            s.name,
            s.synth.truth.prims.len(),
            times.len(),
            times[times.len() / 2],
            times.last().copied().unwrap_or(0.0)
        );
    }
    generated(&cell);
    rrt_queries(&cell);
}

/// The planner's plans of the 30 generated scenes (seed 0): how many motion plans whole, and
/// why the others are refused (the first reason of each kind).
fn generated(cell: &Cell) {
    let (mut built, mut times, mut reasons) = (0, Vec::new(), Vec::<(String, usize)>::new());
    for k in 0..suite::GENERATED {
        let g = suite::generated(k);
        let Ok((plan, _)) = solve(&g.synth.scene, &Settings::default(), &mut || false) else { continue };
        let t = Instant::now();
        match plan_build(cell, &g.synth.scene, &plan, &cell.home) {
            Ok(_) => built += 1,
            Err(e) => {
                // The kind of refusal: the text after the step and phase.
                let text = e.to_string();
                let kind = text.split(": ").nth(1).unwrap_or(&text).to_string();
                match reasons.iter_mut().find(|(r, _)| *r == kind) {
                    Some((_, n)) => *n += 1,
                    None => reasons.push((kind, 1)),
                }
            }
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    println!("\n| generated scenes (seed 0) | planned whole | median (ms) | worst (ms) |");
    println!("|---|---|---|---|");
    println!(
        "| {} | {built} | {:.0} | {:.0} |",
        times.len(),
        times.get(times.len() / 2).copied().unwrap_or(0.0),
        times.last().copied().unwrap_or(0.0)
    );
    for (r, n) in reasons {
        println!("- refused {n}×: {r}");
    }
}

/// RRT-Connect between random free configurations, among C's target structure (where it
/// stands) and ten of its primitives placed in the build area: p50 and p99 per query.
fn rrt_queries(cell: &Cell) {
    let c = suite::paper_structures().swap_remove(2);
    let Ok((plan, _)) = solve(&c.synth.scene, &Settings::default(), &mut || false) else { return };
    let size = |i: usize| c.synth.scene.library.get(plan.steps[i].type_name.as_str()).map(|t| t.size / 2.0);
    let mut world = cell.fixed.clone();
    for (i, step) in plan.steps.iter().enumerate() {
        let Some(half) = size(i) else { continue };
        world.push(Obstacle::cuboid("target", *step.place.isometry(), half));
        if i < 10 {
            world.push(Obstacle::cuboid("placed", Translation3::from(cell.build_offset) * step.place.isometry(), half));
        }
    }
    let free = |q: &Joints| cell.collision.check(q, &world, None).is_ok();
    let mut rng = SmallRng::seed_from_u64(1);
    let mut sample = || loop {
        let q =
            Joints::from_fn(|j, _| rng.random_range(cell.limits.position_min[j]..cell.limits.position_max[j]) * 0.5);
        if free(&q) {
            return q;
        }
    };
    let (mut times, mut failed) = (Vec::new(), 0);
    for seed in 0..200u64 {
        let (a, b) = (sample(), sample());
        let t = Instant::now();
        let found = rrt::plan(&a, &b, &cell.limits, &cell.rrt, seed, &mut |q| free(q)).is_ok();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        failed += usize::from(!found);
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!("\n| RRT-Connect queries (C, 10 placed) | p50 (ms) | p99 (ms) | no path |");
    println!("|---|---|---|---|");
    println!("| {} random free pairs | {:.2} | {:.2} | {failed} |", times.len(), at(0.5), at(0.99));
}

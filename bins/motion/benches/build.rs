//! `cargo bench -p copycell-motion --bench build`: planning every motion of a plan (grasps,
//! eight phases per step with RRT-Connect transfers and straight lines, the way home) for
//! the planner's plans of the suite's A, B and C over seeds 0–4, median and worst. Plans
//! motion refuses are counted, with the first reason.

use std::path::Path;
use std::time::Instant;

use copycell_config::CellConfig;
use copycell_motion::build::{Cell, plan_build};
use copycell_planner::suite;
use copycell_planner::{Settings, solve};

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
}

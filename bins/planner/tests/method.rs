//! The method on the suite's structures, without shared memory: plans are solved, valid by
//! the independent checks, and reproducible bit for bit; the solvers agree; the exact static
//! check tells standing structures from falling ones.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_model::{Operator, PlanStatus};
use copycell_planner::active_set::DiffQp;
use copycell_planner::convex::{Program, Row};
use copycell_planner::strips::{Rules, State};
use copycell_planner::suite::{self, BenchScene};
use copycell_planner::verify::{Flaw, verify};
use copycell_planner::{QpForm, Settings, solve};
use proptest::prelude::*;

fn structures() -> Vec<BenchScene> {
    suite::paper_structures()
}

#[test]
fn a_b_and_c_show_as_many_primitives_as_the_papers_structures() {
    let seen: Vec<(usize, usize)> =
        structures().iter().map(|s| (s.synth.true_detections().len(), s.synth.truth.prims.len())).collect();
    assert_eq!(seen, [(5, 5), (6, 8), (8, 11)]);
}

#[test]
fn a_b_and_c_are_solved_and_every_plan_passes_the_independent_checks() {
    for s in structures() {
        for seed in 0..4 {
            let settings = Settings::default().seeded(seed);
            let (plan, _) = solve(&s.synth.scene, &settings, &mut || false).unwrap();
            assert_eq!(plan.status, PlanStatus::Solved, "{} seed {seed}", s.name);
            assert_eq!(plan.steps.len(), s.synth.truth.prims.len());
            verify(&s.synth.scene, &plan, &settings).unwrap();
            let matched: Vec<usize> = plan.steps.iter().filter_map(|st| st.detection).collect();
            for d in s.synth.true_detections() {
                assert!(matched.contains(&d), "{} seed {seed}: detection {d} unmatched", s.name);
            }
        }
    }
}

#[test]
fn the_same_scene_settings_and_seed_give_the_same_plan_bit_for_bit() {
    let c = &structures()[2];
    let settings = Settings::default().seeded(7);
    let text = |p: &copycell_model::Plan| {
        let mut p = p.clone();
        p.elapsed_ms = 0.0;
        p.to_json_string()
    };
    let a = solve(&c.synth.scene, &settings, &mut || false).unwrap().0;
    let b = solve(&c.synth.scene, &settings, &mut || false).unwrap().0;
    assert_eq!(text(&a), text(&b));
    assert_eq!(a.id(), b.id());
    // Another seed explores differently (it may or may not end at the same plan).
    let other = solve(&c.synth.scene, &settings.seeded(8), &mut || false).unwrap().0;
    assert_eq!(other.status, PlanStatus::Solved);
}

/// The polish's neighbours are judged on several threads, and the candidates the search
/// sets aside are fitted on one of their own; the plan, and every counter of the search, is
/// the same whatever their number. B and C, a generated scene whose polish places over two
/// hundred neighbours, and one whose search sets ten candidates aside.
#[test]
fn the_plan_does_not_depend_on_the_number_of_threads() {
    let mut scenes = structures().split_off(1);
    scenes.push(suite::generated(10));
    scenes.push(suite::generated(12));
    let mut set_aside = 0;
    for s in &scenes {
        let run = |threads: usize| {
            let settings = Settings::default().with(|p| p.threads = threads);
            let (mut plan, outcome) = solve(&s.synth.scene, &settings, &mut || false).unwrap();
            plan.elapsed_ms = 0.0;
            (plan.to_json_string(), outcome.stats)
        };
        let one = run(1);
        assert!(one.1.polish_moves > 0 && one.1.fitted > 0, "{}: {:?}", s.name, one.1);
        set_aside += one.1.search_fits;
        for threads in [2, 3] {
            assert_eq!(run(threads), one, "{} on {threads} threads", s.name);
        }
    }
    assert!(set_aside >= 10, "{set_aside} candidates set aside");
}

#[test]
fn the_three_qp_forms_find_the_same_plans() {
    // Without the refinement for centred builds: it ranks builds by how centred they are,
    // which the solvers' tolerances move a little, so each may keep another of the equally
    // centred build orders it meets.
    // Nor with the foreground mask: it ranks builds by whole cells of their silhouettes,
    // which a tolerance's worth of difference in a position can flip.
    let b = &structures()[1];
    let base = Settings::default().with(|p| {
        p.refine_rollouts = 0;
        p.use_foreground_mask = false;
    });
    let plans: Vec<_> = [QpForm::Decoupled, QpForm::DecoupledClarabel, QpForm::Coupled]
        .into_iter()
        .map(|qp| solve(&b.synth.scene, &Settings { qp, ..base.clone() }, &mut || false).unwrap().0)
        .collect();
    for p in &plans[1..] {
        assert_eq!(p.steps.len(), plans[0].steps.len());
        for (a, b) in p.steps.iter().zip(&plans[0].steps) {
            assert_eq!((a.object, a.operator, a.detection), (b.object, b.operator, b.detection));
            // Matched primitives are pinned by their detections; clarabel resolves the light
            // pull on inferred ones only to its tolerance.
            if a.detection.is_some() {
                assert!((a.place.position() - b.place.position()).norm() < 1e-4);
            }
        }
    }
}

#[test]
fn a_false_positive_ends_in_unmatched_detections_and_a_tilted_estimate_is_an_outlier() {
    let mut scene = structures()[0].synth.scene.clone();
    let extra = scene.target[0].clone();
    let mut fp = extra.clone();
    // A second detection of the first primitive's type floating in the air: no plan can match it.
    fp.pose =
        copycell_model::Pose::new(fp.pose.position() + nalgebra::Vector3::new(0.0, 0.3, 0.25), fp.pose.rotation());
    scene.target.push(fp);
    let mut tilted = extra;
    tilted.pose = copycell_model::Pose::new(
        tilted.pose.position() + nalgebra::Vector3::new(0.2, 0.0, 0.0),
        nalgebra::UnitQuaternion::from_euler_angles(0.4, 0.0, 0.0),
    );
    scene.target.push(tilted);
    let n = scene.target.len();
    let (plan, _) = solve(&scene, &Settings::default(), &mut || false).unwrap();
    assert_eq!(plan.status, PlanStatus::Partial);
    assert_eq!(plan.unmatched_detections, vec![n - 2, n - 1]);
    assert_eq!(plan.steps.len(), 5);
    verify(&scene, &plan, &Settings::default()).unwrap();
}

#[test]
fn a_plan_that_only_stands_once_finished_is_refused_by_the_prefix_check() {
    let a = &structures()[0];
    let settings = Settings::default();
    let (mut plan, _) = solve(&a.synth.scene, &settings, &mut || false).unwrap();
    verify(&a.synth.scene, &plan, &settings).unwrap();
    // Shift the top cube off its support: the final structure then falls.
    let last = plan.steps.len() - 1;
    let p = plan.steps[last].place.position() + nalgebra::Vector3::new(0.0, 0.06, 0.0);
    plan.steps[last].place = copycell_model::Pose::new(p, plan.steps[last].place.rotation());
    assert!(
        matches!(verify(&a.synth.scene, &plan, &settings), Err(Flaw::Falls(5))),
        "{:?}",
        verify(&a.synth.scene, &plan, &settings)
    );
    // Two pillars then the lintel: placing the lintel on one pillar only would fall.
    let (mut plan, _) = solve(&a.synth.scene, &settings, &mut || false).unwrap();
    let bridge = plan.steps.iter().position(|s| s.operator == Operator::PutOnAlongY).unwrap();
    plan.steps[bridge].operator = Operator::PutOn;
    plan.steps[bridge].supports.truncate(1);
    assert!(verify(&a.synth.scene, &plan, &settings).is_err());
}

#[test]
fn a_primitive_wider_than_the_stroke_is_refused_with_a_clear_message() {
    let scene = structures()[0].synth.scene.clone();
    let mut settings = Settings::default();
    settings.gripper.stroke_m = 0.04;
    let e = solve(&scene, &settings, &mut || false).unwrap_err().to_string();
    assert!(e.contains("layout[") && e.contains("cannot hold it") && e.contains("stroke"), "{e}");
}

#[test]
fn a_primitive_an_open_detection_needs_is_not_spare() {
    use copycell_planner::problem::Problem;
    use copycell_planner::strips::{Action, Support};
    // C: five pillars, three of them detected; two brick-120 lintels, one detected.
    let c = structures().swap_remove(2);
    let problem = Problem::new(&c.synth.scene, &Settings::default()).unwrap();
    let ty = |name: &str| problem.types.iter().position(|t| t.name.as_str() == name).unwrap();
    let (pillar, lintel) = (ty("pillar-60"), ty("brick-120"));
    let mut state = State::new();
    assert_eq!((state.spare(&problem, pillar), state.spare(&problem, lintel)), (2, 1));
    // Infer both spare pillars: the two left are the detections'.
    for &prim in &problem.prims_of_type[pillar][..2] {
        let action = Action { prim, target: None, rotated: false, support: Support::Table };
        assert!(!state.gives_up_a_detection(&problem, &action));
        state.apply(&problem, action);
    }
    assert_eq!(state.spare(&problem, pillar), 0);
    let third = problem.prims_of_type[pillar][2];
    let inferred = Action { prim: third, target: None, rotated: false, support: Support::Table };
    assert!(state.gives_up_a_detection(&problem, &inferred));
    let t = problem.targets.iter().position(|t| t.ty == pillar).unwrap() as u8;
    assert!(!state.gives_up_a_detection(&problem, &Action { target: Some(t), ..inferred }));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The exact dual active-set solver and clarabel agree on random position problems.
    #[test]
    fn the_active_set_solver_agrees_with_clarabel(
        n in 2usize..9,
        weights in proptest::collection::vec(prop_oneof![Just(1e-4), 0.5f64..2.0], 9),
        goals in proptest::collection::vec(-0.2f64..0.2, 9),
        raw in proptest::collection::vec((0usize..9, 0usize..9, -0.05f64..0.1), 0..24),
    ) {
        let constraints: Vec<(usize, usize, f64)> =
            raw.into_iter().map(|(i, j, b)| (i % n, j % n, b)).filter(|(i, j, _)| i != j).collect();
        let qp = DiffQp {
            h: weights[..n].iter().map(|w| 2.0 * w).collect(),
            c: (0..n).map(|i| -2.0 * weights[i] * goals[i]).collect(),
            constraints: constraints.clone(),
        };
        let mut prog = Program::new(n);
        prog.p_diag = qp.h.clone();
        prog.q = qp.c.clone();
        for &(i, j, b) in &constraints {
            prog.inequalities.push(Row::new(&[(i, 1.0), (j, -1.0)], b));
        }
        let objective = |x: &[f64]| -> f64 { (0..n).map(|i| 0.5 * qp.h[i] * x[i] * x[i] + qp.c[i] * x[i]).sum() };
        match (qp.solve(), prog.solve()) {
            (Ok(ours), Ok(theirs)) => {
                for &(i, j, b) in &constraints {
                    prop_assert!(ours[i] - ours[j] <= b + 1e-9, "ours violates x{} - x{} <= {}", i, j, b);
                }
                // Ours is exact: never worse than clarabel's, and equal to its tolerance.
                let (fo, ft) = (objective(&ours), objective(&theirs));
                prop_assert!(fo <= ft + 1e-9, "ours {} worse than clarabel's {}: {:?} vs {:?}", fo, ft, ours, theirs);
                prop_assert!(ft - fo <= 1e-6 * (1.0 + fo.abs()), "{} vs {}", fo, ft);
                for (a, b) in ours.iter().zip(&theirs) {
                    prop_assert!((a - b).abs() < 0.02, "{:?} vs {:?}", ours, theirs);
                }
            }
            (Err(_), Err(_)) => {}
            (ours, theirs) => prop_assert!(false, "disagree: {:?} vs {:?}", ours, theirs),
        }
    }
}

/// The independent rigid-body simulation agrees that the suite's A, B and C stand
/// (`cargo test -p copycell-planner --features physics`).
#[cfg(feature = "physics")]
#[test]
fn rapier_builds_a_b_and_c_step_by_step_without_a_fall() {
    for s in structures() {
        let (plan, _) = solve(&s.synth.scene, &Settings::default(), &mut || false).unwrap();
        let moved = copycell_planner::physics::max_displacement(&s.synth.scene, &plan, 0.5);
        assert!(moved.horizontal < copycell_planner::physics::FALL_THRESHOLD_M, "{}: {moved:?}", s.name);
        // Its highest single-support primitive, moved to overhang its support's +x edge by
        // 1 mm, falls there; 1 mm short of the edge, it stands. Only it and what carries it
        // are built, so that no neighbour catches it as it tips.
        let top = (0..plan.steps.len())
            .filter(|&i| plan.steps[i].supports.len() == 1)
            .max_by(|&a, &b| plan.steps[a].place.position().z.total_cmp(&plan.steps[b].place.position().z))
            .unwrap();
        let support = plan.steps.iter().find(|t| t.object == plan.steps[top].supports[0]).unwrap();
        let size = s.synth.scene.library.get(support.type_name.as_str()).unwrap().size;
        let edge = support.place.position().x + if support.rotated { size.y } else { size.x } / 2.0;
        for (overhang, falls) in [(-0.001, false), (0.001, true)] {
            let mut moved_top = plan.clone();
            moved_top.steps.truncate(top + 1);
            let mut column = vec![moved_top.steps[top].object];
            for k in (0..top).rev() {
                let carries = moved_top.steps[k + 1..]
                    .iter()
                    .any(|t| column.contains(&t.object) && t.supports.contains(&moved_top.steps[k].object));
                if carries {
                    column.push(moved_top.steps[k].object);
                }
            }
            moved_top.steps.retain(|t| column.contains(&t.object));
            let last = moved_top.steps.len() - 1;
            let mut p = moved_top.steps[last].place.position();
            p.x = edge + overhang;
            moved_top.steps[last].place = copycell_model::Pose::new(p, moved_top.steps[last].place.rotation());
            let m = copycell_planner::physics::max_displacement(&s.synth.scene, &moved_top, 0.5);
            assert_eq!(
                m.horizontal > copycell_planner::physics::FALL_THRESHOLD_M,
                falls,
                "{} {overhang}: {m:?}",
                s.name
            );
        }
    }
}

#[test]
fn the_load_path_constraints_repair_many_builds_the_papers_constraints_let_fall() {
    use copycell_planner::positions::{Placement, Rigour, place_as};
    use copycell_planner::problem::Problem;
    use copycell_planner::search::random_build;
    use copycell_planner::stability::{self, Stability};
    // The builds the search's own rollouts make (without the foreground mask, which moves
    // the hidden primitives that carry nothing to where it shows them).
    let settings = Settings::default().with(|p| p.use_foreground_mask = false);
    let (mut paper_falls, mut repaired, mut strict_falls) = (0, 0, 0);
    for scene in [structures().swap_remove(2), suite::generated(29), suite::generated(17)] {
        let problem = Problem::new(&scene.synth.scene, &settings).unwrap();
        for seed in 0..60 {
            let state = random_build(&problem, &settings, seed);
            let stands = |rigour| {
                let p = place_as(&problem, &settings, &state, rigour).ok()?;
                let built = state.reordered(&problem, &p.order);
                let p = Placement { order: (0..built.steps.len()).collect(), ..p };
                let margin = settings.planner.stability_margin_m;
                Some(
                    stability::check(&problem, &built, &p, settings.planner.friction, margin, true)
                        == Stability::Stands,
                )
            };
            let strict = stands(Rigour::LoadPaths);
            strict_falls += usize::from(strict == Some(false));
            if stands(Rigour::Paper) == Some(false) {
                paper_falls += 1;
                repaired += usize::from(strict == Some(true));
            }
        }
    }
    assert!(paper_falls >= 30, "the builds exercise too few falls: {paper_falls}");
    assert!(5 * repaired > 2 * paper_falls, "{repaired} of {paper_falls} repaired");
    // Not sufficient everywhere (a bridge on a bridge passes its load on unchecked), but far
    // less often wrong.
    assert!(3 * strict_falls < paper_falls, "{strict_falls} fall under load paths, {paper_falls} under the paper's");
}

#[test]
fn prefixes_checked_group_by_group_and_remembered_fall_where_whole_prefixes_do() {
    use copycell_planner::positions::{Placement, Rigour, place_as};
    use copycell_planner::problem::Problem;
    use copycell_planner::search::random_build;
    use copycell_planner::stability::{self, Stability, Standing};
    // The rollouts' builds, a third of which fall somewhere on the way: each prefix checked
    // whole, by one LP over every body, against the check the search makes (only the group
    // the newest step joins, lone primitives on the table taken as standing, prefixes met
    // before remembered).
    let settings = Settings::default();
    let (friction, margin) = (settings.planner.friction, settings.planner.stability_margin_m);
    let new = || Standing::new(friction, margin, true);
    let (mut falls, mut remembered) = (0, new());
    for scene in [structures().swap_remove(2), suite::generated(29), suite::generated(17)] {
        let problem = Problem::new(&scene.synth.scene, &settings).unwrap();
        for seed in 0..40 {
            let state = random_build(&problem, &settings, seed);
            let Ok(p) = place_as(&problem, &settings, &state, Rigour::Paper) else { continue };
            let built = state.reordered(&problem, &p.order);
            let p = Placement { order: (0..built.steps.len()).collect(), ..p };
            let whole = (1..=built.steps.len())
                .find(|&k| !stability::stands(&problem, &built, &p, k, friction, margin))
                .map_or(Stability::Stands, |steps| Stability::Falls { steps });
            falls += usize::from(whole != Stability::Stands);
            assert_eq!(stability::check(&problem, &built, &p, friction, margin, true), whole, "seed {seed}");
            assert_eq!(remembered.check(&problem, &built, &p), whole, "seed {seed}, remembered");
            assert_eq!(remembered.check(&problem, &built, &p), whole, "seed {seed}, asked twice");
        }
        remembered = new();
    }
    assert!(falls >= 10, "the builds exercise too few falls: {falls}");
}

#[test]
fn a_blocked_detection_asks_for_the_supports_the_hidden_primitives_can_stack_to() {
    use copycell_planner::problem::Problem;
    use copycell_planner::strips::State;
    // C's deck rests 9 cm up, on lintels on pillars; the rear pillars and lintel are hidden.
    let c = structures().swap_remove(2);
    let problem = Problem::new(&c.synth.scene, &Settings::default()).unwrap();
    let mut wanted = Vec::new();
    State::new().wanted_tops(&problem, false, &mut wanted);
    let has = |top: f64| wanted.iter().any(|w| (w - top).abs() < 4e-3);
    assert!(has(0.06) && has(0.09), "a pillar on the table, or a lintel on pillars: {wanted:?}");
    assert!(wanted.iter().all(|&w| w > problem.table_z), "{wanted:?}");
}

#[test]
fn a_detection_that_could_bridge_two_hidden_legs_often_waits_for_the_second() {
    use copycell_planner::problem::Problem;
    use copycell_planner::search::random_build;
    use copycell_planner::strips::Support;
    // B's rear brick rests on two hidden pillars. Taken as soon as the first is built, it
    // would always rest on that one alone; half the time it waits for the second.
    let b = structures().swap_remove(1);
    let settings = Settings::default();
    let problem = Problem::new(&b.synth.scene, &settings).unwrap();
    let (mut bridged, mut alone) = (0, 0);
    for seed in 0..200 {
        let state = random_build(&problem, &settings, seed);
        let inferred = |p: u8| state.target_of(p).is_none();
        for a in state.steps.iter().filter(|a| a.target.is_some()) {
            match a.support {
                Support::Along { low, high, .. } if inferred(low) && inferred(high) => bridged += 1,
                Support::On(s) if inferred(s) && problem.prims[a.prim as usize].ty != problem.prims[s as usize].ty => {
                    alone += 1
                }
                _ => {}
            }
        }
    }
    assert!(bridged >= 40 && alone >= 40, "{bridged} builds bridge two hidden legs, {alone} rest on one");
}

#[test]
fn patience_counts_from_the_last_plan_that_matched_more() {
    use copycell_planner::search::{StopReason, search};
    // gen-06's search cannot match every detection; it stops at its patience. Tidier plans
    // matching as many come on long after the last one that matched more, and do not put
    // the stop off.
    let g = suite::generated(6);
    let settings = Settings::default().with(|p| {
        p.patience_rollouts = 300;
        p.evidence_patience_rollouts = 0;
        p.polish_moves = 0;
        p.search_fits = 0;
    });
    let problem = copycell_planner::Problem::new(&g.synth.scene, &settings).unwrap();
    let outcome = search(&problem, &settings, &mut || false);
    assert_eq!(outcome.stop, StopReason::Patience, "{:?}", outcome.stats);
    assert_eq!(outcome.stats.rollouts, outcome.stats.matched_at + 300, "{:?}", outcome.stats);
}

/// The scene the proptest below once failed on (seed 907630): two bricks stacked on the
/// table, a pillar on them and three pillars beside, every one detected; with `moved`, one
/// detection moved down by `dz`.
fn stacked_bricks(moved: Option<(usize, f64)>) -> (copycell_model::Scene, Settings) {
    use copycell_planner::synth::{self, SynthSettings};
    let library = suite::library();
    let settings = Settings::default().seeded(907630).with(|p| p.max_rollouts = 300);
    let mut rng = synth::rng(907630);
    let truth = synth::random_truth(&library, 6, &mut rng, &settings).unwrap();
    let mut scene = synth::observe_at_random("stacked", &library, &truth, &SynthSettings::default(), &mut rng).scene;
    if let Some((t, dz)) = moved {
        let d = &mut scene.target[t];
        d.pose = copycell_model::Pose::new(d.pose.position() + nalgebra::Vector3::new(0.0, 0.0, dz), d.pose.rotation());
    }
    (scene, settings)
}

#[test]
fn a_detection_moved_out_of_reach_is_given_up_and_the_rest_still_copied() {
    // Moved 2.8 cm down, the lower brick's detection is under the table, or the upper one's
    // is where the lower one is: no plan matches both. Each once ended the search with no
    // plan at all, every rollout's bridge of a pillar on two pillars too close for the fingers.
    for t in [0, 1] {
        let (scene, settings) = stacked_bricks(Some((t, -0.028)));
        let (plan, _) = solve(&scene, &settings, &mut || false).unwrap();
        assert_eq!(plan.steps.len(), 6, "brick {t} moved: every primitive is placed");
        assert_eq!(plan.status, PlanStatus::Partial, "brick {t} moved");
        assert_eq!(plan.unmatched_detections, [t], "brick {t} moved");
        verify(&scene, &plan, &settings).unwrap();
    }
}

#[test]
fn a_bridge_is_refused_whose_supports_the_fingers_cannot_stand_apart_for() {
    use copycell_geometry::Axis;
    use copycell_planner::strips::{Action, Support};
    let (scene, settings) = stacked_bricks(None);
    let problem = copycell_planner::Problem::new(&scene, &settings).unwrap();
    let pillars = &problem.prims_of_type[problem.prims[2].ty];
    let brick = problem.prims_of_type[problem.prims[0].ty][0];
    let mut state = State::new();
    for &p in &pillars[..2] {
        state.apply(&problem, Action { prim: p, target: None, rotated: false, support: Support::Table });
    }
    let across = |prim| Action {
        prim,
        target: None,
        rotated: false,
        support: Support::Along { axis: Axis::Y, low: pillars[0], high: pillars[1] },
    };
    let loose = settings.clone().with(|p| p.gripper_clearance = false);
    // A pillar spans 3 cm: its supports stand at most 3 cm less twice the minimum contact
    // apart, too close for the fingers that place the second.
    assert!(!state.admissible(&problem, &Rules::new(&problem, &settings), &across(pillars[2])));
    assert!(state.admissible(&problem, &Rules::new(&problem, &loose), &across(pillars[2])));
    // A brick spans 8 cm: room.
    assert!(state.admissible(&problem, &Rules::new(&problem, &settings), &across(brick)));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// On random scenes (random structures, cameras, misses, false positives, outliers, and
    /// detections moved anywhere) the planner never panics, and whatever plan it writes
    /// passes the independent checks.
    #[test]
    fn any_valid_scene_gets_a_plan_that_passes_the_checks(
        seed in 0u64..1_000_000,
        n in 2usize..12,
        false_positives in 0usize..3,
        outliers in 0usize..2,
        moved in proptest::collection::vec((0usize..32, -0.1f64..0.1, -0.1f64..0.1, -0.05f64..0.05), 0..3),
    ) {
        use copycell_planner::synth::{self, SynthSettings};
        let library = suite::library();
        let settings = Settings::default().seeded(seed).with(|p| p.max_rollouts = 300);
        let mut rng = synth::rng(seed);
        let Some(truth) = synth::random_truth(&library, n, &mut rng, &settings) else { return Ok(()) };
        let synth_settings = SynthSettings { false_positives, outliers, ..SynthSettings::default() };
        let mut scene = synth::observe_at_random("prop", &library, &truth, &synth_settings, &mut rng).scene;
        let count = scene.target.len();
        for (i, dx, dy, dz) in moved {
            if count > 0 {
                let d = &mut scene.target[i % count];
                let p = d.pose.position() + nalgebra::Vector3::new(dx, dy, dz);
                d.pose = copycell_model::Pose::new(p, d.pose.rotation());
            }
        }
        let (plan, _) = solve(&scene, &settings, &mut || false).unwrap();
        prop_assert_eq!(plan.steps.len(), n, "every primitive is placed");
        prop_assert!(matches!(plan.status, PlanStatus::Solved | PlanStatus::Partial), "{:?}", plan.status);
        if let Err(flaw) = verify(&scene, &plan, &settings) {
            prop_assert!(false, "{}", flaw);
        }
    }
}

#[test]
fn the_operator_filter_admits_every_step_of_each_suite_structures_own_build() {
    // The filter only applies certain tests, whatever the detection noise: the truth's own
    // build order, matching what was seen, must pass it at every step.
    let settings = Settings::default();
    let mut scenes = suite::paper_structures();
    scenes.extend((0..suite::GENERATED).map(suite::generated));
    for s in &scenes {
        let problem = copycell_planner::Problem::new(&s.synth.scene, &settings).unwrap();
        let truth = copycell_planner::synth::truth_build(&s.synth, &problem);
        let rules = Rules::new(&problem, &settings);
        let mut state = State::new();
        for (k, action) in truth.steps.iter().enumerate() {
            assert!(state.admissible(&problem, &rules, action), "{}: step {k} ({action:?}) refused", s.name);
            state.apply(&problem, *action);
        }
        let matched = truth.steps.iter().filter(|a| a.target.is_some()).count();
        assert_eq!(matched, s.synth.true_detections().len(), "{}", s.name);
    }
}

#[test]
fn an_inferred_primitive_in_plain_view_contradicts_the_image_and_one_hidden_does_not() {
    use copycell_planner::evidence::{Evidence, judge};
    use copycell_planner::positions::place;
    let settings = Settings::default();
    let evidence = |s: &BenchScene, scene: &copycell_model::Scene| -> Evidence {
        let problem = copycell_planner::Problem::new(scene, &settings).unwrap();
        let mut synth = s.synth.clone();
        synth.scene = scene.clone();
        let state = copycell_planner::synth::truth_build(&synth, &problem);
        let placement = place(&problem, &settings, &state).unwrap();
        judge(&problem, &state, &placement, 0.5, 0.2)
    };
    let count = |s: &BenchScene, scene: &copycell_model::Scene| evidence(s, scene).contradictions();
    let [a, _, c] = &structures()[..] else { panic!("three structures") };
    assert_eq!(count(a, &a.synth.scene), 0, "A as seen");
    // C's rear arch is inferred, behind the front one and under the deck.
    assert_eq!(count(c, &c.synth.scene), 0, "C as seen");
    // Had the cube on top of A been seen tilted (an outlier), it is inferred, in plain view;
    // the tilted estimate where it stands explains it.
    let mut scene = a.synth.scene.clone();
    let cube = scene.target.iter().position(|d| d.type_name.as_str() == "cube-40").unwrap();
    let pose = scene.target[cube].pose;
    let tilt = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), 0.5);
    scene.target[cube].pose = copycell_model::Pose::new(pose.position(), tilt * pose.rotation());
    assert_eq!(evidence(a, &scene), Evidence::default(), "A with its top cube an outlier where it stands");
    // Estimated 30 cm away, the outlier explains nothing there: the cube would have been seen.
    let far = pose.position() + nalgebra::Vector3::new(0.0, 0.3, 0.0);
    scene.target[cube].pose = copycell_model::Pose::new(far, tilt * pose.rotation());
    let seen = evidence(a, &scene);
    assert_eq!(seen.contradictions(), 1, "A with its top cube an outlier elsewhere");
    assert!(seen.inferred_seen > 0.5 && seen.inferred_seen <= 1.0, "{seen:?}");
    // Without a camera there is no evidence either way.
    scene.camera = None;
    assert_eq!(evidence(a, &scene), Evidence::default(), "no camera");
}

#[test]
fn false_positives_beside_the_structure_are_left_out() {
    // Every fifth generated scene has a phantom primitive floating beside the structure, on a
    // hidden support. Matching it needs that support in view, or hides something that was
    // seen; the plan leaves it out, and matches every true detection. (gen-1 is the exception
    // the note of issue 8 records: its phantom ties a true detection whose own plan needs a
    // hidden cube in plain view, where the detector missed it. With the foreground mask, it
    // is gen-6: the notes of issue 8 say why; its case is checked on the camera alone.)
    let camera_only = Settings::default().with(|p| p.use_foreground_mask = false);
    let matches_every_true_detection = |g: &BenchScene, plan: &copycell_model::Plan| {
        let matched: Vec<usize> = plan.steps.iter().filter_map(|s| s.detection).collect();
        g.synth.true_detections().iter().all(|d| matched.contains(d))
    };
    for k in [6, 11, 16, 21, 26] {
        let g = suite::generated(k);
        let settings = if k == 6 { camera_only.clone() } else { Settings::default() };
        let phantom =
            g.synth.sources.iter().position(|s| *s == copycell_planner::synth::Source::FalsePositive).unwrap();
        let (plan, _) = solve(&g.synth.scene, &settings, &mut || false).unwrap();
        assert!(plan.unmatched_detections.contains(&phantom), "gen-{k}: {:?}", plan.unmatched_detections);
        assert!(plan.steps.iter().all(|s| s.detection != Some(phantom)));
        assert!(matches_every_true_detection(&g, &plan), "gen-{k}: {:?}", plan.unmatched_detections);
        verify(&g.synth.scene, &plan, &settings).unwrap();
    }
    // gen-6's search ends matching the phantom, a cube, and stands a column of detections on
    // a hidden brick where the original has a cube, 1 cm lower: the detection in the column's
    // middle is left out. The polish swaps the phantom's cube and that brick; the column's
    // hidden brick then stands at the detection's height, and takes it.
    let g = suite::generated(6);
    let (rough, _) = solve(&g.synth.scene, &camera_only.with(|p| p.polish_moves = 0), &mut || false).unwrap();
    assert!(!matches_every_true_detection(&g, &rough), "{:?}", rough.unmatched_detections);
}

#[test]
fn a_plan_that_matches_every_detection_but_contradicts_the_image_does_not_stop_the_search() {
    // gen-00: a plate and a pillar, hidden, stacked between a seen cube and a seen plate. Put
    // the wide plate low, on the cube, and it sticks out in plain view; under the top plate it
    // is hidden. Both orders match every detection.
    use copycell_planner::evidence::judge;
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    let g = suite::generated(0);
    let settings = Settings::default();
    let (plan, outcome) = solve(&g.synth.scene, &settings, &mut || false).unwrap();
    let best = outcome.best.as_ref().unwrap();
    assert_eq!(best.contradictions, 0);
    let f = fidelity(&g.synth, &plan, TOLERANCE_M);
    assert_eq!((f.hidden_recovered, f.hidden_total), (2, 2), "{plan:#?}");
    for s in plan.steps.iter().filter(|s| s.detection.is_none()) {
        let v = s.visible_fraction.unwrap();
        assert!(v <= settings.planner.inferred_visible_max, "{} would be seen: {v}", s.object);
    }
    // Blind to the image, the first plan matching every detection stops the search, and it
    // puts the plate in view.
    let blind = settings.with(|p| {
        p.inferred_visible_max = 1.0;
        p.detected_visible_min = 0.0;
        p.use_foreground_mask = false;
    });
    let problem = copycell_planner::Problem::new(&g.synth.scene, &settings).unwrap();
    let (_, outcome) = solve(&g.synth.scene, &blind, &mut || false).unwrap();
    let b = outcome.best.unwrap();
    assert!(judge(&problem, &b.state, &b.placement, 0.5, 0.2).contradictions() > 0);
}

#[test]
fn leftover_inferred_primitives_stand_near_the_structure_out_of_the_cameras_view() {
    // gen-16 and gen-24: primitives that neither carry nor rest on a detection go to a spot
    // hidden behind the detections, the nearest one, not far aside or to the origin.
    let settings = Settings::default();
    for k in [16, 24] {
        let g = suite::generated(k);
        let (plan, _) = solve(&g.synth.scene, &settings, &mut || false).unwrap();
        let seen: Vec<nalgebra::Vector2<f64>> = g.synth.scene.target.iter().map(|d| d.pose.position().xy()).collect();
        let centroid = seen.iter().sum::<nalgebra::Vector2<f64>>() / seen.len() as f64;
        let inferred: Vec<_> = plan.steps.iter().filter(|s| s.detection.is_none()).collect();
        assert!(!inferred.is_empty());
        for s in inferred {
            let v = s.visible_fraction.unwrap();
            assert!(v <= settings.planner.inferred_visible_max, "gen-{k} {}: seen {v}", s.object);
            let d = (s.place.position().xy() - centroid).norm();
            assert!(d <= 0.2, "gen-{k} {}: {d:.3} m from the detections", s.object);
        }
    }
}

#[test]
fn refining_keeps_searching_past_the_first_success_for_a_more_centred_build() {
    // Without the foreground mask, B is matched whole at the first rollout (the mask finds
    // fault with that build's silhouette). Refinement goes on, and keeps a build at least as
    // centred; without it the first one stands.
    let b = &structures()[1];
    let first = Settings::default().with(|p| p.use_foreground_mask = false);
    let refined = first.with(|p| p.refine_rollouts = 100);
    let (_, plain) = solve(&b.synth.scene, &first, &mut || false).unwrap();
    let (_, more) = solve(&b.synth.scene, &refined, &mut || false).unwrap();
    assert_eq!(plain.stats.rollouts, 1);
    assert!(more.stats.rollouts > 1 && more.stats.rollouts <= 101, "{}", more.stats.rollouts);
    let (p, m) = (plain.best.unwrap(), more.best.unwrap());
    assert_eq!((m.matches.count(), m.contradictions), (p.matches.count(), 0));
    assert!(m.untidiness <= p.untidiness, "{} vs {}", m.untidiness, p.untidiness);
}

#[test]
fn the_polish_turns_and_swaps_hidden_primitives_into_a_tidier_copy_that_explains_as_much() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    use copycell_planner::polish::{self, Move};
    // gen-13's first build lays the hidden plate under the cube column along x, across the
    // neighbouring brick, whose box pushes it 4 cm aside; turned, it sits under what it
    // carries, where the original has it.
    // Without the foreground mask: with it, the first build is fitted to the mask instead.
    let g = suite::generated(13);
    let polished = Settings::default().with(|p| p.use_foreground_mask = false);
    let rough = polished.with(|p| p.polish_moves = 0);
    let (rough_plan, r) = solve(&g.synth.scene, &rough, &mut || false).unwrap();
    let (plan, p) = solve(&g.synth.scene, &polished, &mut || false).unwrap();
    assert_eq!((r.stats.polish_moves, r.stats.polished), (0, 0));
    assert!(p.stats.polish_moves > 0 && p.stats.polished > 0, "{:?}", p.stats);
    assert!(p.stats.polish_moves <= polished.planner.polish_moves);
    assert_eq!(p.stats.rollouts, r.stats.rollouts, "the polish comes after the search");
    let (rb, pb) = (r.best.unwrap(), p.best.unwrap());
    assert!(pb.matches.count() >= rb.matches.count() && pb.contradictions <= rb.contradictions);
    assert!(pb.untidiness < rb.untidiness, "{} vs {}", pb.untidiness, rb.untidiness);
    let recovered = |plan| fidelity(&g.synth, plan, TOLERANCE_M).hidden_recovered;
    assert!(recovered(&plan) > recovered(&rough_plan), "{} vs {}", recovered(&plan), recovered(&rough_plan));
    verify(&g.synth.scene, &plan, &polished).unwrap();
    // A swap that would move a detection off the height it was seen at is no neighbour: the
    // hidden cube under the brick column may trade places with the hidden plate under it
    // (the column keeps its height), not with the plate under the other column, 2 cm thinner.
    let problem = copycell_planner::Problem::new(&g.synth.scene, &polished).unwrap();
    let rules = Rules::new(&problem, &polished);
    let (mut kept, mut refused) = (0, 0);
    for m in polish::moves(&problem, &rb.state, &rb.placement, polish::Reach::Local)
        .into_iter()
        .filter(|m| matches!(m, Move::Exchange { .. }))
    {
        match polish::apply(&problem, &rules, &rb.state, m) {
            None => refused += 1,
            Some(next) => {
                kept += 1;
                for a in next.steps.iter().filter(|a| a.target.is_some()) {
                    let seen = problem.targets[a.target.unwrap() as usize].position.z;
                    assert!((next.z(a.prim) - seen).abs() <= problem.epsilon_m, "{m:?}");
                }
            }
        }
    }
    assert!(kept > 0 && refused > 0, "{kept} kept, {refused} refused");
}

#[test]
fn polishing_the_runner_up_too_reaches_a_copy_the_best_alone_does_not() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    // gen-24's search (seed 0) ends on a build none of whose neighbours beats it; the build
    // it had before is another structure, and polished it becomes the better plan, which
    // recovers its hidden primitive (not without). Each start has a polish budget of its
    // own. (Without candidates set aside, nor earlier bests.)
    let g = suite::generated(24);
    let both = Settings::default()
        .with(|p| {
            p.search_fits = 0;
            p.polish_earlier_bests = 0;
        })
        .seeded(0);
    let best_only = both.with(|p| p.polish_runner_up = false);
    let (with, w) = solve(&g.synth.scene, &both, &mut || false).unwrap();
    let (without, wo) = solve(&g.synth.scene, &best_only, &mut || false).unwrap();
    assert_eq!(w.stats.rollouts, wo.stats.rollouts, "the search is the same");
    assert!(w.stats.polish_moves > wo.stats.polish_moves, "{:?} vs {:?}", w.stats, wo.stats);
    assert!(w.stats.polish_moves <= 2 * both.planner.polish_moves);
    let (wb, wob) = (w.best.unwrap(), wo.best.unwrap());
    assert!(wb.matches.count() >= wob.matches.count() && wb.contradictions <= wob.contradictions);
    assert_ne!(wb.state.steps, wob.state.steps, "another build");
    let recovered = |plan| fidelity(&g.synth, plan, TOLERANCE_M).hidden_recovered;
    assert!(recovered(&with) > recovered(&without), "{} vs {}", recovered(&with), recovered(&without));
    verify(&g.synth.scene, &with, &both).unwrap();
}

#[test]
fn a_candidate_set_aside_fitted_to_the_mask_becomes_a_better_copy() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    // gen-25 hides two primitives. The search (seed 0) sets aside builds that contradict the
    // image more than the best, their hidden primitives left where the mask shows table.
    // Fitted to the mask, one of them beats the best, and polished it becomes the plan: both
    // hidden primitives recovered, neither without.
    let g = suite::generated(25);
    let on = Settings::default().seeded(0);
    let off = on.with(|p| p.search_fits = 0);
    let (with, w) = solve(&g.synth.scene, &on, &mut || false).unwrap();
    let (without, wo) = solve(&g.synth.scene, &off, &mut || false).unwrap();
    assert_eq!(w.stats.rollouts, wo.stats.rollouts, "the search is the same");
    assert!(w.stats.search_fits > 0 && w.stats.search_fits <= on.planner.search_fits, "{:?}", w.stats);
    assert_eq!(wo.stats.search_fits, 0);
    let (wb, wob) = (w.best.unwrap(), wo.best.unwrap());
    assert!(wb.matches.count() >= wob.matches.count() && wb.contradictions <= wob.contradictions);
    let fidelity = |plan| fidelity(&g.synth, plan, TOLERANCE_M);
    let (fw, fwo) = (fidelity(&with), fidelity(&without));
    assert!(fw.hidden_recovered >= fwo.hidden_recovered + 2, "{fw:?} vs {fwo:?}");
    assert!(fw.recovered > fwo.recovered, "{fw:?} vs {fwo:?}");
    verify(&g.synth.scene, &with, &on).unwrap();
}

#[test]
fn a_cancel_during_the_polish_stops_it_and_keeps_the_best_so_far() {
    use copycell_planner::search::StopReason;
    // gen-4's polish places over a hundred builds, polling the caller before each, as the
    // search does before each rollout. Cancelled half-way through them, it stops there.
    let g = suite::generated(4);
    let settings = Settings::default();
    let mut polls = 0u64;
    let (_, whole) = solve(&g.synth.scene, &settings, &mut || {
        polls += 1;
        false
    })
    .unwrap();
    assert!(whole.stats.polish_moves > 50, "{:?}", whole.stats);
    let at = polls - whole.stats.polish_moves / 2;
    let mut polled = 0u64;
    let (plan, cut) = solve(&g.synth.scene, &settings, &mut || {
        polled += 1;
        polled >= at
    })
    .unwrap();
    assert_eq!(cut.stop, StopReason::Cancelled);
    assert_eq!(cut.stats.rollouts, whole.stats.rollouts, "the search itself ran whole");
    assert!(cut.stats.polish_moves > 0 && cut.stats.polish_moves < whole.stats.polish_moves, "{:?}", cut.stats);
    assert!(!plan.steps.is_empty(), "the best so far is kept");
}

#[test]
fn the_foreground_mask_puts_hidden_primitives_where_the_sliver_of_them_shows() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    // gen-7, gen-9 and gen-15 each hide primitives of which a sliver shows (10 to 30 % of
    // them), too little for the detector. The camera alone leaves them where they would be
    // hidden; the mask puts them where they show, and the copy recovers more of them.
    let masked = Settings::default();
    let camera_only = masked.with(|p| p.use_foreground_mask = false);
    for k in [7, 9, 15] {
        let g = suite::generated(k);
        assert!(g.synth.scene.foreground.is_some(), "the synthesiser gives the mask");
        let (with, outcome) = solve(&g.synth.scene, &masked, &mut || false).unwrap();
        let (without, _) = solve(&g.synth.scene, &camera_only, &mut || false).unwrap();
        let recovered = |plan| fidelity(&g.synth, plan, TOLERANCE_M).hidden_recovered;
        assert!(recovered(&with) > recovered(&without), "gen-{k}: {} vs {}", recovered(&with), recovered(&without));
        verify(&g.synth.scene, &with, &masked).unwrap();
        // The plan's silhouette, cast from its steps, is the one the search judged.
        let problem = copycell_planner::Problem::new(&g.synth.scene, &masked).unwrap();
        let mask = problem.mask.as_ref().unwrap();
        let boxes = |plan: &copycell_model::Plan| -> Vec<copycell_geometry::WorldBox> {
            plan.steps
                .iter()
                .map(|s| {
                    let size = g.synth.scene.library.get(s.type_name.as_str()).unwrap().size;
                    copycell_geometry::WorldBox::primitive(&size, s.rotated, s.place.position())
                })
                .collect()
        };
        let judged = mask.judge(&boxes(&with));
        assert_eq!(judged.disagreement, outcome.best.as_ref().unwrap().disagreement, "gen-{k}");
        assert!(judged.disagreement > 0 && judged.disagreement < mask.judge(&[]).disagreement, "gen-{k}: {judged:?}");
    }
    // Without a mask in the scene, the setting changes nothing.
    let g = suite::generated(9);
    let mut scene = g.synth.scene.clone();
    scene.foreground = None;
    let (a, _) = solve(&scene, &masked, &mut || false).unwrap();
    let (b, _) = solve(&scene, &camera_only, &mut || false).unwrap();
    assert_eq!(a.steps, b.steps);
}

#[test]
fn the_fit_offers_no_spot_inside_another_box_and_tries_the_next() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity, true_build_plan};
    // gen-11's hidden pillar (#6) shows only as a sliver behind the structure, the same
    // sliver from anywhere along the camera's ray. The fit's one spot, the first in scan
    // order, lay inside a hidden brick; the QP pushed the pillar back out on the near side,
    // where the silhouette agreed no better, and it stayed 16 cm from the truth. Spots inside
    // another box are not offered any more, and the next ones are tried where the QP cannot
    // reach the first: the true build, fitted, recovers it.
    let g = suite::generated(11);
    let settings = Settings::default();
    let plan = true_build_plan(&g.synth, &settings).unwrap();
    let f = fidelity(&g.synth, &plan, TOLERANCE_M);
    assert_eq!((f.hidden_recovered, f.hidden_total), (1, 1), "{f:?}");
    // And no spot offered for any inferred primitive of the fitted build cuts into a box.
    let problem = copycell_planner::Problem::new(&g.synth.scene, &settings).unwrap();
    let mask = problem.mask.as_ref().unwrap();
    let best = solve(&g.synth.scene, &settings, &mut || false).unwrap().1.best.unwrap();
    let boxes = best.placement.world_boxes(&problem, &best.state);
    for a in best.state.steps.iter().filter(|a| a.target.is_none()) {
        let p = a.prim as usize;
        let spots = mask.best_spots(&boxes, p, true, 3);
        // Picked 3 cm apart, each refined by at most one 1 cm step: at least 1 cm apart.
        let apart =
            spots.iter().enumerate().all(|(i, a)| spots[i + 1..].iter().all(|b| (a - b).norm() >= 0.01 - 1e-12));
        assert!(apart, "{spots:?}");
        for xy in spots {
            let moved =
                copycell_geometry::WorldBox::new(nalgebra::Vector3::new(xy.x, xy.y, boxes[p].center.z), boxes[p].half);
            let cut = (0..boxes.len()).filter(|&k| k != p).find(|&k| moved.intersects(&boxes[k], 1e-6));
            assert_eq!(cut, None, "#{p} at {xy:?}");
        }
    }
}

#[test]
fn with_the_mask_a_primitive_the_estimator_missed_in_plain_view_is_copied() {
    use copycell_planner::fidelity::TOLERANCE_M;
    // gen-14's brick #9 stands in full view, yet the estimator missed it (the synthesiser
    // misses 3 % of what it sees). By the camera alone an inferred primitive there would have
    // been detected, so every plan that puts one there contradicts the image; the mask shows
    // it, and with `mask_overrules_visibility` the plan copies it (seed 1; at seed 0 the
    // search ends on a build without it either way).
    let g = suite::generated(14);
    let truth = &g.synth.truth.prims[9];
    assert!(g.synth.visible[9] > 0.9 && !g.synth.sources.contains(&copycell_planner::synth::Source::Seen(9)));
    let copies = |settings: &Settings| {
        let (plan, outcome) = solve(&g.synth.scene, settings, &mut || false).unwrap();
        verify(&g.synth.scene, &plan, settings).unwrap();
        let near = plan
            .steps
            .iter()
            .any(|s| s.type_name == truth.type_name && (s.place.position() - truth.center).norm() <= TOLERANCE_M);
        (near, outcome.best.unwrap().contradictions)
    };
    let settings = Settings::default().seeded(1);
    assert_eq!(copies(&settings), (true, 0));
    let (near, contradictions) = copies(&settings.with(|p| p.mask_overrules_visibility = false));
    assert!(!near || contradictions > 0, "{near} {contradictions}");
}

/// `g`'s problem, its operator filter and its true build.
fn true_build_of(g: &BenchScene, settings: &Settings) -> (copycell_planner::Problem, Rules, State) {
    let problem = copycell_planner::Problem::new(&g.synth.scene, settings).unwrap();
    let rules = Rules::new(&problem, settings);
    let truth = copycell_planner::synth::truth_build(&g.synth, &problem);
    (problem, rules, truth)
}

/// A build's steps by primitive: builds that differ only in the order of their steps are one.
fn by_prim(state: &State) -> Vec<copycell_planner::strips::Action> {
    let mut steps = state.steps.clone();
    steps.sort_by_key(|a| a.prim);
    steps
}

#[test]
fn a_hidden_primitive_that_carries_nothing_relocates_anywhere_and_back() {
    use copycell_planner::polish::{self, Move, Reach};
    use copycell_planner::positions::{Rigour, place_as};
    use copycell_planner::strips::Support;
    // gen-16's hidden pillar (truth #5) bridges two detected bricks and carries nothing. The
    // local moves cannot take it down to the table (another height), nor back up; with
    // relocation it goes down, and from there, of all its relocations, one restores the build.
    let (g, settings) = (suite::generated(16), Settings::default());
    let (problem, rules, truth) = true_build_of(&g, &settings);
    let pillar = truth.steps.iter().find(|a| a.prim == 5).copied().unwrap();
    assert!(pillar.target.is_none() && matches!(pillar.support, Support::Along { .. }), "{pillar:?}");
    let placed = |state: &State| place_as(&problem, &settings, state, Rigour::Paper).unwrap();
    let down = Move::Relocate { prim: 5, support: Support::Table, rotated: false };
    let to_table = |state: &State, m: Move| {
        polish::apply(&problem, &rules, state, m)
            .is_some_and(|next| next.steps.iter().any(|a| a.prim == 5 && a.support == Support::Table))
    };
    let local = polish::moves(&problem, &truth, &placed(&truth), Reach::Local);
    assert!(!local.iter().any(|&m| matches!(m, Move::Relocate { .. }) || to_table(&truth, m)), "{local:?}");
    assert!(polish::moves(&problem, &truth, &placed(&truth), Reach::RelocateLeaves).contains(&down));
    let on_table = polish::apply(&problem, &rules, &truth, down).unwrap();
    assert_eq!(on_table.steps.iter().find(|a| a.prim == 5).map(|a| a.support), Some(Support::Table));
    // Only inferred primitives that carry nothing relocate: not the detected ones, nor the
    // hidden cube (#2) under a detected brick.
    let moves = polish::moves(&problem, &on_table, &placed(&on_table), Reach::RelocateLeaves);
    let carrier = |p: u8| p == 2 || on_table.target_of(p).is_some();
    assert!(moves.iter().all(|m| !matches!(m, Move::Relocate { prim, .. } if carrier(*prim))));
    assert!(on_table.target_of(2).is_none() && on_table.steps.iter().any(|a| a.support == Support::On(2)));
    let back = moves
        .iter()
        .filter(|m| matches!(m, Move::Relocate { prim: 5, .. }))
        .filter_map(|&m| polish::apply(&problem, &rules, &on_table, m))
        .filter(|next| by_prim(next) == by_prim(&truth))
        .count();
    assert_eq!(back, 1, "one relocation restores the build");
    // The setting takes the polish there: after the same search, it judges more neighbours.
    let (_, far) = solve(&g.synth.scene, &settings, &mut || false).unwrap();
    let (_, local) = solve(&g.synth.scene, &settings.with(|p| p.polish_relocate = false), &mut || false).unwrap();
    assert_eq!(far.stats.rollouts, local.stats.rollouts);
    assert!(far.stats.judged > local.stats.judged, "{:?} vs {:?}", far.stats, local.stats);
}

#[test]
fn a_hidden_column_restacks_in_any_order_of_its_types_at_its_height() {
    use copycell_planner::polish::{self, Move, Reach};
    use copycell_planner::positions::{Rigour, place_as};
    // gen-02 hides a column of two plates, a cube and a brick under a detected brick: any
    // order of them stands as tall. From the truth, the reorders are the orders of its types
    // that one exchange does not give; each keeps the column's top where it is, and from
    // any of them one restores the truth.
    let (g, settings) = (suite::generated(2), Settings::default());
    let (problem, rules, truth) = true_build_of(&g, &settings);
    let columns = polish::columns(&problem, &truth);
    let type_name = |p: u8| problem.types[problem.prims[p as usize].ty].name.as_str();
    let names = |column: &[u8]| column.iter().map(|&p| type_name(p)).collect::<Vec<_>>();
    assert_eq!(columns.len(), 1, "{columns:?}");
    let column = columns[0].clone();
    assert_eq!(names(&column), ["plate-160", "plate-160", "cube-40", "brick-80"]);
    let top = *column.last().unwrap();
    let carried: Vec<_> = truth.steps.iter().filter(|a| a.support.supports().any(|b| b == top)).collect();
    assert!(carried.len() == 1 && carried[0].target.is_some(), "{carried:?}");
    let placed = |state: &State| place_as(&problem, &settings, state, Rigour::Paper).unwrap();
    let reorders = |state: &State| {
        polish::moves(&problem, state, &placed(state), Reach::RelocateLeaves)
            .into_iter()
            .filter(|m| matches!(m, Move::Reorder { .. }))
            .collect::<Vec<_>>()
    };
    // Twelve orders of the four types, less its own and the five one exchange gives.
    let moves = reorders(&truth);
    assert_eq!(moves.len(), 6, "{moves:?}");
    let height = |state: &State| state.steps.iter().map(|a| state.top(&problem, a.prim)).fold(0.0, f64::max);
    let mut applied = 0;
    for m in moves {
        let Some(next) = polish::apply(&problem, &rules, &truth, m) else { continue };
        applied += 1;
        let Move::Reorder { order, len, .. } = m else { unreachable!() };
        let new_top = order[len as usize - 1];
        assert!((next.top(&problem, new_top) - truth.top(&problem, top)).abs() < 1e-12, "{m:?}");
        assert_eq!(height(&next), height(&truth), "{m:?}");
        assert!(next.steps.iter().any(|a| a.target == carried[0].target && a.support.supports().any(|b| b == new_top)));
        let back = reorders(&next)
            .into_iter()
            .filter_map(|m| polish::apply(&problem, &rules, &next, m))
            .filter(|s| by_prim(s) == by_prim(&truth))
            .count();
        let exchanged = polish::moves(&problem, &next, &placed(&next), Reach::Local)
            .into_iter()
            .filter(|m| matches!(m, Move::Exchange { .. }))
            .filter_map(|m| polish::apply(&problem, &rules, &next, m))
            .filter(|s| by_prim(s) == by_prim(&truth))
            .count();
        assert_eq!(back + exchanged, 1, "{m:?}: one move restores the truth");
    }
    assert!(applied >= 3, "only {applied} reorders pass the operator filter");
}

#[test]
fn two_hidden_bricks_merge_into_a_hidden_pillar_as_tall_and_split_back() {
    use copycell_planner::polish::{self, Move, Reach};
    use copycell_planner::positions::{Rigour, place_as};
    use copycell_planner::strips::Support;
    // gen-17 hides two bricks, one on the other, under a detected plate, and a pillar on the
    // table that carries nothing: the pillar stands as tall as the two bricks. Merged, the
    // pillar carries the plate at the same height and the bricks stand where it stood; split,
    // the pillar's place goes back to the two bricks.
    let (g, settings) = (suite::generated(17), Settings::default());
    let (problem, rules, truth) = true_build_of(&g, &settings);
    let type_name = |p: u8| problem.types[problem.prims[p as usize].ty].name.as_str();
    let hidden = |p: u8| truth.target_of(p).is_none();
    let carrying = |state: &State, p: u8| state.steps.iter().any(|a| a.support.supports().any(|b| b == p));
    let placed = |state: &State| place_as(&problem, &settings, state, Rigour::Paper).unwrap();
    let all = |state: &State| polish::moves(&problem, state, &placed(state), Reach::RelocateLeaves);
    let merge = all(&truth)
        .into_iter()
        .find(|m| {
            matches!(*m, Move::Merge { lower, upper, into }
                if type_name(lower) == "brick-80" && type_name(upper) == "brick-80" && type_name(into) == "pillar-60")
        })
        .expect("the two hidden bricks merge into the hidden pillar");
    let Move::Merge { lower, upper, into } = merge else { unreachable!() };
    assert!(hidden(lower) && hidden(upper) && hidden(into) && !carrying(&truth, into));
    assert_eq!(truth.step_of(upper).map(|a| a.support), Some(Support::On(lower)));
    let carried: Vec<_> = truth.steps.iter().filter(|a| a.support.supports().any(|b| b == upper)).copied().collect();
    assert!(carried.len() == 1 && carried[0].target.is_some(), "{carried:?}");
    let merged = polish::apply(&problem, &rules, &truth, merge).expect("the merge passes the operator filter");
    let plate = merged.step_of(carried[0].prim).unwrap();
    assert!(plate.support.supports().any(|b| b == into) && plate.target == carried[0].target, "{plate:?}");
    assert!((merged.top(&problem, into) - truth.top(&problem, upper)).abs() < 1e-12);
    assert_eq!(merged.step_of(lower).map(|a| a.support), truth.step_of(into).map(|a| a.support));
    assert!(!carrying(&merged, upper));
    let back: Vec<Move> = all(&merged)
        .into_iter()
        .filter(|&m| matches!(m, Move::Split { .. }))
        .filter(|&m| polish::apply(&problem, &rules, &merged, m).is_some_and(|s| by_prim(&s) == by_prim(&truth)))
        .collect();
    assert_eq!(back, [Move::Split { prim: into, lower, upper }]);
}

#[test]
fn polishing_earlier_bests_climbs_through_builds_the_best_beats() {
    use copycell_planner::fidelity::{TOLERANCE_M, fidelity};
    use copycell_planner::search::ranks_above;
    // gen-02's best (seed 0) is a local optimum: none of its neighbours beats it, nor do
    // the runner-up's climb. Climbing from the bests before them takes neighbours the best
    // beats, and ends on a better plan, which recovers all five hidden primitives (two
    // without). The earlier climbs stop at their budget of neighbours judged.
    let g = suite::generated(2);
    let on = Settings::default();
    let off = on.with(|p| p.polish_earlier_bests = 0);
    let (without, wo) = solve(&g.synth.scene, &off, &mut || false).unwrap();
    let (with, w) = solve(&g.synth.scene, &on, &mut || false).unwrap();
    assert_eq!(w.stats.rollouts, wo.stats.rollouts, "the search is the same");
    assert_eq!(wo.stats.earlier_judged, 0);
    let cap = on.planner.polish_earlier_judged;
    assert!(w.stats.earlier_judged > 0 && w.stats.earlier_judged < cap + 16, "{:?}", w.stats);
    assert!(w.stats.polish_moves > wo.stats.polish_moves);
    let (wb, wob) = (w.best.unwrap(), wo.best.unwrap());
    assert!(ranks_above(&wb, &wob));
    let recovered = |plan| fidelity(&g.synth, plan, TOLERANCE_M).hidden_recovered;
    assert!(recovered(&with) > recovered(&without), "{} vs {}", recovered(&with), recovered(&without));
    verify(&g.synth.scene, &with, &on).unwrap();
    // With no neighbours to judge for them, or a best inferring fewer primitives than asked,
    // no earlier best is polished: the plan without them. With one batch to judge, the
    // climbs stop after it.
    for fewer in [on.with(|p| p.polish_earlier_judged = 0), on.with(|p| p.polish_earlier_min_inferred = 100)] {
        let (plan, o) = solve(&g.synth.scene, &fewer, &mut || false).unwrap();
        assert_eq!((plan.steps, o.stats.earlier_judged), (without.steps.clone(), 0));
    }
    let (_, one) = solve(&g.synth.scene, &on.with(|p| p.polish_earlier_judged = 16), &mut || false).unwrap();
    assert!((16..32).contains(&one.stats.earlier_judged), "{:?}", one.stats);
}

#[test]
fn a_neighbour_keeps_what_its_parents_fit_placed_where_the_move_leaves_it_and_fits_the_rest() {
    use copycell_planner::fitting::{Fitter, SETTLED_M, Work};
    use copycell_planner::polish::{self, Reach};
    use copycell_planner::positions::Rigour;
    use copycell_planner::search::{Candidate, OffCentre};
    // gen-7's plan has hidden primitives the fit pulled to where the mask shows them. A
    // neighbour of it that leaves such a primitive as it was starts with it pulled there, and
    // its own fit tries only what the move changed: less work than fitting the neighbour from
    // scratch, and what the parent's fit placed stays nearer where it placed it. From a
    // parent the fit never saw, a neighbour is judged as from scratch.
    let g = suite::generated(7);
    let settings = Settings::default();
    let problem = copycell_planner::Problem::new(&g.synth.scene, &settings).unwrap();
    let rules = Rules::new(&problem, &settings);
    let parent = solve(&g.synth.scene, &settings, &mut || false).unwrap().1.best.unwrap();
    assert!(!parent.fitted_to.is_empty(), "the fit placed some of the hidden primitives");
    let inferred = parent.state.steps.iter().filter(|a| a.target.is_none()).count();
    assert_eq!(parent.fit_tried.len(), inferred, "the plan's fit tried every hidden primitive");
    let fitter = Fitter { problem: &problem, settings: &settings };
    let (built, placement, matches) = fitter.positioned(&parent.state, Rigour::Paper, &mut Work::default()).unwrap();
    let off_centre = OffCentre::of(&built, &placement);
    let unfitted = Candidate::judged(&problem, &settings, built, placement, matches, off_centre);
    assert!(unfitted.fitted_to.is_empty() && unfitted.fit_tried.is_empty());
    let (mut neighbours, mut warm_solves, mut cold_solves) = (0, 0, 0);
    let (mut warm_off, mut cold_off) = (0.0, 0.0);
    for mv in polish::moves(&problem, &parent.state, &parent.placement, Reach::RelocateLeaves) {
        let Some(next) = polish::apply(&problem, &rules, &parent.state, mv) else { continue };
        // The pulls a neighbour inherits: of the primitives it leaves as they were, the same
        // step and the same steps resting on them.
        let same =
            |p: u8| next.step_of(p) == parent.state.step_of(p) && next.resting_on(p) == parent.state.resting_on(p);
        let kept: Vec<_> = parent.fitted_to.iter().copied().filter(|f| same(f.0)).collect();
        let (Some(warm), Some(cold)) =
            (fitter.judge_neighbour(&next, 0, Some(&parent)).judged, fitter.judge_neighbour(&next, 0, None).judged)
        else {
            continue;
        };
        assert_eq!(warm.candidate.fitted_to, kept, "{mv:?}");
        assert!(cold.candidate.fitted_to.is_empty() && cold.candidate.fit_tried.is_empty());
        // What is settled stood within a millimetre of where it stood in the parent, and the
        // fit leaves its pull be.
        for &p in &warm.candidate.fit_tried {
            let moved = (warm.candidate.placement.centers[p as usize] - parent.placement.centers[p as usize]).norm();
            assert!(moved <= SETTLED_M, "{mv:?}: #{p} moved {moved} m");
            let pull = kept.iter().find(|k| k.0 == p);
            assert!(pull.is_none_or(|k| warm.fitted.fitted_to.contains(k)), "{mv:?}: #{p}");
        }
        // From the unfitted parent: the same as from scratch.
        let blank = fitter.judge_neighbour(&next, 0, Some(&unfitted)).judged.unwrap();
        assert_eq!(blank.fitted.placement.centers, cold.fitted.placement.centers, "{mv:?}");
        neighbours += 1;
        (warm_solves, cold_solves) = (warm_solves + warm.fitting.solves, cold_solves + cold.fitting.solves);
        for &(p, _) in &kept {
            let off =
                |c: &Candidate| (c.placement.centers[p as usize] - parent.placement.centers[p as usize]).xy().norm();
            (warm_off, cold_off) = (warm_off + off(&warm.fitted), cold_off + off(&cold.fitted));
        }
    }
    assert!(neighbours > 10, "{neighbours} neighbours");
    assert!(3 * warm_solves < 2 * cold_solves, "{warm_solves} solves fitting against {cold_solves}");
    assert!(warm_off < cold_off, "{warm_off} m off against {cold_off}");
}

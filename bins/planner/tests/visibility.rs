//! The visible fractions negative evidence uses (`copycell_geometry::visibility`, sampling a
//! primitive's projected rectangle with `evidence::SAMPLES`² rays) against a brute-force
//! reference: a ray through every pixel of the whole image, each primitive's fraction
//! being the rays that hit it first over the rays that hit it at all. Issue 8 asks that they
//! agree within 5 %.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_geometry::WorldBox;
use copycell_geometry::visibility::{first_hit, pixel_ray, visibility};
use copycell_model::Camera;
use copycell_planner::evidence::SAMPLES;
use copycell_planner::suite::{self, BenchScene};

/// Per box, (rays that hit it first, rays that hit it at all), over a grid of every
/// `stride`-th pixel centre.
fn reference(camera: &Camera, boxes: &[WorldBox], stride: u32) -> Vec<(usize, usize)> {
    let mut counts = vec![(0, 0); boxes.len()];
    for v in (0..camera.height).step_by(stride as usize) {
        for u in (0..camera.width).step_by(stride as usize) {
            let (origin, dir) = pixel_ray(camera, f64::from(u) + 0.5, f64::from(v) + 0.5);
            // One cast per box: which it hits, and the nearest.
            let mut nearest: Option<(usize, f64)> = None;
            for (i, b) in boxes.iter().enumerate() {
                if let Some((_, t)) = first_hit(std::slice::from_ref(b), &origin, &dir) {
                    counts[i].1 += 1;
                    if nearest.is_none_or(|(_, bt)| t < bt) {
                        nearest = Some((i, t));
                    }
                }
            }
            if let Some((first, _)) = nearest {
                counts[first].0 += 1;
            }
        }
    }
    counts
}

fn truth_boxes(scene: &BenchScene) -> Vec<WorldBox> {
    let library = suite::library();
    scene
        .synth
        .truth
        .prims
        .iter()
        .map(|p| WorldBox::primitive(&library.get(p.type_name.as_str()).unwrap().size, p.rotated, p.center))
        .collect()
}

#[test]
fn sampled_visible_fractions_match_a_ray_through_every_pixel_within_5_percent() {
    let mut scenes = suite::paper_structures();
    scenes.extend([0, 4, 12, 17].map(suite::generated));
    let (mut worst, mut compared) = (0.0f64, 0);
    for scene in &scenes {
        let camera = scene.synth.scene.camera.clone().unwrap();
        let boxes = truth_boxes(scene);
        for (i, (seen, covered)) in reference(&camera, &boxes, 1).into_iter().enumerate() {
            // A box that covers too few pixels has no reference fraction to speak of.
            if covered < 400 {
                continue;
            }
            let exact = seen as f64 / covered as f64;
            let sampled = visibility(&camera, &boxes, i, SAMPLES).fraction();
            let error = (sampled - exact).abs();
            assert!(
                error <= 0.05,
                "{}: primitive {i} ({}): sampled {sampled:.3}, reference {exact:.3} over {covered} rays",
                scene.name,
                scene.synth.truth.prims[i].type_name
            );
            worst = worst.max(error);
            compared += 1;
        }
    }
    assert!(compared > 50, "only {compared} primitives compared");
    eprintln!("{compared} primitives compared; the largest difference is {:.1} %", worst * 100.0);
}

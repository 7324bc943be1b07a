//! Negative evidence: what the scene's camera would have seen of a candidate's inferred
//! primitives. A primitive the camera would plainly see, had it stood where the plan puts
//! it, would have been detected; a plan that needs one there contradicts the image. Among
//! plans that match as many detections, the search prefers fewer contradictions, and only a
//! plan without any stops it (see [`crate::search`]).

use copycell_geometry::WorldBox;
use copycell_geometry::visibility::visibility;

use crate::positions::Placement;
use crate::problem::Problem;
use crate::strips::State;

/// Rays per side of the grid sampling a primitive's projected rectangle. Against a ray
/// through every pixel (`tests/visibility.rs`, the suite's A, B, C and four generated
/// scenes), 16 keeps every fraction within 3.8 %; 10 strayed up to 6.0 % and 12 up to 5.1 %,
/// a regular grid aliasing with the boxes' edges.
pub const SAMPLES: usize = 16;

/// How much a candidate contradicts the image (0 without a camera): the inferred primitives
/// the camera would see more than `inferred_max` of, and the matched ones it would see less
/// than `detected_min` of (something the plan puts in front hides what was seen).
pub fn contradictions(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    inferred_max: f64,
    detected_min: f64,
) -> usize {
    let Some(camera) = &problem.camera else { return 0 };
    let boxes: Vec<WorldBox> = (0..problem.n() as u8).map(|p| placement.world_box(problem, state, p)).collect();
    (0..problem.n())
        .filter(|&p| {
            let matched = state.target_of(p as u8).is_some();
            if (matched && detected_min <= 0.0) || (!matched && inferred_max >= 1.0) {
                return false;
            }
            let seen = visibility(camera, &boxes, p, SAMPLES).fraction();
            if matched { seen < detected_min } else { seen > inferred_max }
        })
        .count()
}

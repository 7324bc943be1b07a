//! Negative evidence: what the scene's camera would have seen of a candidate's inferred
//! primitives. A primitive the camera would plainly see, had it stood where the plan puts
//! it, would have been detected; a plan that needs one there contradicts the image. Among
//! plans that match as many detections, the search prefers fewer contradictions, and only a
//! plan without any stops it (see [`crate::search`]).

use std::sync::OnceLock;

use copycell_geometry::WorldBox;
use copycell_geometry::visibility::{visibility, visible_at_least};
use copycell_model::Camera;
use nalgebra::{Vector2, Vector3};

use crate::positions::Placement;
use crate::problem::Problem;
use crate::strips::State;

/// Rays per side of the grid sampling a primitive's projected rectangle. Against a ray
/// through every pixel (`tests/visibility.rs`, the suite's A, B, C and four generated
/// scenes), 16 keeps every fraction within 3.8 %; 10 strayed up to 6.0 % and 12 up to 5.1 %,
/// a regular grid aliasing with the boxes' edges.
pub const SAMPLES: usize = 16;

/// Rays per side when looking for hiding spots: a coarse look, as a spot must be hidden by
/// a wide margin anyway.
const SPOT_SAMPLES: usize = 8;
/// Hiding spots lie on a grid of this pitch (m) around the detections' centroid...
const SPOT_PITCH_M: f64 = 0.01;
/// ...at most this far from it (m).
const SPOT_REACH_M: f64 = 0.3;
/// A hiding spot keeps this much clear of every detected primitive's footprint, and of the
/// other spots (m): room for the fingers, and for what the plan infers under the detections.
const SPOT_CLEARANCE_M: f64 = 0.01;
/// ...and this much of a detected primitive standing higher above it than the hand is tall
/// (m): the arm's wrist, beside and above the hand (on a UR5 about 0.1 m off the tool axis),
/// would reach it.
const WRIST_CLEARANCE_M: f64 = 0.12;

/// A place on the table out of the camera's view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spot {
    pub xy: Vector2<f64>,
    /// Whether a primitive there is hidden unturned, and turned by 90°.
    pub hides: [bool; 2],
}

/// Where the primitives that neither carry nor rest on a detection go: for each type, as
/// many spots on the table as it has primitives beyond its detections, the nearest to the
/// detected structure (its detections' centroid, `anchor`) at which the camera would see at
/// most half of `inferred_max` of one, turned one way or the other, behind the detected
/// primitives and the spots taken before (the widest types first). A type runs out of spots
/// where none is left within reach; the caller puts the rest aside. Deterministic: a fixed
/// grid, ties broken by position. `hand_height` is how far the gripper reaches above a held
/// primitive's top (its fingers and palm).
pub fn hiding_spots(
    camera: &Camera,
    types: &[(Vector3<f64>, usize)],
    detected: &[WorldBox],
    anchor: Vector2<f64>,
    table_z: f64,
    inferred_max: f64,
    hand_height: f64,
) -> Vec<Vec<Spot>> {
    let grid = spot_grid();
    let mut order: Vec<usize> = (0..types.len()).collect();
    let footprint = |size: &Vector3<f64>| size.x * size.y;
    order.sort_by(|&a, &b| footprint(&types[b].0).total_cmp(&footprint(&types[a].0)).then(a.cmp(&b)));
    let mut scene: Vec<WorldBox> = detected.to_vec();
    let mut taken: Vec<WorldBox> = Vec::new();
    let mut spots = vec![Vec::new(); types.len()];
    let limit = inferred_max / 2.0;
    for ty in order {
        let (size, count) = types[ty];
        let mut from = 0;
        while spots[ty].len() < count {
            let mut hides = [false; 2];
            let found = grid[from..].iter().position(|d| {
                let xy = anchor + d;
                let at = Vector3::new(xy.x, xy.y, table_z + size.z / 2.0);
                hides = [false, true].map(|rotated| {
                    let b = WorldBox::primitive(&size, rotated, at);
                    let clear = |o: &WorldBox| {
                        let gap = if o.top() > b.top() + hand_height { WRIST_CLEARANCE_M } else { SPOT_CLEARANCE_M };
                        (0..2).any(|k| b.min(k) >= o.max(k) + gap || o.min(k) >= b.max(k) + gap)
                    };
                    if !detected.iter().chain(&taken).all(clear) {
                        return false;
                    }
                    scene.push(b);
                    let seen = visible_at_least(camera, &scene, scene.len() - 1, SPOT_SAMPLES, limit, true);
                    scene.pop();
                    !seen
                });
                hides.iter().any(|h| *h)
            });
            let Some(k) = found else { break };
            let xy = anchor + grid[from + k];
            let at = Vector3::new(xy.x, xy.y, table_z + size.z / 2.0);
            // Kept clear of as it may stand there, turned either way it hides; hiding what is
            // behind as its narrowest.
            let turned = |rotated: bool| WorldBox::primitive(&size, rotated, at);
            let b = match hides {
                [true, false] => turned(false),
                [false, true] => turned(true),
                _ => {
                    let wide = size.x.max(size.y);
                    WorldBox::primitive(&Vector3::new(wide, wide, size.z), false, at)
                }
            };
            taken.push(b);
            let narrow = size.x.min(size.y);
            scene.push(WorldBox::primitive(&Vector3::new(narrow, narrow, size.z), false, at));
            spots[ty].push(Spot { xy, hides });
            from += k + 1;
        }
    }
    spots
}

/// The offsets from the anchor that [`hiding_spots`] tries, nearest first (ties by x, then y):
/// the points of a grid [`SPOT_PITCH_M`] apart within [`SPOT_REACH_M`], sorted once.
fn spot_grid() -> &'static [Vector2<f64>] {
    static GRID: OnceLock<Vec<Vector2<f64>>> = OnceLock::new();
    GRID.get_or_init(|| {
        let steps = (SPOT_REACH_M / SPOT_PITCH_M) as i32;
        let mut grid: Vec<(f64, Vector2<f64>)> = (-steps..=steps)
            .flat_map(|i| (-steps..=steps).map(move |j| Vector2::new(i as f64, j as f64) * SPOT_PITCH_M))
            .map(|d| (d.norm(), d))
            .filter(|(norm, _)| *norm <= SPOT_REACH_M)
            .collect();
        grid.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.x.total_cmp(&b.1.x)).then(a.1.y.total_cmp(&b.1.y)));
        grid.into_iter().map(|(_, d)| d).collect()
    })
}

/// What the scene's camera says of one candidate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Matched primitives the camera would hardly see: the plan hides what was seen.
    pub hidden_detected: usize,
    /// Inferred primitives the camera would plainly see, which would have been detected.
    pub inferred_in_view: usize,
    /// The summed fraction the camera would see of the inferred primitives no outlier
    /// explains: of two plans that contradict the image as little, the one whose hidden
    /// primitives the camera would see less of explains better why it missed them.
    pub inferred_seen: f64,
}

impl Evidence {
    /// The primitives whose visibility contradicts the image ([`judge`]).
    pub fn contradictions(&self) -> usize {
        self.hidden_detected + self.inferred_in_view
    }
}

/// How much a candidate contradicts the image (nothing without a camera): the inferred
/// primitives the camera would see more than `inferred_max` of, and the matched ones it
/// would see less than `detected_min` of (something the plan puts in front hides what was
/// seen). An inferred primitive whose box holds a tilted estimate of its type (an outlier,
/// not matched) was seen, and contradicts nothing.
pub fn judge(
    problem: &Problem,
    state: &State,
    placement: &Placement,
    inferred_max: f64,
    detected_min: f64,
) -> Evidence {
    let mut evidence = Evidence::default();
    let Some(camera) = &problem.camera else { return evidence };
    let boxes = placement.world_boxes(problem, state);
    for p in 0..problem.n() {
        let matched = state.target_of(p as u8).is_some();
        if matched && detected_min <= 0.0 {
            continue;
        }
        if !matched && (inferred_max >= 1.0 || explained_by_outlier(problem, &boxes[p], p)) {
            continue;
        }
        if matched {
            // Only whether it is seen enough counts: most are decided by a few of the rays.
            evidence.hidden_detected += usize::from(!visible_at_least(camera, &boxes, p, SAMPLES, detected_min, false));
        } else {
            let seen = visibility(camera, &boxes, p, SAMPLES).fraction();
            evidence.inferred_seen += seen;
            evidence.inferred_in_view += usize::from(seen > inferred_max);
        }
    }
    evidence
}

/// The fraction of each primitive the scene's camera would see in the candidate, `None`
/// for all without a camera.
pub fn visible_fractions(problem: &Problem, state: &State, placement: &Placement) -> Vec<Option<f64>> {
    let Some(camera) = &problem.camera else { return vec![None; problem.n()] };
    let boxes = placement.world_boxes(problem, state);
    (0..problem.n()).map(|p| Some(visibility(camera, &boxes, p, SAMPLES).fraction())).collect()
}

/// Whether a tilted estimate of primitive `p`'s type lies inside its box `b`.
fn explained_by_outlier(problem: &Problem, b: &WorldBox, p: usize) -> bool {
    let ty = problem.prims[p].ty;
    problem.outlier_at.iter().any(|(t, at)| *t == ty && (0..3).all(|k| (at[k] - b.center[k]).abs() <= b.half[k]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::look_at;
    use nalgebra::Point3;

    #[test]
    fn spots_are_the_nearest_hidden_behind_what_was_seen_and_clear_of_it() {
        // A wall 20 cm wide and 10 cm tall, seen from +x: a cube behind it (−x) is hidden.
        let camera = look_at(Point3::new(0.9, 0.0, 0.25), Point3::new(0.5, 0.0, 0.05));
        let wall = WorldBox::new(Vector3::new(0.5, 0.0, 0.05), Vector3::new(0.01, 0.1, 0.05));
        let cube = (Vector3::new(0.04, 0.04, 0.04), 2);
        let anchor = Vector2::new(0.5, 0.0);
        let spots = hiding_spots(&camera, &[cube], &[wall], anchor, 0.0, 0.5, 0.15);
        assert_eq!(spots[0].len(), 2);
        for (i, spot) in spots[0].iter().enumerate() {
            let xy = spot.xy;
            assert_eq!(spot.hides, [true, true], "a cube is square");
            assert!(xy.x < 0.5 - 0.01 - 0.02 - 0.02 + 1e-9, "spot {i} {xy:?} behind the wall, clear of it");
            let b = WorldBox::primitive(&cube.0, false, Vector3::new(xy.x, xy.y, 0.02));
            assert!(visibility(&camera, &[wall, b], 1, 16).fraction() <= 0.25, "spot {i} hidden");
            assert!((xy - anchor).norm() < 0.12, "spot {i} {xy:?} near the wall");
        }
        // Spots keep clear of each other, and the same inputs give the same spots.
        assert!((spots[0][0].xy - spots[0][1].xy).norm() >= 0.04 + SPOT_CLEARANCE_M - 1e-9);
        assert_eq!(spots, hiding_spots(&camera, &[cube], &[wall], anchor, 0.0, 0.5, 0.15));
        // A hand shorter than the wall is tall keeps the arm's wrist clear of it too.
        let short = hiding_spots(&camera, &[cube], &[wall], anchor, 0.0, 0.5, 0.03);
        assert!(!short[0].is_empty());
        assert!(short[0].iter().all(|s| s.xy.x <= 0.5 - 0.01 - WRIST_CLEARANCE_M - 0.02 + 1e-9), "{short:?}");
        // Nothing to hide behind, no spot near enough: the caller puts it aside.
        let tiny = WorldBox::new(Vector3::new(0.5, 0.0, 0.005), Vector3::new(0.005, 0.005, 0.005));
        let spots = hiding_spots(&camera, &[cube], &[tiny], anchor, 0.0, 0.5, 0.15);
        assert!(spots[0].iter().all(|s| (s.xy - anchor).norm() > 0.1), "{spots:?}");
    }
}

//! What a calibrated camera sees of a set of boxes: the fraction of each box's projected area
//! that is not hidden behind another, by casting one ray per sampled pixel with parry3d.

use copycell_model::Camera;
use nalgebra::{IsometryMatrix3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::{Ray, RayCast};

use crate::parry_convert;
use crate::world_box::WorldBox;

/// One camera ray in the world frame through pixel `(u, v)` (pixel centres at half integers).
pub fn pixel_ray(camera: &Camera, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
    let k = &camera.k;
    let in_camera = Vector3::new((u - k[(0, 2)]) / k[(0, 0)], (v - k[(1, 2)]) / k[(1, 1)], 1.0);
    let origin = camera.t_world_camera.translation.vector.into();
    let dir = camera.t_world_camera.rotation * in_camera.normalize();
    (origin, dir)
}

/// The pixel a world point projects to, if it lies in front of the camera.
pub fn project(camera: &Camera, p: &Point3<f64>) -> Option<(f64, f64)> {
    project_from(camera, &camera.t_world_camera.inverse(), p)
}

/// [`project`] with the camera's pose already inverted, for projecting many points.
#[inline]
pub fn project_from(camera: &Camera, camera_from_world: &IsometryMatrix3<f64>, p: &Point3<f64>) -> Option<(f64, f64)> {
    let c = camera_from_world * p;
    if c.z <= 1e-6 {
        return None;
    }
    let k = &camera.k;
    Some((k[(0, 0)] * c.x / c.z + k[(0, 2)], k[(1, 1)] * c.y / c.z + k[(1, 2)]))
}

/// The distance along the ray to the first box it hits, and which box.
pub fn first_hit(boxes: &[WorldBox], origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<(usize, f64)> {
    let ray = Ray::new(parry_convert::point(origin), parry_convert::vector(dir));
    let mut best: Option<(usize, f64)> = None;
    for (i, b) in boxes.iter().enumerate() {
        if let Some(t) = aabb(b).cast_local_ray(&ray, f64::MAX, true)
            && best.is_none_or(|(_, bt)| t < bt)
        {
            best = Some((i, t));
        }
    }
    best
}

/// How much of a box the camera sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Visibility {
    /// Sampled pixels whose ray hits the box, whatever is in front of it.
    pub covered: usize,
    /// Of those, the ones whose first hit is the box itself.
    pub seen: usize,
}

impl Visibility {
    /// The visible fraction of the box's projected area (0 when it projects onto no pixel).
    pub fn fraction(&self) -> f64 {
        if self.covered == 0 { 0.0 } else { self.seen as f64 / self.covered as f64 }
    }
}

/// The visibility of `boxes[target]` among all of `boxes`, sampling its projected bounding
/// rectangle (clipped to the image) with at most `samples × samples` rays. Only the boxes
/// whose projection overlaps that rectangle can hide it, so only those are cast against.
pub fn visibility(camera: &Camera, boxes: &[WorldBox], target: usize, samples: usize) -> Visibility {
    cast(camera, boxes, target, samples, &mut |_, _| false)
}

/// Whether the visible fraction of `boxes[target]` that [`visibility`] samples is at least
/// `threshold` (above it, if `strict`): the same answer, from only as many rays as it takes.
/// After each column of rays, the fraction is known to lie between what it would be if every
/// ray left hit the box hidden and if every one hit it in view; once the threshold lies
/// outside those bounds, the rest are not cast. Most boxes are plainly in view or plainly
/// hidden, and are decided by a fraction of their rays.
pub fn visible_at_least(
    camera: &Camera,
    boxes: &[WorldBox],
    target: usize,
    samples: usize,
    threshold: f64,
    strict: bool,
) -> bool {
    let passes = |fraction: f64| if strict { fraction > threshold } else { fraction >= threshold };
    let mut decided = None;
    let result = cast(camera, boxes, target, samples, &mut |v, left| {
        let most = (v.covered + left) as f64;
        if most == 0.0 {
            return false;
        }
        // Rounded division is monotone, so these bound the final fraction as computed too.
        let (low, high) = (v.seen as f64 / most, (v.seen + left) as f64 / most);
        decided = if passes(low) {
            Some(true)
        } else if !passes(high) {
            Some(false)
        } else {
            None
        };
        decided.is_some()
    });
    decided.unwrap_or_else(|| passes(result.fraction()))
}

/// The rays of [`visibility`], column by column (in an order that spreads them over the box
/// early), until `done` says so: it is asked after each column, with the counts so far and
/// how many rays are left.
fn cast(
    camera: &Camera,
    boxes: &[WorldBox],
    target: usize,
    samples: usize,
    done: &mut dyn FnMut(&Visibility, usize) -> bool,
) -> Visibility {
    let camera_from_world = camera.t_world_camera.inverse();
    let Some(rect) = projected_rect_from(camera, &camera_from_world, &boxes[target]) else {
        return Visibility { covered: 0, seen: 0 };
    };
    let (w, h) = (camera.width as f64, camera.height as f64);
    let (u0, v0, u1, v1) = (rect.0.max(0.0), rect.1.max(0.0), rect.2.min(w), rect.3.min(h));
    if u1 <= u0 || v1 <= v0 {
        return Visibility { covered: 0, seen: 0 };
    }
    // The boxes that may stand in front, with their index (a tie in distance goes to the
    // lower index, as in `first_hit`). One partly behind the camera is kept.
    let overlaps = |r: (f64, f64, f64, f64)| r.0 < u1 && r.2 > u0 && r.1 < v1 && r.3 > v0;
    let occluders: Vec<Occluder> = boxes
        .iter()
        .enumerate()
        .filter(|&(k, _)| k != target)
        .filter_map(|(k, b)| {
            let rect = projected_rect_from(camera, &camera_from_world, b);
            rect.is_none_or(overlaps).then(|| Occluder { index: k, shape: aabb(b), rect })
        })
        .collect();
    // Per column of rays, the occluders whose rectangle it crosses: a ray through a pixel
    // outside a box's projected rectangle cannot meet the box.
    let mut in_column: Vec<&Occluder> = Vec::with_capacity(occluders.len());
    let shape = aabb(&boxes[target]);
    let n = samples.max(1);
    // Columns by a stride coprime with their count, so that each next one lies far from the
    // last: every column once.
    let stride = (1..n).rev().find(|s| gcd(*s, n) == 1 && *s <= n / 2 + 1).unwrap_or(1);
    let mut result = Visibility { covered: 0, seen: 0 };
    for k in 0..n {
        let i = (k * stride) % n;
        let u = u0 + (u1 - u0) * (i as f64 + 0.5) / n as f64;
        in_column.clear();
        in_column.extend(occluders.iter().filter(|o| o.may_cover(u, None)));
        for j in 0..n {
            let v = v0 + (v1 - v0) * (j as f64 + 0.5) / n as f64;
            let (origin, dir) = pixel_ray(camera, u, v);
            let ray = Ray::new(parry_convert::point(&origin), parry_convert::vector(&dir));
            let Some(t) = shape.cast_local_ray(&ray, f64::MAX, true) else { continue };
            result.covered += 1;
            let hidden = in_column.iter().filter(|o| o.may_cover(u, Some(v))).any(|o| {
                o.shape.cast_local_ray(&ray, t, true).is_some_and(|tk| tk < t || (tk == t && o.index < target))
            });
            if !hidden {
                result.seen += 1;
            }
        }
        if done(&result, (n - 1 - k) * n) {
            break;
        }
    }
    result
}

/// A pixel this far outside a box's projected rectangle is surely outside its projection
/// (px): far above the rounding of a projection, far below a pixel.
const RECT_MARGIN_PX: f64 = 1e-3;

/// A box that may stand in front of the one whose visibility [`cast`] samples.
struct Occluder {
    /// Its index among the boxes (a tie in distance goes to the lower).
    index: usize,
    shape: Aabb,
    /// Its projected rectangle, `None` when it lies partly behind the camera.
    rect: Option<(f64, f64, f64, f64)>,
}

impl Occluder {
    /// Whether the ray through pixel `(u, v)` may meet it (`v` unknown: any in the column).
    fn may_cover(&self, u: f64, v: Option<f64>) -> bool {
        let m = RECT_MARGIN_PX;
        self.rect.is_none_or(|r| u >= r.0 - m && u <= r.2 + m && v.is_none_or(|v| v >= r.1 - m && v <= r.3 + m))
    }
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The pixel rectangle `(u_min, v_min, u_max, v_max)` bounding a box's projection, unclipped;
/// `None` if a corner lies behind the camera.
pub fn projected_rect(camera: &Camera, b: &WorldBox) -> Option<(f64, f64, f64, f64)> {
    projected_rect_from(camera, &camera.t_world_camera.inverse(), b)
}

/// [`projected_rect`] with the camera's pose already inverted.
pub fn projected_rect_from(
    camera: &Camera,
    camera_from_world: &IsometryMatrix3<f64>,
    b: &WorldBox,
) -> Option<(f64, f64, f64, f64)> {
    Some(bounds(&projected_corners(camera, camera_from_world, b)?))
}

/// The pixels a box's eight corners project to (corner `i` on the high side of x, y and z
/// where bits 1, 2 and 4 of `i` are set), `None` if one lies behind the camera.
pub fn projected_corners(
    camera: &Camera,
    camera_from_world: &IsometryMatrix3<f64>,
    b: &WorldBox,
) -> Option<[(f64, f64); 8]> {
    let mut corners = [(0.0, 0.0); 8];
    for (i, corner) in corners.iter_mut().enumerate() {
        let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
        let p = b.center + Vector3::new(sign(1) * b.half.x, sign(2) * b.half.y, sign(4) * b.half.z);
        *corner = project_from(camera, camera_from_world, &p.into())?;
    }
    Some(corners)
}

/// The rectangle `(u_min, v_min, u_max, v_max)` bounding some pixels.
pub fn bounds(pixels: &[(f64, f64)]) -> (f64, f64, f64, f64) {
    let start = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    pixels.iter().fold(start, |r, &(u, v)| (r.0.min(u), r.1.min(v), r.2.max(u), r.3.max(v)))
}

/// A box as parry3d's axis-aligned bounding box, which it is: the world frame's rays are
/// cast against it directly, with no pose to carry them into a shape's frame.
fn aabb(b: &WorldBox) -> Aabb {
    Aabb::new(parry_convert::vector(&(b.center - b.half)), parry_convert::vector(&(b.center + b.half)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3};

    /// A camera at (0, -1, 0.2) looking along world +y (OpenCV: x right, y down, z forward).
    fn camera() -> Camera {
        let r = Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0));
        Camera {
            t_world_camera: IsometryMatrix3::from_parts(Translation3::new(0.0, -1.0, 0.2), r),
            k: Matrix3::new(600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0),
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn a_box_behind_another_is_hidden_and_a_box_beside_it_is_seen() {
        let cam = camera();
        let size = Vector3::new(0.05, 0.05, 0.05);
        let front = WorldBox::primitive(&size, false, Vector3::new(0.0, 0.0, 0.2));
        let behind = WorldBox::primitive(&size, false, Vector3::new(0.0, 0.2, 0.2));
        let beside = WorldBox::primitive(&size, false, Vector3::new(0.3, 0.0, 0.2));
        let boxes = [front, behind, beside];
        assert!(visibility(&cam, &boxes, 0, 16).fraction() > 0.99);
        assert!(visibility(&cam, &boxes, 1, 16).fraction() < 0.01);
        assert!(visibility(&cam, &boxes, 2, 16).fraction() > 0.99);
        let (u, v) = project(&cam, &Point3::new(0.0, 0.0, 0.2)).unwrap();
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
    }

    /// Numbers uniform in [0, 1) from `seed`, the same on every run.
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The same rays as [`visibility`] casts, each against every box ([`first_hit`]): the
    /// occluders it skips for a ray (outside their projected rectangles) are never the ones
    /// the ray meets first. One box stands partly behind the camera, and is never skipped.
    fn by_first_hit(camera: &Camera, boxes: &[WorldBox], target: usize, n: usize) -> Visibility {
        let Some((u0, v0, u1, v1)) = projected_rect(camera, &boxes[target]) else {
            return Visibility { covered: 0, seen: 0 };
        };
        let (u0, v0) = (u0.max(0.0), v0.max(0.0));
        let (u1, v1) = (u1.min(camera.width as f64), v1.min(camera.height as f64));
        let mut result = Visibility { covered: 0, seen: 0 };
        if u1 <= u0 || v1 <= v0 {
            return result;
        }
        for i in 0..n {
            for j in 0..n {
                let u = u0 + (u1 - u0) * (i as f64 + 0.5) / n as f64;
                let v = v0 + (v1 - v0) * (j as f64 + 0.5) / n as f64;
                let (origin, dir) = pixel_ray(camera, u, v);
                let ray = Ray::new(parry_convert::point(&origin), parry_convert::vector(&dir));
                if aabb(&boxes[target]).cast_local_ray(&ray, f64::MAX, true).is_none() {
                    continue;
                }
                result.covered += 1;
                result.seen += usize::from(first_hit(boxes, &origin, &dir).is_some_and(|(k, _)| k == target));
            }
        }
        result
    }

    #[test]
    fn skipping_occluders_outside_their_rectangles_changes_no_ray() {
        let cam = camera();
        let mut next = uniform(5);
        let behind = WorldBox::new(Vector3::new(0.0, -0.9, 0.14), Vector3::new(0.08, 0.15, 0.045));
        let (mut partly, mut blocked) = (0, 0);
        for _ in 0..100 {
            let mut boxes: Vec<WorldBox> = (0..6)
                .map(|_| {
                    let center = Vector3::new(-0.15 + 0.3 * next(), -0.1 + 0.3 * next(), 0.05 + 0.2 * next());
                    WorldBox::new(center, Vector3::new(0.01 + 0.04 * next(), 0.01 + 0.04 * next(), 0.03 * next()))
                })
                .collect();
            let without = boxes.clone();
            boxes.push(behind);
            for target in 0..without.len() {
                let sampled = visibility(&cam, &boxes, target, 16);
                assert_eq!(sampled, by_first_hit(&cam, &boxes, target, 16), "box {target} of {boxes:?}");
                partly += usize::from(sampled.seen > 0 && sampled.seen < sampled.covered);
                blocked += usize::from(visibility(&cam, &without, target, 16).seen > sampled.seen);
            }
        }
        assert!(projected_rect(&cam, &behind).is_none());
        assert!(partly > 50 && blocked > 20, "only {partly} boxes partly hidden, {blocked} by the one behind");
    }

    /// Deciding a threshold from some of the rays gives the answer all of them give, at the
    /// thresholds the planner uses, at the fractions the rays give exactly, and either side.
    #[test]
    fn a_threshold_decided_early_is_the_one_every_ray_decides() {
        let cam = camera();
        let mut next = uniform(11);
        let (mut between, mut decided) = (0, 0);
        for _ in 0..200 {
            let boxes: Vec<WorldBox> = (0..5)
                .map(|_| {
                    let center = Vector3::new(-0.15 + 0.3 * next(), -0.1 + 0.3 * next(), 0.05 + 0.2 * next());
                    WorldBox::new(
                        center,
                        Vector3::new(0.01 + 0.04 * next(), 0.01 + 0.04 * next(), 0.01 + 0.04 * next()),
                    )
                })
                .collect();
            for target in 0..boxes.len() {
                for samples in [8, 16] {
                    let whole = visibility(&cam, &boxes, target, samples);
                    let exact = whole.fraction();
                    between += usize::from(exact > 0.05 && exact < 0.95);
                    for threshold in [0.0, 0.2, 0.25, 0.5, exact, 1.0] {
                        for strict in [false, true] {
                            let expected = if strict { exact > threshold } else { exact >= threshold };
                            let early = visible_at_least(&cam, &boxes, target, samples, threshold, strict);
                            assert_eq!(
                                early, expected,
                                "box {target} of {boxes:?}, {samples} rays a side, {threshold}"
                            );
                            decided += 1;
                        }
                    }
                }
            }
        }
        assert!(between > 100, "only {between} boxes partly hidden of {decided} decided");
    }
}

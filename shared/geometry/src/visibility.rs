//! What a calibrated camera sees of a set of boxes: the fraction of each box's projected area
//! that is not hidden behind another, by casting one ray per sampled pixel with parry3d.

use copycell_model::Camera;
use nalgebra::{Point3, Vector3};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::Cuboid;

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
    let c = camera.t_world_camera.inverse() * p;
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
        let shape = Cuboid::new(parry_convert::vector(&b.half));
        let pose = parry3d_f64::math::Pose::from_translation(parry_convert::vector(&b.center));
        if let Some(t) = shape.cast_ray(&pose, &ray, f64::MAX, true)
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
/// rectangle (clipped to the image) with at most `samples × samples` rays.
pub fn visibility(camera: &Camera, boxes: &[WorldBox], target: usize, samples: usize) -> Visibility {
    let b = &boxes[target];
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let sign = |bit: usize| if corner & bit == 0 { -1.0 } else { 1.0 };
        let p = b.center + Vector3::new(sign(1) * b.half.x, sign(2) * b.half.y, sign(4) * b.half.z);
        let Some((u, v)) = project(camera, &p.into()) else {
            return Visibility { covered: 0, seen: 0 };
        };
        lo = (lo.0.min(u), lo.1.min(v));
        hi = (hi.0.max(u), hi.1.max(v));
    }
    let (w, h) = (camera.width as f64, camera.height as f64);
    let (u0, v0, u1, v1) = (lo.0.max(0.0), lo.1.max(0.0), hi.0.min(w), hi.1.min(h));
    if u1 <= u0 || v1 <= v0 {
        return Visibility { covered: 0, seen: 0 };
    }
    let n = samples.max(1);
    let mut result = Visibility { covered: 0, seen: 0 };
    let target_box = [*b];
    for i in 0..n {
        for j in 0..n {
            let u = u0 + (u1 - u0) * (i as f64 + 0.5) / n as f64;
            let v = v0 + (v1 - v0) * (j as f64 + 0.5) / n as f64;
            let (origin, dir) = pixel_ray(camera, u, v);
            if first_hit(&target_box, &origin, &dir).is_none() {
                continue;
            }
            result.covered += 1;
            if first_hit(boxes, &origin, &dir).is_some_and(|(k, _)| k == target) {
                result.seen += 1;
            }
        }
    }
    result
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
}

//! Which cells of the target image's foreground mask a set of boxes covers: the silhouette
//! a candidate structure would cast, to compare with the mask the camera gave.
//!
//! One ray per cell, through its centre pixel, from the camera's centre. A planner compares
//! thousands of candidates, so no ray is cast for a box in front of the camera: it projects
//! to the convex hull of its corners, and the cells it covers in a row are one run, between
//! where the row crosses the projections of its edges ([`Silhouette::runs`]). A box partly
//! behind the camera is tested ray by ray, by the slab method (the boxes are axis-aligned),
//! the rays made once per camera, when first needed (most structures never need them).
//! `tests` checks the runs against the rays, and those against parry3d's ray cast.

use std::sync::OnceLock;

use copycell_model::{Camera, Foreground};
use nalgebra::{IsometryMatrix3, Point3, Vector3};

use crate::visibility::{bounds, pixel_ray, projected_corners, projected_rect_from};
use crate::world_box::WorldBox;

/// The rays of one camera's mask grid.
#[derive(Clone, Debug)]
pub struct Silhouette {
    origin: Point3<f64>,
    /// The world in the camera's frame, to project box corners with.
    camera_from_world: IsometryMatrix3<f64>,
    /// An all-background mask of the grid.
    blank: Foreground,
    /// Per cell, row-major: the inverse of the ray's direction, per axis; made when a box
    /// partly behind the camera first needs them ([`Silhouette::hits`]).
    inverse: OnceLock<Vec<Vector3<f64>>>,
    /// The camera the rays leave.
    camera: Camera,
    cell_px: u32,
    cols: u32,
    rows: u32,
}

/// A range of cells `cols.0..cols.1 × rows.0..rows.1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRect {
    pub cols: (u32, u32),
    pub rows: (u32, u32),
}

impl CellRect {
    pub fn is_empty(&self) -> bool {
        self.cols.0 >= self.cols.1 || self.rows.0 >= self.rows.1
    }

    /// The smallest range holding both.
    pub fn union(&self, other: &CellRect) -> CellRect {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        CellRect {
            cols: (self.cols.0.min(other.cols.0), self.cols.1.max(other.cols.1)),
            rows: (self.rows.0.min(other.rows.0), self.rows.1.max(other.rows.1)),
        }
    }

    pub fn contains(&self, col: u32, row: u32) -> bool {
        (self.cols.0..self.cols.1).contains(&col) && (self.rows.0..self.rows.1).contains(&row)
    }

    /// Every cell of the range, row by row.
    pub fn cells(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (self.rows.0..self.rows.1).flat_map(move |r| (self.cols.0..self.cols.1).map(move |c| (c, r)))
    }
}

impl Silhouette {
    /// The rays of `mask`'s grid (cells of `mask.cell_px`) for `camera`.
    pub fn new(camera: &Camera, mask: &Foreground) -> Silhouette {
        // Every ray leaves the camera's centre.
        let origin = Point3::from(camera.t_world_camera.translation.vector);
        let mut blank = mask.clone();
        blank.clear();
        let camera_from_world = camera.t_world_camera.inverse();
        Silhouette {
            origin,
            camera_from_world,
            blank,
            inverse: OnceLock::new(),
            camera: camera.clone(),
            cell_px: mask.cell_px,
            cols: mask.cols,
            rows: mask.rows,
        }
    }

    /// Every cell of the grid.
    pub fn whole(&self) -> CellRect {
        CellRect { cols: (0, self.cols), rows: (0, self.rows) }
    }

    /// The cells whose centre may fall in `b`'s projection (a cell's worth wider each way);
    /// the whole grid when a corner lies behind the camera.
    pub fn rect_of(&self, camera: &Camera, b: &WorldBox) -> CellRect {
        self.rect_around(projected_rect_from(camera, &self.camera_from_world, b))
    }

    /// [`Silhouette::rect_of`] for a box projected to `projected` (`None`: not wholly in front).
    fn rect_around(&self, projected: Option<(f64, f64, f64, f64)>) -> CellRect {
        let Some((u0, v0, u1, v1)) = projected else { return self.whole() };
        let c = f64::from(self.cell_px);
        let clamp = |x: f64, n: u32| x.clamp(0.0, f64::from(n)) as u32;
        CellRect {
            cols: (clamp((u0 / c).floor() - 1.0, self.cols), clamp((u1 / c).ceil() + 1.0, self.cols)),
            rows: (clamp((v0 / c).floor() - 1.0, self.rows), clamp((v1 / c).ceil() + 1.0, self.rows)),
        }
    }

    /// Whether the ray of cell `(col, row)` meets box `b` in front of the camera.
    pub fn hits(&self, col: u32, row: u32, b: &WorldBox) -> bool {
        let inverse = self.inverse.get_or_init(|| {
            let (blank, camera) = (&self.blank, &self.camera);
            let cells = (0..blank.rows).flat_map(|row| (0..blank.cols).map(move |col| blank.cell_center(col, row)));
            cells.map(|(u, v)| pixel_ray(camera, u, v).1.map(|d| 1.0 / d)).collect()
        });
        let inv = &inverse[row as usize * self.cols as usize + col as usize];
        let (mut near, mut far) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let t0 = (b.min(k) - self.origin[k]) * inv[k];
            let t1 = (b.max(k) - self.origin[k]) * inv[k];
            // A ray parallel to a face: 0 · ∞ is NaN, and min/max skip NaN.
            near = near.max(t0.min(t1));
            far = far.min(t0.max(t1));
        }
        near <= far
    }

    /// Box `b` projected into the image, once: its rectangle of cells
    /// ([`Projected::rect`]) and its runs ([`Projected::runs`]) both follow.
    pub fn project<'a>(&'a self, camera: &Camera, b: &WorldBox) -> Projected<'a> {
        Projected { silhouette: self, b: *b, edges: Edges::of(camera, &self.camera_from_world, b) }
    }

    /// The cells whose rays meet `b`, as runs (see [`Projected::runs`]).
    pub fn runs(&self, camera: &Camera, b: &WorldBox, run: impl FnMut(u32, u32, u32)) {
        self.project(camera, b).runs(run);
    }

    /// The mask the boxes would cast: a cell is foreground when its ray meets any of them.
    pub fn render(&self, camera: &Camera, boxes: &[WorldBox]) -> Foreground {
        let mut mask = self.blank.clone();
        for b in boxes {
            self.runs(camera, b, |row, first, last| mask.set_run(row, first, last));
        }
        mask
    }
}

/// A box projected into one camera's mask grid ([`Silhouette::project`]).
pub struct Projected<'a> {
    silhouette: &'a Silhouette,
    b: WorldBox,
    /// Its edges in the image; `None` when a corner lies behind the camera.
    edges: Option<Edges>,
}

impl Projected<'_> {
    /// [`Silhouette::rect_of`] of the box.
    pub fn rect(&self) -> CellRect {
        self.silhouette.rect_around(self.edges.as_ref().map(|e| e.bounds))
    }

    /// The cells whose rays meet the box, as runs `(row, first col, last col)`, row by row.
    /// A box wholly in front of the camera projects to the convex hull of its corners'
    /// projections, and a ray meets the box exactly where its pixel lies in that hull; the
    /// hull's edges are projections of the box's silhouette edges ([`Edges::of`]), so a
    /// row's run spans those of them that cross the row's line of cell centres
    /// ([`Edges::span`]). No ray is cast. A box partly behind the camera is tested
    /// cell by cell (runs of one cell).
    pub fn runs(&self, mut run: impl FnMut(u32, u32, u32)) {
        let s = self.silhouette;
        let Some(edges) = &self.edges else {
            for (col, row) in s.rect_around(None).cells() {
                if s.hits(col, row, &self.b) {
                    run(row, col, col);
                }
            }
            return;
        };
        let rect = self.rect();
        let (start, end) = rect.cols;
        if start >= end {
            return;
        }
        let c = f64::from(s.cell_px);
        for row in rect.rows.0..rect.rows.1 {
            let Some((u0, u1)) = edges.span((f64::from(row) + 0.5) * c) else { continue };
            // The cells whose centres `(col + 0.5)·c` lie in `u0..=u1`, within the rectangle.
            let (lo, hi) = ((u0 / c - 0.5).max(f64::from(start)), (u1 / c - 0.5).min(f64::from(end - 1)));
            if hi < lo {
                continue;
            }
            // Both are at least `start`, so truncation floors them.
            let first = if f64::from(lo as u32) < lo { lo as u32 + 1 } else { lo as u32 };
            let last = hi as u32;
            if first <= last {
                run(row, first, last);
            }
        }
    }
}

/// One of a box's edges in the image, from its end of lower `v` to its end of higher.
#[derive(Clone, Copy, Default)]
struct Edge {
    lo: (f64, f64),
    hi: (f64, f64),
    /// `du/dv` (0 for an edge along a row).
    slope: f64,
}

/// The edges of a box's outline in the image, for finding where a row's line crosses them.
struct Edges {
    /// Its silhouette edges (4 or 6 of the 12; all 12 when the camera's centre lies in the
    /// plane of a face), then unused ones.
    edges: [Edge; 12],
    count: usize,
    /// The corners' bounding rectangle `(u_min, v_min, u_max, v_max)`.
    bounds: (f64, f64, f64, f64),
}

impl Edges {
    /// `b`'s outline in `camera`'s image (`camera_from_world`, its pose inverted), `None` if
    /// a corner lies behind the camera.
    ///
    /// A box is convex, so its projection is bounded by its silhouette edges: those between
    /// a face turned towards the camera's centre and one turned away. Every other edge
    /// projects inside, and a row crosses the outline where it crosses those few edges.
    fn of(camera: &Camera, camera_from_world: &IsometryMatrix3<f64>, b: &WorldBox) -> Option<Edges> {
        let corners = projected_corners(camera, camera_from_world, b)?;
        let eye = camera.t_world_camera.translation.vector;
        // Per axis and side (bit set: the high side), whether that face is turned towards
        // the camera; `edge_on` when the camera lies in a face's plane, where that face is
        // turned neither way.
        let mut facing = [[false; 2]; 3];
        let mut edge_on = false;
        for k in 0..3 {
            facing[k] = [eye[k] < b.min(k), eye[k] > b.max(k)];
            edge_on |= eye[k] == b.min(k) || eye[k] == b.max(k);
        }
        let mut edges = [Edge::default(); 12];
        let mut count = 0;
        for i in 0..8 {
            for axis in 0..3 {
                let bit = 1 << axis;
                if i & bit != 0 {
                    continue;
                }
                // The edge along `axis` meets the faces of the other two axes on `i`'s sides.
                let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
                let side = |a: usize| usize::from(i & (1 << a) != 0);
                if !edge_on && facing[j][side(j)] == facing[k][side(k)] {
                    continue;
                }
                let (p, q) = (corners[i], corners[i | bit]);
                let (lo, hi) = if p.1 <= q.1 { (p, q) } else { (q, p) };
                let slope = if hi.1 > lo.1 { (hi.0 - lo.0) / (hi.1 - lo.1) } else { 0.0 };
                edges[count] = Edge { lo, hi, slope };
                count += 1;
            }
        }
        Some(Edges { edges, count, bounds: bounds(&corners) })
    }

    /// Where the hull meets the line of pixels at `v`: its lowest and highest `u`.
    fn span(&self, v: f64) -> Option<(f64, f64)> {
        let (mut u0, mut u1) = (f64::INFINITY, f64::NEG_INFINITY);
        for &Edge { lo: (lo_u, lo_v), hi: (hi_u, hi_v), slope } in &self.edges[..self.count] {
            if v < lo_v || v > hi_v {
                continue;
            }
            if hi_v > lo_v {
                let u = lo_u + (v - lo_v) * slope;
                (u0, u1) = (u0.min(u), u1.max(u));
            } else {
                (u0, u1) = (u0.min(lo_u.min(hi_u)), u1.max(lo_u.max(hi_u)));
            }
        }
        (u0 <= u1).then_some((u0, u1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::visibility::first_hit;
    use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3};

    fn camera() -> Camera {
        // At (1, 0.1, 0.4) looking at (0.5, 0, 0.05).
        let eye = Vector3::new(1.0, 0.1, 0.4);
        let z = (Vector3::new(0.5, 0.0, 0.05) - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        Camera {
            t_world_camera: IsometryMatrix3::from_parts(
                Translation3::from(eye),
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
            ),
            k: Matrix3::new(600.0, 0.0, 360.0, 0.0, 600.0, 270.0, 0.0, 0.0, 1.0),
            width: 720,
            height: 540,
        }
    }

    #[test]
    fn the_silhouette_is_what_parry_sees() {
        let cam = camera();
        let boxes = [
            WorldBox::new(Vector3::new(0.5, 0.0, 0.015), Vector3::new(0.04, 0.02, 0.015)),
            WorldBox::new(Vector3::new(0.48, 0.05, 0.05), Vector3::new(0.02, 0.02, 0.02)),
            WorldBox::new(Vector3::new(0.55, -0.06, 0.03), Vector3::new(0.08, 0.02, 0.005)),
        ];
        let mask = Foreground::for_camera(&cam, 4).unwrap();
        let s = Silhouette::new(&cam, &mask);
        let rendered = s.render(&cam, &boxes);
        let mut by_parry = 0;
        for row in 0..mask.rows {
            for col in 0..mask.cols {
                let (u, v) = mask.cell_center(col, row);
                let (o, d) = pixel_ray(&cam, u, v);
                let hit = first_hit(&boxes, &o, &d).is_some();
                by_parry += usize::from(hit);
                assert_eq!(rendered.get(col, row), hit, "cell ({col}, {row})");
            }
        }
        assert!(by_parry > 300, "the boxes cover {by_parry} cells");
    }

    /// The runs hold exactly the cells whose rays meet the box, tested one by one, for boxes
    /// of many sizes and places, some partly out of the image.
    #[test]
    fn each_row_of_a_box_silhouette_is_one_run() {
        let cam = camera();
        let mask = Foreground::for_camera(&cam, 4).unwrap();
        let s = Silhouette::new(&cam, &mask);
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut cells = 0;
        for _ in 0..300 {
            let center = Vector3::new(0.2 + 0.6 * next(), -0.4 + 0.8 * next(), 0.2 * next());
            let half = Vector3::new(0.005 + 0.08 * next(), 0.005 + 0.08 * next(), 0.005 + 0.05 * next());
            let b = WorldBox::new(center, half);
            let mut from_runs = vec![false; mask.len()];
            s.runs(&cam, &b, |row, first, last| {
                for col in first..=last {
                    from_runs[(row * mask.cols + col) as usize] = true;
                }
            });
            for row in 0..mask.rows {
                for col in 0..mask.cols {
                    let hit = s.hits(col, row, &b);
                    cells += usize::from(hit);
                    assert_eq!(from_runs[(row * mask.cols + col) as usize], hit, "{b:?} at ({col}, {row})");
                }
            }
        }
        assert!(cells > 10_000, "the boxes cover {cells} cells");
    }

    /// The outline is right where the silhouette edges are few or ambiguous: a box seen from
    /// straight above (four of them), and boxes with the camera's centre in the plane of a
    /// face (which fall back to all twelve edges).
    #[test]
    fn the_outline_holds_from_above_and_with_a_face_seen_edge_on() {
        let front = camera();
        let eye = front.t_world_camera.translation.vector;
        // Straight down from (0.5, 0, 0.6), image x along world x.
        let down = Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0));
        let above = Camera {
            t_world_camera: IsometryMatrix3::from_parts(Translation3::new(0.5, 0.0, 0.6), down),
            ..front.clone()
        };
        let under = WorldBox::new(Vector3::new(0.5213, 0.0137, 0.05), Vector3::new(0.0811, 0.0397, 0.05));
        let level = WorldBox::new(Vector3::new(0.6, 0.05, eye.z - 0.0625), Vector3::new(0.05, 0.05, 0.0625));
        let beside = WorldBox::new(Vector3::new(eye.x - 0.125, 0.1, 0.05), Vector3::new(0.125, 0.05, 0.05));
        assert_eq!(level.max(2), eye.z);
        assert_eq!(beside.max(0), eye.x);
        for (cam, b) in [(&above, under), (&front, level), (&front, beside)] {
            let mask = Foreground::for_camera(cam, 4).unwrap();
            let s = Silhouette::new(cam, &mask);
            let mut from_runs = vec![false; mask.len()];
            s.runs(cam, &b, |row, first, last| {
                for col in first..=last {
                    from_runs[(row * mask.cols + col) as usize] = true;
                }
            });
            let mut cells = 0;
            for (col, row) in s.whole().cells() {
                let hit = s.hits(col, row, &b);
                cells += usize::from(hit);
                assert_eq!(from_runs[(row * mask.cols + col) as usize], hit, "{b:?} at ({col}, {row})");
            }
            assert!(cells > 50, "{b:?} covers {cells} cells");
        }
    }
}

//! Fitting inferred primitives to the image's foreground mask.
//!
//! The detections say nothing of a primitive the estimator missed, but a mostly hidden
//! primitive still shows a sliver, and the mask has it: cells of the structure that no
//! detected primitive covers. Where the plan's silhouette and the mask disagree, an inferred
//! primitive is in the wrong place: moved so that what the camera would see of it covers
//! such cells (and no table), it stands where the original does. This module scores a
//! candidate's silhouette against the mask and finds, for one inferred primitive, the few
//! spots that agree best; the search ([`crate::search`]) pulls the primitive to each in turn
//! with the position QP and keeps the first result that agrees better and is still a valid
//! plan.

use copycell_geometry::WorldBox;
use copycell_geometry::silhouette::{CellRect, Projected, Silhouette};
use copycell_geometry::visibility::pixel_ray;
use copycell_model::{Camera, Foreground};
use nalgebra::{Vector2, Vector3};

use crate::evidence::Spot;
use crate::positions::PENETRATION_TOLERANCE;

/// How far around its place an inferred primitive is tried (m): supports shift by a few
/// centimetres under what they carry. One on the table that carries nothing may be anywhere
/// its silhouette would cover cells no other box explains.
const LOCAL_REACH_M: f64 = 0.05;
/// Spots are tried on a grid this coarse (m), then this fine around the best (m).
const COARSE_STEP_M: f64 = 0.01;
const FINE_STEP_M: f64 = 0.0025;
/// A primitive that carries nothing stays within this of the structure's anchor, per axis
/// (m): a cell high on the structure, traced back to the table, lands far behind it, where
/// a primitive would be a long way from what it belongs to.
const FREE_REACH_M: f64 = 0.2;
/// At most this many coarse steps each way.
const MAX_COARSE_STEPS: i32 = 60;

/// The mask, with the rays to compare candidate silhouettes against it.
#[derive(Clone, Debug)]
pub struct MaskEvidence {
    camera: Camera,
    mask: Foreground,
    silhouette: Silhouette,
    /// Where the detected structure stands (its detections' centroid): a primitive that
    /// carries nothing is looked for within [`FREE_REACH_M`] of it.
    anchor: Vector2<f64>,
}

impl PartialEq for MaskEvidence {
    /// The rays follow from the camera and the mask.
    fn eq(&self, other: &Self) -> bool {
        self.camera == other.camera && self.mask == other.mask && self.anchor == other.anchor
    }
}

/// How a candidate's silhouette compares with the mask.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Judgement {
    /// Cells where they disagree.
    pub disagreement: usize,
    /// Solid patches of such cells, at least [`PATCH_MIN`] cells of core each: a part of
    /// the structure the plan leaves unexplained, or a part of the plan the camera would have
    /// seen standing on the table. Each contradicts the image.
    pub patches: usize,
}

/// The core cells a patch of disagreement needs to contradict the image.
pub const PATCH_MIN: usize = 4;

impl MaskEvidence {
    /// The mask of `camera`'s image of a structure around `anchor`.
    pub fn new(camera: &Camera, mask: &Foreground, anchor: Vector2<f64>) -> MaskEvidence {
        MaskEvidence { camera: camera.clone(), mask: mask.clone(), silhouette: Silhouette::new(camera, mask), anchor }
    }

    /// Where the boxes' silhouette and the mask disagree: how many cells, and how many solid
    /// patches of them (see [`Judgement::patches`]).
    pub fn judge(&self, boxes: &[WorldBox]) -> Judgement {
        let cast = self.silhouette.render(&self.camera, boxes);
        let Some(off) = cast.differing(&self.mask) else { return Judgement::default() };
        // Of the cells that disagree, the core: those whose four neighbours disagree too. A
        // pose error leaves thin slivers along a box's edges, with no core.
        let at = |c: i64, r: i64| c >= 0 && r >= 0 && off.get(c as u32, r as u32);
        let core = |c: i64, r: i64| at(c, r) && at(c - 1, r) && at(c + 1, r) && at(c, r - 1) && at(c, r + 1);
        let patches = groups(&off, core).iter().filter(|g| g.len() >= PATCH_MIN).count();
        Judgement { disagreement: off.count(), patches }
    }

    /// Where box `p` of `boxes`, moved horizontally, agrees with the mask better than where
    /// it stands: up to `count` spots, best first, picked on the coarse grid at least
    /// [`SPOT_SEPARATION_M`] apart and then refined (so at least a centimetre apart). They are
    /// tried within [`LOCAL_REACH_M`] of where it stands, and, when `free` (nothing rests on
    /// it and it rests on the table), anywhere its silhouette would cover cells nothing else
    /// explains.
    ///
    /// A spot where the box would cut into another box is none: the position QP would push
    /// it out to whichever side is nearest, not where the mask shows it. Often several spots
    /// agree as well (a sliver of a pillar behind an edge shows the same from anywhere along
    /// the ray), and the QP reaches some and not others; of equally good spots the nearer to
    /// where the box stands comes first.
    pub fn best_spots(&self, boxes: &[WorldBox], p: usize, free: bool, count: usize) -> Vec<Vector2<f64>> {
        let others: Vec<WorldBox> = boxes.iter().enumerate().filter(|&(k, _)| k != p).map(|(_, b)| *b).collect();
        let clear = |b: &WorldBox| others.iter().all(|o| !b.intersects(o, PENETRATION_TOLERANCE));
        let here = boxes[p];
        // Only a free box looks beyond its neighbourhood, and needs the whole mask; any
        // other is scored over the cells its moves can reach.
        let cover = if free {
            Coverage::new(self, &others)
        } else {
            let reach = LOCAL_REACH_M + 2.0 * COARSE_STEP_M + MOVE_MARGIN_M;
            let around = WorldBox::new(here.center, here.half + Vector3::new(reach, reach, 0.0));
            Coverage::over(self, &others, self.silhouette.rect_of(&self.camera, &around))
        };
        let start = cover.cost_of(self, &here);
        let reach = Vector2::repeat(LOCAL_REACH_M);
        let mut grid = Vec::new();
        cover.grid(self, &here, (here.center.xy() - reach, here.center.xy() + reach), &clear, start, &mut grid);
        if let Some(region) = cover.reaching(self, &here).filter(|_| free) {
            cover.grid(self, &here, region, &clear, start, &mut grid);
        }
        let from_here = |xy: &Vector2<f64>| (xy - here.center.xy()).norm();
        grid.sort_by(|a, b| a.0.cmp(&b.0).then(from_here(&a.1).total_cmp(&from_here(&b.1))));
        let mut picked: Vec<(isize, Vector2<f64>)> = Vec::new();
        for g in grid {
            if picked.len() == count {
                break;
            }
            if picked.iter().all(|q| (q.1 - g.1).norm() >= SPOT_SEPARATION_M) {
                picked.push(g);
            }
        }
        let mut refined: Vec<(isize, Vector2<f64>)> =
            picked.into_iter().map(|spot| cover.refine(self, &here, spot, &clear)).collect();
        refined.sort_by_key(|spot| spot.0);
        refined.into_iter().map(|spot| spot.1).collect()
    }

    /// Where the primitives that neither carry nor rest on a detection show in the mask: for
    /// each type (`size`, how many spare), the table spots, each with the yaw it fits at,
    /// where one of them would explain at least [`MIN_SPOT_GAIN`] cells of the structure that
    /// the detected boxes (and the spots taken before) leave unexplained, best first.
    pub fn spots(&self, types: &[(Vector3<f64>, usize)], detected: &[WorldBox], table_z: f64) -> Vec<Vec<Spot>> {
        let mut boxes = detected.to_vec();
        let mut out = vec![Vec::new(); types.len()];
        let mut order: Vec<usize> = (0..types.len()).collect();
        order.sort_by(|&a, &b| (types[b].0.x * types[b].0.y).total_cmp(&(types[a].0.x * types[a].0.y)).then(a.cmp(&b)));
        for ty in order {
            let (size, count) = types[ty];
            while out[ty].len() < count {
                let cover = Coverage::new(self, &boxes);
                let mut found: Option<(isize, Vector2<f64>, bool)> = None;
                // A square footprint turned is the same box.
                for rotated in [false, true].into_iter().filter(|&r| !r || size.x != size.y) {
                    let b = WorldBox::primitive(&size, rotated, Vector3::new(0.0, 0.0, table_z + size.z / 2.0));
                    let Some(region) = cover.reaching(self, &b) else { continue };
                    let mut best = (-(MIN_SPOT_GAIN as isize) + 1, Vector2::zeros());
                    let before = best;
                    cover.search(self, &mut best, &b, region);
                    if best != before && found.is_none_or(|f| best.0 < f.0) {
                        found = Some((best.0, best.1, rotated));
                    }
                }
                let Some((_, xy, rotated)) = found else { break };
                boxes.push(WorldBox::primitive(&size, rotated, Vector3::new(xy.x, xy.y, table_z + size.z / 2.0)));
                let mut hides = [false; 2];
                hides[usize::from(rotated)] = true;
                out[ty].push(Spot { xy, hides });
            }
        }
        out
    }
}

/// A place for a box, and what it costs there ([`Coverage::cost`]).
type Scored = (isize, Vector2<f64>);

/// Spots that explain fewer cells of the structure than this are noise (a detection's box a
/// little off its silhouette), not a hidden primitive; and the unexplained cells of the
/// structure are looked for in groups at least this large.
pub const MIN_SPOT_GAIN: usize = 6;

/// The spots [`MaskEvidence::best_spots`] offers for one box are picked at least this far
/// apart on the coarse grid (m): three coarse steps, so that refined (each moves at most one
/// coarse step) no two are the same spot.
pub const SPOT_SEPARATION_M: f64 = 0.03;

/// The groups of 8-connected cells `(col, row)` for which `member` holds, each grown by
/// flood fill from a cell of `seeds` (a member outside `seeds` is reached only through them).
fn groups(seeds: &Foreground, member: impl Fn(i64, i64) -> bool) -> Vec<Vec<(u32, u32)>> {
    let cols = i64::from(seeds.cols);
    // One bit per cell.
    let mut seen = vec![0u64; seeds.len().div_ceil(64)];
    let mut visit = |c: i64, r: i64| {
        let i = (r * cols + c) as usize;
        let fresh = seen[i / 64] & 1 << (i % 64) == 0;
        seen[i / 64] |= 1 << (i % 64);
        fresh
    };
    let mut out = Vec::new();
    for (c, r) in seeds.cells() {
        let (c, r) = (i64::from(c), i64::from(r));
        if !member(c, r) || !visit(c, r) {
            continue;
        }
        let mut group = vec![(c as u32, r as u32)];
        let mut k = 0;
        while k < group.len() {
            let (c, r) = (i64::from(group[k].0), i64::from(group[k].1));
            k += 1;
            for (dc, dr) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nc, nr) = (c + dc, r + dr);
                if member(nc, nr) && visit(nc, nr) {
                    group.push((nc as u32, nr as u32));
                }
            }
        }
        out.push(group);
    }
    out
}

/// `b` moved horizontally to `xy`, its height kept.
fn moved_to(b: &WorldBox, xy: Vector2<f64>) -> WorldBox {
    WorldBox::new(Vector3::new(xy.x, xy.y, b.center.z), b.half)
}

/// What one more box covering cell `(col, row)` changes of the disagreement, the cells
/// `covered` being explained already: −1 on the structure, +1 on the table, 0 if covered.
fn weight(e: &MaskEvidence, covered: &Foreground, col: u32, row: u32) -> isize {
    match (covered.get(col, row), e.mask.get(col, row)) {
        (true, _) => 0,
        (false, true) => -1,
        (false, false) => 1,
    }
}

/// A little more than a grid point's rounding past its region's edge (m), so that the cells
/// [`Coverage::over`] holds reach every box the local search scores.
const MOVE_MARGIN_M: f64 = 0.002;

/// What a set of boxes covers of the mask: the ground to score one more box on.
#[derive(Clone, Debug)]
struct Coverage {
    /// The cells the boxes cover.
    covered: Foreground,
    /// The cells the tables below hold (all of them, unless [`Coverage::over`] was asked
    /// for fewer).
    held: CellRect,
    /// Per row, the cost ([`Coverage::cost`]) of the cells before each column: row
    /// `held.rows.0 + r`'s cells `held.cols.0..held.cols.0 + c` cost
    /// `before[r * (width + 1) + c]`, so that a run costs two lookups.
    before: Vec<isize>,
    /// How many columns the tables hold.
    width: usize,
    /// How many cells of the structure they leave uncovered in cells
    /// `held.cols.0..held.cols.0 + c` of rows `held.rows.0..held.rows.0 + r`, at
    /// `open[r * (width + 1) + c]`: the most a box over a range of cells can gain
    /// ([`Coverage::best_possible`]).
    open: Vec<isize>,
    /// The cells of the structure they leave unexplained, in groups of at least
    /// [`MIN_SPOT_GAIN`] touching cells (a thinner sliver beside a detected box is its pose's
    /// error).
    unexplained: Vec<(u32, u32)>,
}

impl Coverage {
    /// What `others` cover, over the whole mask, with the unexplained cells
    /// ([`Coverage::reaching`]).
    fn new(e: &MaskEvidence, others: &[WorldBox]) -> Coverage {
        let mut cover = Coverage::over(e, others, e.silhouette.whole());
        cover.unexplained = match e.mask.without(&cover.covered) {
            None => Vec::new(),
            Some(open) => groups(&open, |c, r| c >= 0 && r >= 0 && open.get(c as u32, r as u32))
                .into_iter()
                .filter(|g| g.len() >= MIN_SPOT_GAIN)
                .flatten()
                .collect(),
        };
        cover
    }

    /// What `others` cover, its tables over the cells of `held` only, and no unexplained
    /// cells: a box is scored as over the whole mask, quickly within those cells.
    fn over(e: &MaskEvidence, others: &[WorldBox], held: CellRect) -> Coverage {
        let covered = e.silhouette.render(&e.camera, others);
        let held = if held.is_empty() { CellRect { cols: (0, 0), rows: (0, 0) } } else { held };
        let width = (held.cols.1 - held.cols.0) as usize;
        let height = (held.rows.1 - held.rows.0) as usize;
        let mut before = vec![0; (width + 1) * height];
        let mut open = vec![0; (width + 1) * (height + 1)];
        // [`weight`] of each cell, read straight off both masks' words: the tables are most
        // of what a coverage over the whole mask costs.
        let (covered_bits, mask_bits) = (covered.words(), e.mask.words());
        let bit = |words: &[u64], i: usize| (words[i / 64] >> (i % 64) & 1) as isize;
        for (r, row) in (held.rows.0..held.rows.1).enumerate() {
            let first = row as usize * e.mask.cols as usize + held.cols.0 as usize;
            let (mut sum, mut in_row) = (0, 0);
            for c in 0..width {
                let i = first + c;
                let (uncovered, structure) = (1 - bit(covered_bits, i), bit(mask_bits, i));
                sum += uncovered * (1 - 2 * structure);
                in_row += uncovered * structure;
                before[r * (width + 1) + c + 1] = sum;
                let at = (r + 1) * (width + 1) + c + 1;
                open[at] = open[at - width - 1] + in_row;
            }
        }
        Coverage { covered, held, before, width, open, unexplained: Vec::new() }
    }

    /// Whether the tables hold the cells `cols.0..cols.1` of rows `rows.0..rows.1`.
    fn holds(&self, cols: (u32, u32), rows: (u32, u32)) -> bool {
        let h = &self.held;
        h.rows.0 <= rows.0 && rows.1 <= h.rows.1 && h.cols.0 <= cols.0 && cols.1 <= h.cols.1
    }

    /// The least [`Coverage::cost`] a box could have, `seen` its projection: every uncovered
    /// cell of the structure in the cells its projection may cover, none of the table.
    fn best_possible(&self, seen: &Projected) -> isize {
        let r = seen.rect();
        if r.is_empty() {
            return 0;
        }
        if !self.holds(r.cols, r.rows) {
            return isize::MIN;
        }
        let h = &self.held;
        let at = |c: u32, row: u32| self.open[(row - h.rows.0) as usize * (self.width + 1) + (c - h.cols.0) as usize];
        -(at(r.cols.1, r.rows.1) - at(r.cols.0, r.rows.1) - at(r.cols.1, r.rows.0) + at(r.cols.0, r.rows.0))
    }

    /// How much box `b` changes the disagreement: each cell it covers that the others do
    /// not counts +1 on the table, −1 on the structure.
    fn cost_of(&self, e: &MaskEvidence, b: &WorldBox) -> isize {
        self.cost(e, &e.silhouette.project(&e.camera, b))
    }

    /// [`Coverage::cost_of`] a box, `seen` its projection.
    fn cost(&self, e: &MaskEvidence, seen: &Projected) -> isize {
        let mut c = 0;
        seen.runs(|row, first, last| {
            if self.holds((first, last + 1), (row, row + 1)) {
                let h = &self.held;
                let at = (row - h.rows.0) as usize * (self.width + 1);
                let (first, last) = ((first - h.cols.0) as usize, (last - h.cols.0) as usize);
                c += self.before[at + last + 1] - self.before[at + first];
            } else {
                // A run the tables do not hold, cell by cell.
                c += (first..=last).map(|col| weight(e, &self.covered, col, row)).sum::<isize>();
            }
        });
        c
    }

    /// Keeps in `best` the cheapest of `b` moved (its height kept) anywhere in `region`
    /// (lowest and highest x, y): the first cheapest on a grid [`COARSE_STEP_M`] apart (in
    /// order of x, then y), then the cheapest finer around it.
    fn search(
        &self,
        e: &MaskEvidence,
        best: &mut (isize, Vector2<f64>),
        b: &WorldBox,
        region: (Vector2<f64>, Vector2<f64>),
    ) {
        let mut grid = Vec::new();
        self.grid(e, b, region, &|_| true, best.0, &mut grid);
        if let Some(&coarse) = grid.iter().min_by_key(|g| g.0) {
            *best = self.refine(e, b, coarse, &|_| true);
        }
    }

    /// The cost of `b` moved (its height kept) to each point of a grid [`COARSE_STEP_M`]
    /// apart over `region` (lowest and highest x, y) where `allowed` holds and the cost is
    /// below `below`, appended to `out` in order of x, then y. A point whose
    /// [`Coverage::best_possible`] is not below is not scored.
    fn grid(
        &self,
        e: &MaskEvidence,
        b: &WorldBox,
        region: (Vector2<f64>, Vector2<f64>),
        allowed: &dyn Fn(&WorldBox) -> bool,
        below: isize,
        out: &mut Vec<(isize, Vector2<f64>)>,
    ) {
        let (lo, hi) = region;
        let n = ((hi - lo) / COARSE_STEP_M).map(|v| (v.ceil().max(0.0) as i32).min(MAX_COARSE_STEPS));
        for i in 0..=n.x {
            for j in 0..=n.y {
                let xy = lo + Vector2::new(i as f64, j as f64) * COARSE_STEP_M;
                let moved = moved_to(b, xy);
                if !allowed(&moved) {
                    continue;
                }
                let seen = e.silhouette.project(&e.camera, &moved);
                if self.best_possible(&seen) < below {
                    let cost = self.cost(e, &seen);
                    if cost < below {
                        out.push((cost, xy));
                    }
                }
            }
        }
    }

    /// `spot` (a cost and where `b` has it), or better: from it, `b` moves a step of
    /// [`FINE_STEP_M`] at a time to the cheapest of the eight points around it (where
    /// `allowed` holds) while that lowers the cost, within one coarse step of `spot` each way.
    fn refine(&self, e: &MaskEvidence, b: &WorldBox, spot: Scored, allowed: &dyn Fn(&WorldBox) -> bool) -> Scored {
        let k = (COARSE_STEP_M / FINE_STEP_M).round() as i32;
        let side = (2 * k + 1) as usize;
        // The points scored already, by their steps from `spot`.
        let mut tried = vec![false; side * side];
        tried[k as usize * side + k as usize] = true;
        let (mut best, mut at): (_, (i32, i32)) = (spot, (0, 0));
        loop {
            // The cheapest point around so far, and its steps from `spot`.
            let mut next: Option<(Scored, (i32, i32))> = None;
            for (di, dj) in [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)] {
                let (i, j) = (at.0 + di, at.1 + dj);
                if i.abs() > k
                    || j.abs() > k
                    || std::mem::replace(&mut tried[(i + k) as usize * side + (j + k) as usize], true)
                {
                    continue;
                }
                let xy = spot.1 + Vector2::new(i as f64, j as f64) * FINE_STEP_M;
                let moved = moved_to(b, xy);
                if !allowed(&moved) {
                    continue;
                }
                let below = next.map_or(best.0, |n| n.0.0);
                let seen = e.silhouette.project(&e.camera, &moved);
                if self.best_possible(&seen) < below {
                    let c = self.cost(e, &seen);
                    if c < below {
                        next = Some(((c, xy), (i, j)));
                    }
                }
            }
            let Some((better, step)) = next else { return best };
            (best, at) = (better, step);
        }
    }

    /// The table region from which `b` (at its height) could cover an unexplained cell of
    /// the structure: those cells' rays where they cross its top and bottom planes, widened
    /// by its half extents. `None` when nothing is unexplained.
    fn reaching(&self, e: &MaskEvidence, b: &WorldBox) -> Option<(Vector2<f64>, Vector2<f64>)> {
        let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
        for &(col, row) in &self.unexplained {
            let (u, v) = e.mask.cell_center(col, row);
            let (o, d) = pixel_ray(&e.camera, u, v);
            for z in [b.min(2), b.max(2)] {
                let t = (z - o.z) / d.z;
                if t.is_finite() && t > 0.0 {
                    let hit = (o + d * t).xy().coords;
                    lo = lo.inf(&hit);
                    hi = hi.sup(&hit);
                }
            }
        }
        let reach = Vector2::repeat(FREE_REACH_M);
        let (lo, hi) = ((lo - b.half.xy()).sup(&(e.anchor - reach)), (hi + b.half.xy()).inf(&(e.anchor + reach)));
        (lo.x <= hi.x && lo.y <= hi.y).then_some((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::look_at;
    use nalgebra::Point3;

    /// A wall 12 cm wide seen from +x, a brick behind it whose end shows beside it, and the
    /// mask of the two.
    fn wall_and_brick() -> (WorldBox, WorldBox, MaskEvidence) {
        let camera = look_at(Point3::new(1.1, 0.0, 0.3), Point3::new(0.5, 0.0, 0.03));
        let wall = WorldBox::new(Vector3::new(0.55, 0.0, 0.05), Vector3::new(0.01, 0.06, 0.05));
        let brick = WorldBox::new(Vector3::new(0.45, 0.07, 0.015), Vector3::new(0.02, 0.04, 0.015));
        let blank = Foreground::for_camera(&camera, 4).unwrap();
        let mask = Silhouette::new(&camera, &blank).render(&camera, &[wall, brick]);
        (wall, brick, MaskEvidence::new(&camera, &mask, Vector2::new(0.5, 0.0)))
    }

    /// Tables over some cells score a box as the tables over all of them do, within those
    /// cells and beyond, and bound it alike where they can.
    #[test]
    fn a_coverage_over_some_cells_scores_as_one_over_all() {
        let (wall, brick, evidence) = wall_and_brick();
        let whole = Coverage::new(&evidence, &[wall]);
        let around = WorldBox::new(brick.center, brick.half + Vector3::new(0.03, 0.03, 0.0));
        let held = evidence.silhouette.rect_of(&evidence.camera, &around);
        assert!(held.rows.1 - held.rows.0 < evidence.mask.rows / 2, "{held:?}");
        assert!(held.cols.1 - held.cols.0 < evidence.mask.cols / 2, "{held:?}");
        let part = Coverage::over(&evidence, &[wall], held);
        let (mut inside, mut beyond) = (0, 0);
        for i in -8..=8 {
            for j in -8..=8 {
                let moved = moved_to(&brick, brick.center.xy() + Vector2::new(i as f64, j as f64) * 0.01);
                assert_eq!(part.cost_of(&evidence, &moved), whole.cost_of(&evidence, &moved), "{moved:?}");
                let seen = evidence.silhouette.project(&evidence.camera, &moved);
                let bound = part.best_possible(&seen);
                if bound == isize::MIN {
                    beyond += 1;
                } else {
                    assert_eq!(bound, whole.best_possible(&seen), "{moved:?}");
                    inside += 1;
                }
            }
        }
        assert!(inside > 20 && beyond > 20, "{inside} within the cells, {beyond} beyond");
    }

    /// A primitive the plan leaves out shows as a solid patch of disagreement; one a few
    /// millimetres off leaves only a sliver, which is no patch.
    #[test]
    fn a_missing_primitive_is_a_patch_and_a_pose_error_is_not() {
        let (wall, brick, evidence) = wall_and_brick();
        assert_eq!(evidence.judge(&[wall, brick]), Judgement { disagreement: 0, patches: 0 });
        let missing = evidence.judge(&[wall]);
        assert_eq!(missing.patches, 1, "{missing:?}");
        let off = WorldBox::new(wall.center + Vector3::new(0.0, 0.003, 0.0), wall.half);
        let nudged = evidence.judge(&[off, brick]);
        assert!(nudged.disagreement > 0 && nudged.patches == 0, "{nudged:?}");
        // A box where the camera saw table is a patch too.
        let phantom = WorldBox::new(Vector3::new(0.6, -0.15, 0.02), Vector3::repeat(0.02));
        assert_eq!(evidence.judge(&[wall, brick, phantom]).patches, 1);
    }

    /// A wall hides most of a brick behind it; the mask shows the brick's end beside the
    /// wall. From wherever it starts, the fit puts the brick where its end shows.
    #[test]
    fn a_hidden_brick_goes_where_its_visible_end_is() {
        let (wall, truth, evidence) = wall_and_brick();
        assert_eq!(evidence.judge(&[wall, truth]).disagreement, 0);
        for start in [Vector3::new(0.45, 0.0, 0.015), Vector3::new(0.30, -0.2, 0.015)] {
            let guess = WorldBox::new(start, truth.half);
            assert!(evidence.judge(&[wall, guess]).disagreement > 0);
            let fit = evidence.best_spots(&[wall, guess], 1, true, 1)[0];
            let placed = WorldBox::new(Vector3::new(fit.x, fit.y, 0.015), truth.half);
            let left = evidence.judge(&[wall, placed]).disagreement;
            assert!(left <= 2, "from {start:?}: {left} cells still disagree at {:?}", fit);
            assert!((fit.y - 0.07).abs() < 0.01, "from {start:?}: at {:?}", fit);
        }
    }
}

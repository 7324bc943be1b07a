//! The foreground mask of the target image: which parts of the picture show the structure
//! and which show the table behind it.
//!
//! A pose estimator reports only the primitives it recognises; a primitive mostly hidden
//! behind others is missed, yet the sliver of it that shows is still foreground. Any
//! segmentation of the image against the empty table (background subtraction, a depth
//! threshold above the table) gives this mask, and with it the planner can put a hidden
//! primitive where the part of it that shows is seen.
//!
//! The mask is kept on a grid of square cells of `cell_px` pixels, coarse enough to travel
//! in one shared-memory message: cell `(col, row)` covers the pixels from
//! `(col · cell_px, row · cell_px)`, and is foreground when most of its pixels are. Its file
//! form is run lengths, row by row from the top left, starting with a run of background.

use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::input_error::InputError;

/// At most this many cells: a 720×540 image at 4 px, a 1280×720 one at 6 px.
pub const MAX_CELLS: usize = 32 * 1024;

/// A binary mask of the target image on a grid of square cells.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Foreground {
    /// The side of one cell (pixels).
    pub cell_px: u32,
    pub cols: u32,
    pub rows: u32,
    /// One bit per cell, row-major from the top left.
    bits: Vec<u64>,
}

/// The file form of a foreground mask.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForegroundJson {
    pub cell_px: u32,
    pub cols: u32,
    pub rows: u32,
    /// Run lengths of alternating background and foreground cells, background first (it may
    /// be 0), adding up to `cols × rows`.
    pub runs: Vec<u32>,
}

impl Foreground {
    /// An all-background mask of `cols × rows` cells of `cell_px` pixels.
    pub fn empty(cell_px: u32, cols: u32, rows: u32) -> Result<Foreground, InputError> {
        if cell_px == 0 {
            return Err(InputError::field("cell_px", "must be at least 1"));
        }
        if cols == 0 || rows == 0 {
            return Err(InputError::field("cols", format!("grid {cols}×{rows} must have cells")));
        }
        let cells = cols as usize * rows as usize;
        if cells > MAX_CELLS {
            return Err(InputError::field(
                "cols",
                format!("grid {cols}×{rows} has {cells} cells, more than {MAX_CELLS}: use larger cells"),
            ));
        }
        Ok(Foreground { cell_px, cols, rows, bits: vec![0; cells.div_ceil(64)] })
    }

    /// The mask grid a camera's image takes at `cell_px` (the last row and column may
    /// reach past the image's edge).
    pub fn for_camera(camera: &Camera, cell_px: u32) -> Result<Foreground, InputError> {
        let cell = cell_px.max(1);
        Foreground::empty(cell_px, camera.width.div_ceil(cell), camera.height.div_ceil(cell))
    }

    /// The smallest cell (pixels) at which a `width × height` image fits in [`MAX_CELLS`],
    /// and at least `min_cell_px`.
    pub fn cell_for(width: u32, height: u32, min_cell_px: u32) -> u32 {
        let mut cell = min_cell_px.max(1);
        while width.div_ceil(cell) as usize * height.div_ceil(cell) as usize > MAX_CELLS {
            cell += 1;
        }
        cell
    }

    pub fn len(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether cell `(col, row)` is foreground (outside the grid it is not).
    #[inline]
    pub fn get(&self, col: u32, row: u32) -> bool {
        col < self.cols && row < self.rows && self.bit(row as usize * self.cols as usize + col as usize)
    }

    #[inline]
    pub fn set(&mut self, col: u32, row: u32, on: bool) {
        if col < self.cols && row < self.rows {
            let i = row as usize * self.cols as usize + col as usize;
            let mask = 1u64 << (i % 64);
            if on {
                self.bits[i / 64] |= mask;
            } else {
                self.bits[i / 64] &= !mask;
            }
        }
    }

    /// Makes cells `first..=last` of `row` foreground (those inside the grid), a word of
    /// cells at a time.
    pub fn set_run(&mut self, row: u32, first: u32, last: u32) {
        if row >= self.rows || first >= self.cols || first > last {
            return;
        }
        let base = row as usize * self.cols as usize;
        let (mut i, end) = (base + first as usize, base + last.min(self.cols - 1) as usize + 1);
        while i < end {
            let (word, bit) = (i / 64, i % 64);
            let n = (64 - bit).min(end - i);
            let ones = if n == 64 { u64::MAX } else { ((1u64 << n) - 1) << bit };
            self.bits[word] |= ones;
            i += n;
        }
    }

    /// Makes every cell background.
    pub fn clear(&mut self) {
        self.bits.fill(0);
    }

    #[inline]
    fn bit(&self, i: usize) -> bool {
        self.bits[i / 64] >> (i % 64) & 1 == 1
    }

    /// The number of foreground cells.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The cells where `self` and `other`, of the same grid, differ (`None` for another grid).
    pub fn differing(&self, other: &Foreground) -> Option<Foreground> {
        self.combined(other, |a, b| a ^ b)
    }

    /// The cells foreground in `self` but not in `other`, of the same grid (`None` for
    /// another grid).
    pub fn without(&self, other: &Foreground) -> Option<Foreground> {
        self.combined(other, |a, b| a & !b)
    }

    fn combined(&self, other: &Foreground, f: impl Fn(u64, u64) -> u64) -> Option<Foreground> {
        if (self.cell_px, self.cols, self.rows) != (other.cell_px, other.cols, other.rows) {
            return None;
        }
        let bits = self.bits.iter().zip(&other.bits).map(|(&a, &b)| f(a, b)).collect();
        Some(Foreground { bits, ..*self })
    }

    /// The foreground cells `(col, row)`, row by row.
    pub fn cells(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let cols = self.cols as usize;
        self.bits.iter().enumerate().flat_map(move |(w, &word)| {
            let mut rest = word;
            std::iter::from_fn(move || {
                (rest != 0).then(|| {
                    let i = w * 64 + rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    ((i % cols) as u32, (i / cols) as u32)
                })
            })
        })
    }

    /// The centre of cell `(col, row)` in pixels.
    pub fn cell_center(&self, col: u32, row: u32) -> (f64, f64) {
        let c = f64::from(self.cell_px);
        ((f64::from(col) + 0.5) * c, (f64::from(row) + 0.5) * c)
    }

    /// The packed bits, 64 cells a word, for a shared-memory message.
    pub fn words(&self) -> &[u64] {
        &self.bits
    }

    /// A mask from packed bits ([`Foreground::words`]); bits past the last cell must be 0.
    pub fn from_words(cell_px: u32, cols: u32, rows: u32, words: &[u64]) -> Result<Foreground, InputError> {
        let mut mask = Foreground::empty(cell_px, cols, rows)?;
        let n = mask.bits.len();
        if words.len() < n {
            return Err(InputError::field(
                "runs",
                format!("{} words hold fewer than {} cells", words.len(), mask.len()),
            ));
        }
        mask.bits.copy_from_slice(&words[..n]);
        let spare = n * 64 - mask.len();
        let tail = if spare == 0 { 0 } else { mask.bits[n - 1] >> (64 - spare) };
        if tail != 0 || words[n..].iter().any(|w| *w != 0) {
            return Err(InputError::field("runs", "bits set beyond the grid's last cell"));
        }
        Ok(mask)
    }

    /// Checks that the grid covers exactly `camera`'s image at its cell size.
    pub fn check_against(&self, camera: &Camera) -> Result<(), InputError> {
        let (cols, rows) = (camera.width.div_ceil(self.cell_px), camera.height.div_ceil(self.cell_px));
        if (self.cols, self.rows) != (cols, rows) {
            return Err(InputError::field(
                "cols",
                format!(
                    "grid {}×{} of {} px cells does not cover the camera's {}×{} image (that takes {cols}×{rows})",
                    self.cols, self.rows, self.cell_px, camera.width, camera.height
                ),
            ));
        }
        Ok(())
    }

    pub fn from_json(json: &ForegroundJson) -> Result<Foreground, InputError> {
        let mut mask = Foreground::empty(json.cell_px, json.cols, json.rows)?;
        let total: u64 = json.runs.iter().map(|&r| u64::from(r)).sum();
        if total != mask.len() as u64 {
            return Err(InputError::field(
                "runs",
                format!("add up to {total} cells, the grid {}×{} has {}", json.cols, json.rows, mask.len()),
            ));
        }
        let mut at = 0usize;
        for (k, &run) in json.runs.iter().enumerate() {
            if k % 2 == 1 {
                for i in at..at + run as usize {
                    mask.bits[i / 64] |= 1 << (i % 64);
                }
            }
            at += run as usize;
        }
        Ok(mask)
    }

    pub fn to_json(&self) -> ForegroundJson {
        let mut runs = Vec::new();
        let (mut current, mut run) = (false, 0u32);
        for i in 0..self.len() {
            if self.bit(i) != current {
                runs.push(run);
                current = !current;
                run = 0;
            }
            run += 1;
        }
        runs.push(run);
        ForegroundJson { cell_px: self.cell_px, cols: self.cols, rows: self.rows, runs }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_round_trips_through_runs_and_words() {
        let mut m = Foreground::empty(4, 10, 7).unwrap();
        for (c, r) in [(0, 0), (1, 0), (9, 6), (3, 3), (4, 3)] {
            m.set(c, r, true);
        }
        assert!(m.get(3, 3) && !m.get(2, 3) && !m.get(10, 0));
        assert_eq!(m.count(), 5);
        assert_eq!(m.cells().collect::<Vec<_>>(), vec![(0, 0), (1, 0), (3, 3), (4, 3), (9, 6)]);
        let mut other = m.clone();
        other.set(0, 0, false);
        other.set(5, 5, true);
        assert_eq!(m.differing(&other).unwrap().cells().collect::<Vec<_>>(), vec![(0, 0), (5, 5)]);
        assert!(m.differing(&Foreground::empty(4, 10, 8).unwrap()).is_none());
        assert_eq!(other.without(&m).unwrap().cells().collect::<Vec<_>>(), vec![(5, 5)]);
        let json = m.to_json();
        assert_eq!(json.runs[0], 0, "starts with foreground: an empty first run");
        assert_eq!(Foreground::from_json(&json).unwrap(), m);
        assert_eq!(Foreground::from_words(4, 10, 7, m.words()).unwrap(), m);
        assert_eq!(m.cell_center(1, 2), (6.0, 10.0));
    }

    /// A run sets the cells one by one would, across words and clipped to the grid.
    #[test]
    fn a_run_sets_what_its_cells_would() {
        let (cols, rows) = (97, 5);
        for (row, first, last) in [(0, 0, 96), (1, 3, 3), (2, 60, 130), (3, 10, 5), (4, 63, 64), (7, 0, 9)] {
            let mut by_run = Foreground::empty(4, cols, rows).unwrap();
            by_run.set(1, 0, true);
            let mut by_cell = by_run.clone();
            by_run.set_run(row, first, last);
            for col in first..=last {
                by_cell.set(col, row, true);
            }
            assert_eq!(by_run, by_cell, "row {row}, {first}..={last}");
        }
    }

    #[test]
    fn bad_masks_are_refused_with_their_field() {
        let bad = |json: ForegroundJson| Foreground::from_json(&json).unwrap_err().field.unwrap();
        assert_eq!(bad(ForegroundJson { cell_px: 4, cols: 2, rows: 2, runs: vec![1, 2] }), "runs");
        assert_eq!(bad(ForegroundJson { cell_px: 0, cols: 2, rows: 2, runs: vec![4] }), "cell_px");
        assert_eq!(bad(ForegroundJson { cell_px: 1, cols: 1000, rows: 1000, runs: vec![1_000_000] }), "cols");
        assert_eq!(bad(ForegroundJson { cell_px: 1, cols: 2, rows: 2, runs: vec![u32::MAX, 1] }), "runs");
        assert!(Foreground::from_words(4, 2, 2, &[1 << 4]).is_err(), "a bit past the last cell");
        assert_eq!(Foreground::cell_for(720, 540, 4), 4);
        assert_eq!(Foreground::cell_for(1280, 720, 4), 6);
    }
}

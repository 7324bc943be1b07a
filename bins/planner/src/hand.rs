//! The open hand around a primitive it places, and what it rules out.
//!
//! The fingers (with `palm_clearance`, the palm too) reach down beside the primitive as it is
//! placed, swept up by the descent clearance, and the hand comes down through the column
//! above it. The placement keeps them off what is already built
//! ([`crate::positions::finger_conflicts`]); the operator filter uses them to refuse a bridge
//! whose two supports cannot stand far enough apart for the hand that places the second
//! ([`Hand::room_beside`]).

use copycell_geometry::{Grasp, Gripper, WorldBox};
use nalgebra::{Vector2, Vector3};

use crate::positions::PENETRATION_TOLERANCE;
use crate::settings::Settings;

/// The hand of the cell's gripper, as the planner's settings model it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hand {
    gripper: Gripper,
    /// How far above its final pose the hand is swept as it comes down (m).
    rise: f64,
    /// Whether the palm counts, beside the fingers.
    palm: bool,
}

/// The volumes of one hand, at most four: two fingers, the palm, the column above.
#[derive(Clone, Copy, Debug)]
pub struct HandBoxes {
    boxes: [WorldBox; 4],
    len: usize,
}

impl HandBoxes {
    fn push(&mut self, b: WorldBox) {
        self.boxes[self.len] = b;
        self.len += 1;
    }

    pub fn as_slice(&self) -> &[WorldBox] {
        &self.boxes[..self.len]
    }
}

impl Hand {
    pub fn new(settings: &Settings) -> Hand {
        Hand {
            gripper: settings.gripper,
            rise: settings.planner.descent_clearance_m,
            palm: settings.planner.palm_clearance,
        }
    }

    /// The volumes the open hand takes around `held`, a primitive of `size` (own axes) placed
    /// with yaw `rotated`; none if the gripper cannot take it.
    pub fn around(&self, size: &Vector3<f64>, rotated: bool, held: &WorldBox) -> HandBoxes {
        let mut out = HandBoxes { boxes: [WorldBox::new(Vector3::zeros(), Vector3::zeros()); 4], len: 0 };
        let Ok(grasp) = Grasp::of(&self.gripper, size, rotated) else { return out };
        let rise = self.rise;
        let swept = |b: &WorldBox| {
            WorldBox::new(b.center + Vector3::new(0.0, 0.0, rise / 2.0), b.half + Vector3::new(0.0, 0.0, rise / 2.0))
        };
        let hand = grasp.hand_boxes(&self.gripper, held);
        for b in &hand[..if self.palm { 3 } else { 2 }] {
            out.push(swept(b));
        }
        if rise > 0.0 {
            out.push(WorldBox::new(
                Vector3::new(held.center.x, held.center.y, held.top() + rise / 2.0),
                Vector3::new(held.half.x, held.half.y, rise / 2.0),
            ));
        }
        out
    }

    /// How far the open hand reaches from the centre of a primitive of `size` and yaw
    /// `rotated` that it holds, along world x and y; nothing beyond is ever in its way.
    pub fn reach(&self, size: &Vector3<f64>, rotated: bool) -> Vector2<f64> {
        let held = WorldBox::primitive(size, rotated, Vector3::zeros());
        let mut reach = held.half.xy();
        for b in self.around(size, rotated, &held).as_slice() {
            for k in 0..2 {
                reach[k] = reach[k].max(b.center[k].abs() + b.half[k]);
            }
        }
        reach
    }

    /// Whether `early`, a box already placed, can stand somewhere in `offsets` from `late`
    /// (its centre minus `late`'s, per horizontal axis, each range closed) without touching
    /// the hand that then places `late`, a primitive of `size` and yaw `rotated`. Exact for
    /// boxes: the free offsets, if any, include a corner of the grid the ranges' and the
    /// hand's bounds draw.
    pub fn room_beside(
        &self,
        size: &Vector3<f64>,
        rotated: bool,
        late: &WorldBox,
        early: &WorldBox,
        offsets: [(f64, f64); 2],
    ) -> bool {
        if offsets.iter().any(|(lo, hi)| lo > hi) {
            return false;
        }
        let hand = self.around(size, rotated, late);
        // Per hand box that `early` can reach at its height, the open range of offsets on
        // each axis where the two share more than the tolerance.
        let mut blocked: [[(f64, f64); 2]; 4] = [[(0.0, 0.0); 2]; 4];
        let mut count = 0;
        for b in hand.as_slice() {
            if b.overlap(early, 2) <= PENETRATION_TOLERANCE {
                continue;
            }
            let mut range = [(0.0, 0.0); 2];
            for (k, r) in range.iter_mut().enumerate() {
                let reach = b.half[k] + early.half[k] - PENETRATION_TOLERANCE;
                let at = b.center[k] - late.center[k];
                *r = (at - reach, at + reach);
            }
            blocked[count] = range;
            count += 1;
        }
        let blocked = &blocked[..count];
        let grid = |k: usize| {
            let (lo, hi) = offsets[k];
            let mut v = [lo; 10];
            let mut n = 2;
            v[1] = hi;
            for r in blocked {
                for edge in [r[k].0, r[k].1] {
                    if edge > lo && edge < hi {
                        v[n] = edge;
                        n += 1;
                    }
                }
            }
            (v, n)
        };
        let ((xs, nx), (ys, ny)) = (grid(0), grid(1));
        xs[..nx].iter().any(|&x| {
            ys[..ny].iter().any(|&y| blocked.iter().all(|r| !(r[0].0 < x && x < r[0].1 && r[1].0 < y && y < r[1].1)))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pillar(x: f64, y: f64) -> WorldBox {
        WorldBox::primitive(&Vector3::new(0.03, 0.03, 0.06), false, Vector3::new(x, y, 0.03))
    }

    #[test]
    fn the_hand_leaves_room_only_where_the_fingers_clear_the_placed_box() {
        let hand = Hand::new(&Settings::default());
        let size = Vector3::new(0.03, 0.03, 0.06);
        let late = pillar(0.0, 0.0);
        // A square footprint closes across own y: the fingers stand at ±y.
        let fingers = hand.around(&size, false, &late);
        let reach_y = fingers.as_slice()[1].center.y + fingers.as_slice()[1].half.y;
        let reach = hand.reach(&size, false);
        assert!(reach.y >= reach_y && reach.x >= 0.015, "{reach:?}");
        // Beyond its reach, nothing is in the way, whatever the range across.
        let far = reach.y + 0.015;
        assert!(hand.room_beside(&size, false, &late, &pillar(0.0, far), [(-0.05, 0.05), (far, far)]));
        // Beside it along x, touching: room (the fingers are at ±y).
        assert!(hand.room_beside(&size, false, &late, &pillar(0.03, 0.0), [(0.03, 0.03), (0.0, 0.0)]));
        // Beside it along y, touching or a little apart: the fingers are in the way.
        assert!(!hand.room_beside(&size, false, &late, &pillar(0.0, 0.03), [(0.0, 0.0), (0.03, 0.04)]));
        // Far enough apart along y: room at the far end of the range only.
        let clear = reach_y + 0.015;
        assert!(hand.room_beside(&size, false, &late, &pillar(0.0, 0.03), [(0.0, 0.0), (0.03, clear + 1e-4)]));
        assert!(!hand.room_beside(&size, false, &late, &pillar(0.0, 0.03), [(0.0, 0.0), (0.03, clear - 1e-4)]));
        // Skewed across enough, the box passes beside the finger.
        let finger = fingers.as_slice()[1];
        let past = finger.half.x + 0.015;
        assert!(hand.room_beside(&size, false, &late, &pillar(0.0, 0.03), [(-past - 1e-4, past + 1e-4), (0.03, 0.04)]));
        assert!(!hand.room_beside(
            &size,
            false,
            &late,
            &pillar(0.0, 0.03),
            [(-past + 1e-4, past - 1e-4), (0.03, 0.04)]
        ));
        // An empty range leaves no room at all.
        assert!(!hand.room_beside(&size, false, &late, &pillar(0.0, 0.03), [(0.1, 0.0), (0.0, 0.0)]));
    }
}

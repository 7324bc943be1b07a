//! An axis-aligned box in the world frame: how a placed primitive occupies space.

use nalgebra::Vector3;

/// A horizontal world axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
}

impl Axis {
    pub const BOTH: [Axis; 2] = [Axis::X, Axis::Y];

    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
        }
    }

    pub fn other(self) -> Axis {
        match self {
            Axis::X => Axis::Y,
            Axis::Y => Axis::X,
        }
    }
}

/// An axis-aligned box: its centre and half extents, world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldBox {
    pub center: Vector3<f64>,
    pub half: Vector3<f64>,
}

impl WorldBox {
    #[inline]
    pub fn new(center: Vector3<f64>, half: Vector3<f64>) -> WorldBox {
        WorldBox { center, half }
    }

    /// A primitive of full `size` (its own x, y, z) at `center`, its own x along world y when
    /// `rotated`.
    #[inline]
    pub fn primitive(size: &Vector3<f64>, rotated: bool, center: Vector3<f64>) -> WorldBox {
        let (sx, sy) = if rotated { (size.y, size.x) } else { (size.x, size.y) };
        WorldBox { center, half: Vector3::new(sx / 2.0, sy / 2.0, size.z / 2.0) }
    }

    #[inline]
    pub fn min(&self, k: usize) -> f64 {
        self.center[k] - self.half[k]
    }

    #[inline]
    pub fn max(&self, k: usize) -> f64 {
        self.center[k] + self.half[k]
    }

    #[inline]
    pub fn bottom(&self) -> f64 {
        self.min(2)
    }

    #[inline]
    pub fn top(&self) -> f64 {
        self.max(2)
    }

    /// How deep the two boxes overlap along world axis `k` (negative: the gap between them).
    #[inline]
    pub fn overlap(&self, other: &WorldBox, k: usize) -> f64 {
        self.max(k).min(other.max(k)) - self.min(k).max(other.min(k))
    }

    /// Whether the two boxes share volume deeper than `tolerance` along every axis. Boxes that
    /// only touch (a primitive resting on another) do not intersect.
    #[inline]
    pub fn intersects(&self, other: &WorldBox, tolerance: f64) -> bool {
        (0..3).all(|k| self.overlap(other, k) > tolerance)
    }

    /// The box grown by `margin` on both sides along world axis `k`.
    #[inline]
    pub fn grown(&self, k: usize, margin: f64) -> WorldBox {
        let mut b = *self;
        b.half[k] += margin;
        b
    }

    #[inline]
    pub fn contains(&self, p: &Vector3<f64>, tolerance: f64) -> bool {
        (0..3).all(|k| (p[k] - self.center[k]).abs() <= self.half[k] + tolerance)
    }

    #[inline]
    pub fn volume(&self) -> f64 {
        8.0 * self.half.x * self.half.y * self.half.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn touching_boxes_do_not_intersect_and_overlapping_ones_do() {
        let size = Vector3::new(0.08, 0.04, 0.03);
        let a = WorldBox::primitive(&size, false, Vector3::new(0.0, 0.0, 0.015));
        let on_top = WorldBox::primitive(&size, true, Vector3::new(0.0, 0.0, 0.045));
        assert!(!a.intersects(&on_top, 1e-9));
        assert_eq!(on_top.half.x, 0.02);
        let beside = WorldBox::primitive(&size, false, Vector3::new(0.07, 0.0, 0.015));
        assert!(a.intersects(&beside, 1e-9));
        assert!((a.overlap(&beside, 0) - 0.01).abs() < 1e-12);
        let apart = WorldBox::primitive(&size, false, Vector3::new(0.09, 0.0, 0.015));
        assert!(!a.intersects(&apart, 1e-9));
        assert!((a.overlap(&apart, 0) + 0.01).abs() < 1e-12);
    }
}

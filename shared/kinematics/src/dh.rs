//! The arm as a standard Denavit–Hartenberg chain: joint i turns about z, then the link
//! moves d along z, a along x, and twists α about x. For the UR family α = [π/2, 0, 0, π/2,
//! −π/2, 0], a1 = a4 = a5 = a6 = 0 and d2 = d3 = 0, so six numbers describe an arm.

use std::f64::consts::FRAC_PI_2;

use copycell_config::RobotModel;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::joints::Joints;

/// The twist of each link (rad).
pub const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
/// Its sine and cosine, exactly (cos π/2 is 0, not 6e-17).
const SIN_ALPHA: [f64; 6] = [1.0, 0.0, 0.0, 1.0, -1.0, 0.0];
const COS_ALPHA: [f64; 6] = [0.0, 1.0, 1.0, 0.0, 0.0, 1.0];

/// A rigid transform as a rotation matrix and a translation: what the kinematics compose,
/// cheaper than quaternions for products of many DH links.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Frame {
    pub const IDENTITY: Frame = Frame {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    /// DH link `i` (0-based) turned by `theta`: Rz(θ) · Tz(d) · Tx(a) · Rx(α).
    pub fn link(theta: f64, d: f64, a: f64, i: usize) -> Frame {
        let (s, c) = theta.sin_cos();
        Frame::link_turned(s, c, d, a, i)
    }

    /// [`Frame::link`] from the sine and cosine of its angle.
    pub fn link_turned(s: f64, c: f64, d: f64, a: f64, i: usize) -> Frame {
        let (sa, ca) = (SIN_ALPHA[i], COS_ALPHA[i]);
        Frame {
            rotation: Matrix3::new(c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca),
            translation: Vector3::new(a * c, a * s, d),
        }
    }

    pub fn then(&self, next: &Frame) -> Frame {
        Frame {
            rotation: self.rotation * next.rotation,
            translation: self.rotation * next.translation + self.translation,
        }
    }

    pub fn inverse(&self) -> Frame {
        let rt = self.rotation.transpose();
        Frame { rotation: rt, translation: -(rt * self.translation) }
    }

    pub fn of(pose: &Isometry3<f64>) -> Frame {
        Frame { rotation: *pose.rotation.to_rotation_matrix().matrix(), translation: pose.translation.vector }
    }

    pub fn isometry(&self) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        Isometry3::from_parts(Translation3::from(self.translation), rotation)
    }
}

/// The six numbers of one arm (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arm {
    pub d1: f64,
    pub a2: f64,
    pub a3: f64,
    pub d4: f64,
    pub d5: f64,
    pub d6: f64,
}

impl Arm {
    /// The UR5 (CB3).
    pub const UR5: Arm = Arm { d1: 0.089159, a2: -0.425, a3: -0.39225, d4: 0.10915, d5: 0.09465, d6: 0.0823 };
    /// The UR5e.
    pub const UR5E: Arm = Arm { d1: 0.1625, a2: -0.425, a3: -0.3922, d4: 0.1333, d5: 0.0997, d6: 0.0996 };

    pub fn of(model: RobotModel) -> Arm {
        match model {
            RobotModel::Ur5 => Arm::UR5,
            RobotModel::Ur5e => Arm::UR5E,
        }
    }

    /// Per link: (d, a); the twists are [`ALPHA`].
    pub fn links(&self) -> [(f64, f64); 6] {
        [(self.d1, 0.0), (0.0, self.a2), (0.0, self.a3), (self.d4, 0.0), (self.d5, 0.0), (self.d6, 0.0)]
    }

    /// The flange pose in the base frame.
    pub fn forward(&self, q: &Joints) -> Isometry3<f64> {
        self.forward_frame(q).isometry()
    }

    /// [`Arm::forward`] as a [`Frame`].
    pub fn forward_frame(&self, q: &Joints) -> Frame {
        let links = self.links();
        (0..6).fold(Frame::IDENTITY, |t, i| t.then(&Frame::link(q[i], links[i].0, links[i].1, i)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exact_twists_are_the_sines_and_cosines_of_alpha() {
        for i in 0..6 {
            assert!((SIN_ALPHA[i] - ALPHA[i].sin()).abs() < 1e-15);
            assert!((COS_ALPHA[i] - ALPHA[i].cos()).abs() < 1e-15);
        }
    }
}

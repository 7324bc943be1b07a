//! Poses in messages: plain arrays, converted exactly to and from [`Pose`].

use bytemuck::{NoUninit, Zeroable};
use copycell_model::Pose;
use iceoryx2::prelude::ZeroCopySend;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MessageError;

#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct PoseMsg {
    pub position: [f64; 3],
    pub quat_xyzw: [f64; 4],
}

impl PoseMsg {
    pub fn from_pose(pose: &Pose) -> PoseMsg {
        let p = pose.position();
        let q = pose.rotation();
        PoseMsg { position: [p.x, p.y, p.z], quat_xyzw: [q.i, q.j, q.k, q.w] }
    }

    /// The pose, bit for bit; rejects NaN/inf and quaternions that are not unit length.
    pub fn to_pose(&self, what: impl FnOnce() -> String) -> Result<Pose, MessageError> {
        if !self.position.iter().chain(self.quat_xyzw.iter()).all(|v| v.is_finite()) {
            return Err(MessageError::invalid(what(), "pose has a value that is not finite"));
        }
        let [x, y, z, w] = self.quat_xyzw;
        let q = Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > 1e-6 {
            return Err(MessageError::invalid(what(), format!("quaternion norm {} is not 1", q.norm())));
        }
        // Stored values were unit already: keep them exactly as sent.
        Ok(Pose::new(Vector3::from(self.position), UnitQuaternion::new_unchecked(q)))
    }
}

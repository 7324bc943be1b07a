//! `cell/robot/command`: one command for the robot side, acked by id.

use bytemuck::{NoUninit, Zeroable};
use copycell_model::{CommandId, CommandKind, JointPath, JointVector, Knot, RobotCommand};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::header::Header;
use crate::{MessageError, check_count, stored_count};

/// A joint path carries at most this many knots (at most 50 ms apart: 102 s of motion).
pub const MAX_KNOTS: usize = 2048;

const KIND_JOINT_PATH: u32 = 0;
const KIND_GRIPPER: u32 = 1;
const KIND_STOP: u32 = 2;
const KIND_HOLD: u32 = 3;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct KnotMsg {
    pub t: f64,
    pub q: [f64; 6],
    pub qd: [f64; 6],
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::RobotCommandMsg")]
pub struct RobotCommandMsg {
    pub header: Header,
    pub command_id: u64,
    /// 0 joint path, 1 gripper, 2 stop, 3 hold.
    pub kind: u32,
    pub knot_count: u32,
    pub gripper_width_m: f64,
    pub gripper_force_n: f64,
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<KnotMsg>", length(max = MAX_KNOTS))]
    pub knots: [KnotMsg; MAX_KNOTS],
}

message!(RobotCommandMsg, version 1, "robot command");

impl RobotCommandMsg {
    pub fn fill(&mut self, command: &RobotCommand) -> Result<(), MessageError> {
        self.command_id = command.id.0;
        match &command.kind {
            CommandKind::JointPath(path) => {
                check_count("knots", path.knots().len(), MAX_KNOTS)?;
                self.kind = KIND_JOINT_PATH;
                self.knot_count = path.knots().len() as u32;
                for (slot, k) in self.knots.iter_mut().zip(path.knots()) {
                    *slot = KnotMsg { t: k.t, q: k.q.into(), qd: k.qd.into() };
                }
            }
            CommandKind::Gripper { width_m, force_n } => {
                self.kind = KIND_GRIPPER;
                self.gripper_width_m = *width_m;
                self.gripper_force_n = *force_n;
            }
            CommandKind::Stop => self.kind = KIND_STOP,
            CommandKind::Hold => self.kind = KIND_HOLD,
        }
        Ok(())
    }

    pub fn to_domain(&self) -> Result<RobotCommand, MessageError> {
        let kind = match self.kind {
            KIND_JOINT_PATH => {
                let knots = self.knots[..stored_count("knots", self.knot_count, MAX_KNOTS)?]
                    .iter()
                    .map(|k| Knot { t: k.t, q: JointVector::from(k.q), qd: JointVector::from(k.qd) })
                    .collect();
                CommandKind::JointPath(
                    JointPath::new(knots).map_err(|e| MessageError::invalid("joint path", e.to_string()))?,
                )
            }
            KIND_GRIPPER => {
                let (w, f) = (self.gripper_width_m, self.gripper_force_n);
                if !(w.is_finite() && w >= 0.0 && f.is_finite() && f >= 0.0) {
                    return Err(MessageError::invalid(
                        "gripper",
                        format!("width {w} m and force {f} N must be finite and ≥ 0"),
                    ));
                }
                CommandKind::Gripper { width_m: w, force_n: f }
            }
            KIND_STOP => CommandKind::Stop,
            KIND_HOLD => CommandKind::Hold,
            k => return Err(MessageError::invalid("kind", format!("unknown command kind {k}"))),
        };
        Ok(RobotCommand { id: CommandId(self.command_id), kind })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;

    fn path(n: usize) -> JointPath {
        JointPath::new(
            (0..n)
                .map(|i| Knot {
                    t: i as f64 * 0.008 + 1e-12,
                    q: JointVector::from_fn(|j, _| (i * 6 + j) as f64 * 1e-3 - 1.0),
                    qd: JointVector::from_fn(|j, _| j as f64 * 0.1 - 0.25),
                })
                .collect(),
        )
        .unwrap()
    }

    #[test]
    fn round_trip_is_exact() {
        let commands = [
            RobotCommand { id: CommandId(1), kind: CommandKind::JointPath(path(1)) },
            RobotCommand { id: CommandId(2), kind: CommandKind::JointPath(path(MAX_KNOTS)) },
            RobotCommand { id: CommandId(3), kind: CommandKind::Gripper { width_m: 0.0421, force_n: 40.0 } },
            RobotCommand { id: CommandId(4), kind: CommandKind::Stop },
            RobotCommand { id: CommandId(u64::MAX), kind: CommandKind::Hold },
        ];
        for c in commands {
            let mut msg = zeroed::<RobotCommandMsg>();
            msg.fill(&c).unwrap();
            assert_eq!(msg.to_domain().unwrap(), c);
        }
    }

    #[test]
    fn refuses_oversized_and_malformed_paths() {
        let mut msg = zeroed::<RobotCommandMsg>();
        let long = RobotCommand { id: CommandId(1), kind: CommandKind::JointPath(path(MAX_KNOTS + 1)) };
        assert!(msg.fill(&long).is_err());
        msg.fill(&RobotCommand { id: CommandId(1), kind: CommandKind::JointPath(path(3)) }).unwrap();
        msg.knots[2].t = 0.0;
        assert!(msg.to_domain().is_err(), "times must increase");
        msg.kind = 9;
        assert!(msg.to_domain().is_err());
        msg.kind = KIND_GRIPPER;
        msg.gripper_width_m = f64::NAN;
        assert!(msg.to_domain().is_err());
    }
}

//! `cell/robot/state`: what the robot side reports at its control rate, and how fast the
//! commands it received reached it (measured where they arrive, from their header stamps).

use bytemuck::Zeroable;
use copycell_model::{CommandId, CommandState, GripperState, JointVector, RobotMode, RobotState, SafetyMode};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MessageError;
use crate::header::Header;
use crate::pose_msg::PoseMsg;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::RobotStateMsg")]
pub struct RobotStateMsg {
    pub header: Header,
    pub q: [f64; 6],
    pub qd: [f64; 6],
    pub tcp: PoseMsg,
    pub gripper_width_m: f64,
    /// RTDE `robot_mode` and `safety_mode` codes.
    pub robot_mode: i32,
    pub safety_mode: i32,
    pub gripper_holding: u8,
    pub program_running: u8,
    /// [`CommandState`] code.
    pub command_state: u8,
    pub reserved: u8,
    pub reserved2: u32,
    /// The last command received, 0 if none.
    pub last_command_id: u64,
    /// How fast commands reached this robot side since it started.
    pub command_delivery: CommandDelivery,
}

message!(RobotStateMsg, version 2, "robot state");

/// The one-way delivery latency of the commands a robot side received, from the command's
/// header stamp to its arrival (µs): a transport figure, kept by the robot side and reported
/// with its state, so the cell can print it.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct CommandDelivery {
    pub count: u32,
    pub last_us: u32,
    pub max_us: u32,
    pub reserved: u32,
    /// The sum over every command, for the mean.
    pub total_us: u64,
}

impl CommandDelivery {
    /// One command arrived `latency_ns` after it was published.
    pub fn record(&mut self, latency_ns: u64) {
        let us = u32::try_from(latency_ns / 1000).unwrap_or(u32::MAX);
        self.count = self.count.saturating_add(1);
        self.last_us = us;
        self.max_us = self.max_us.max(us);
        self.total_us = self.total_us.saturating_add(u64::from(us));
    }

    pub fn mean_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.total_us as f64 / f64::from(self.count))
    }
}

impl RobotStateMsg {
    pub fn fill(&mut self, s: &RobotState) {
        self.q = s.q.into();
        self.qd = s.qd.into();
        self.tcp = PoseMsg::from_pose(&s.tcp);
        self.gripper_width_m = s.gripper.width_m;
        self.gripper_holding = u8::from(s.gripper.holding);
        self.robot_mode = s.robot_mode as i32;
        self.safety_mode = s.safety_mode as i32;
        self.program_running = u8::from(s.program_running);
        self.last_command_id = s.last_command.map_or(0, |c| c.0);
        self.command_state = s.command_state as u8;
    }

    pub fn to_domain(&self) -> Result<RobotState, MessageError> {
        if !self.q.iter().chain(&self.qd).chain([&self.gripper_width_m]).all(|v| v.is_finite()) {
            return Err(MessageError::invalid("robot state", "joint or gripper value is not finite"));
        }
        Ok(RobotState {
            q: JointVector::from(self.q),
            qd: JointVector::from(self.qd),
            tcp: self.tcp.to_pose(|| "tcp".into())?,
            gripper: GripperState { width_m: self.gripper_width_m, holding: self.gripper_holding != 0 },
            robot_mode: RobotMode::from_i32(self.robot_mode)
                .ok_or_else(|| MessageError::invalid("robot_mode", format!("unknown code {}", self.robot_mode)))?,
            safety_mode: SafetyMode::from_i32(self.safety_mode)
                .ok_or_else(|| MessageError::invalid("safety_mode", format!("unknown code {}", self.safety_mode)))?,
            program_running: self.program_running != 0,
            last_command: (self.last_command_id != 0).then_some(CommandId(self.last_command_id)),
            command_state: CommandState::from_u8(self.command_state).ok_or_else(|| {
                MessageError::invalid("command_state", format!("unknown code {}", self.command_state))
            })?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;
    use copycell_model::Pose;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn command_delivery_keeps_the_last_the_largest_and_the_mean() {
        let mut d = CommandDelivery::default();
        assert_eq!(d.mean_us(), None);
        d.record(120_000);
        d.record(40_999);
        assert_eq!((d.count, d.last_us, d.max_us), (2, 40, 120));
        assert_eq!(d.mean_us(), Some(80.0));
        d.record(u64::MAX);
        assert_eq!(d.max_us, u32::MAX);
    }

    #[test]
    fn round_trip_is_exact() {
        let state = RobotState {
            q: JointVector::new(0.3, -1.2, 1.5, -1.9, -1.57, 0.4),
            qd: JointVector::new(0.01, 0.0, -0.02, 0.0, 0.0, 1e-9),
            tcp: Pose::new(
                Vector3::new(-0.565522, -0.289258, 0.289857),
                UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            ),
            gripper: GripperState { width_m: 0.04, holding: true },
            robot_mode: RobotMode::Running,
            safety_mode: SafetyMode::ProtectiveStop,
            program_running: true,
            last_command: Some(CommandId(17)),
            command_state: CommandState::Failed,
        };
        let mut msg = zeroed::<RobotStateMsg>();
        msg.fill(&state);
        assert_eq!(msg.to_domain().unwrap(), state);
        msg.safety_mode = 0;
        assert!(msg.to_domain().is_err());
    }
}

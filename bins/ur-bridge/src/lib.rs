//! The `ur-bridge` process of the cell (see `spec/cell.md`): drives a real UR5 over RTDE.
//!
//! What is here so far:
//! - [`rtde_client`]: the RTDE client on the shared codec of `copycell-rtde` (the handshake,
//!   output data in, input data out), tested over loopback TCP against mock-ur's session;
//! - [`streamer`]: a joint path as servo register frames, one per control period.
//!
//! The process around them (upload of `config/ur5_control.script`, the control loop, state on
//! `cell/robot/state`, reconnection, dashboard recovery, the gripper) arrives with the rest of
//! issue 5; until then there is no `ur-bridge` binary, and the supervisor reports the process
//! as not built.

pub mod rtde_client;
pub mod streamer;

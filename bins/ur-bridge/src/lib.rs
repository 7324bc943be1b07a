//! The `ur-bridge` process of the cell (see `spec/cell.md`): drives a real UR5 over RTDE.
//!
//! What is here so far: [`rtde_client`], the RTDE client on the shared codec of
//! `copycell-rtde` (the handshake, output data in, input data out), tested over loopback TCP
//! against mock-ur's RTDE session. The URScript register program, the command streaming, the
//! watchdog, reconnection and the gripper arrive with the rest of issue 5; until then there is
//! no `ur-bridge` binary, and the supervisor reports the process as not built.

pub mod rtde_client;

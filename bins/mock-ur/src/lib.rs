//! The `mock-ur` process of the cell (see `spec/cell.md`): a stand-in UR controller on
//! loopback, so that `ur-bridge` itself runs in tests.
//!
//! What is here so far:
//! - [`rtde_session`]: one RTDE client connection served as a UR controller serves it (setup
//!   answers, recipe numbering, `NOT_FOUND` and `IN_USE`, input data before `S`, streaming
//!   between `S` and `P`), on the shared codec of `copycell-rtde`, tested without a socket;
//! - [`controller`]: the state it serves (joints, modes, runtime state, the input registers
//!   and who owns them);
//! - [`script_emulation`]: what `config/ur5_control.script` does with each register frame
//!   (servo within the joint limits, hold, stop), and the heartbeat watchdog.
//!
//! The sockets, the dashboard and the gripper arrive with the
//! rest of issue 5; until then there is no `mock-ur` binary, and the supervisor reports the
//! process as not built.

pub mod controller;
pub mod rtde_session;
pub mod script_emulation;

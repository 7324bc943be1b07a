//! The `mock-ur` process of the cell (see `spec/cell.md`): a stand-in UR controller on
//! loopback, so that `ur-bridge` itself runs in tests, against every socket a real controller
//! serves the cell on, and with the faults a real cell meets.
//!
//! - [`rtde_session`]: one RTDE client connection served as a UR controller serves it (setup
//!   answers, recipe numbering, `NOT_FOUND` and `IN_USE`, input data before `S`, streaming
//!   between `S` and `P`, a CB3's or an e-Series' version), on the shared codec of
//!   `copycell-rtde`, tested without a socket;
//! - [`controller`]: the state it serves (joints, modes, runtime state, the input registers
//!   and who owns them, the masked digital and tool outputs) and the outputs derived from it
//!   (the TCP pose by forward kinematics, the status bits);
//! - [`script_emulation`]: what `config/ur5_control.script` does with each register frame
//!   (servo within the joint limits, hold, stop), and the heartbeat watchdog;
//! - [`gripper_emulation`]: a Robotiq 2F-85 on the Robotiq socket (activation, finger travel
//!   at the speed asked, object detection, an optional object to stall on);
//! - [`dashboard_server`]: the dashboard's answers and their effect (protective-stop
//!   recovery, `play`, `stop`);
//! - [`faults`]: faults injected at set controller times (protective stop, every RTDE
//!   connection dropped, a slow controller);
//! - [`workcell`]: the primitives on the cell's table, held by the gripper's fingers and
//!   laid out for each build (with `--primitives`);
//! - [`emulator`]: all of the above as one value behind one lock, ticked by the control loop;
//! - [`pace`]: mock-ur's own delays (the machine stalling its control loop, a stream or a
//!   reader), during which the controller's clock stands still, so the watchdog never takes
//!   them for the client's silence;
//! - [`lines`]: the line framing of the two text sockets.
//!
//! The binary (`src/main.rs`) only wires these to sockets and to the control loop's clock.

pub mod controller;
pub mod dashboard_server;
pub mod emulator;
pub mod faults;
pub mod gripper_emulation;
pub mod lines;
pub mod pace;
pub mod rtde_session;
pub mod script_emulation;
pub mod workcell;

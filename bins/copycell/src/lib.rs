//! The `copycell` command: `copycell up` supervises the cell's processes; the other
//! subcommands are the operator's tools.
//!
//! - [`process_spec`]: which processes a cell runs for its robot backend.
//! - [`supervisor`]: spawning, restarting with backoff ([`restart_policy`]), ordered stop,
//!   logs ([`log_sink`]).
//! - [`scene_input`]: `--scene`, checked and dropped into the inbox.
//! - [`once`]: when a `--once` run is over, and with which exit code.
//! - [`build_summary`]: what was planned, built and measured, printed when a build ends.
//! - [`build_timeline`]: each step's phases over time, drawn when a build ends.
//! - [`operator`]: the replies to `pause|resume|cancel|recover|stop`.
//! - [`tools`]: `status`, `top`, `record`, `replay` and `export`, which read the cell without
//!   disturbing it.

pub mod build_summary;
pub mod build_timeline;
pub mod log_sink;
pub mod once;
pub mod operator;
pub mod process_spec;
pub mod restart_policy;
pub mod scene_input;
pub mod supervisor;
pub mod tools;

//! The `planner` process of the cell (see `spec/cell.md`), and the method it runs: Chabal et
//! al., "Assembly Planning from Observations under Physical Constraints" (IROS 2022), made
//! fast and made safe to build.
//!
//! The method, in the order data flows through it:
//! - [`problem`]: a validated scene becomes the primitives to place and the detections to match;
//! - [`strips`]: the STRIPS predicates and operators, with the paper's operator filter;
//! - [`search`]: Monte-Carlo tree search (or random search) over build orders;
//! - [`positions`]: the convex problem that recovers every position, with penetration removal;
//! - [`reward`]: the fraction of detections matched;
//! - [`stability`]: the exact static check of every intermediate structure;
//! - [`plan_output`]: the best candidate as an `assembly-plan/1`.
//!
//! [`fitting`] places, judges and fits the polish's neighbours, on several threads.
//! [`convex`] is the one gateway to clarabel; [`active_set`] is the exact solver the position
//! problems use, and [`simplex`] the one the static check's LP uses. [`synth`] and [`suite`]
//! make the benchmark's scenes, [`verify`] and [`bench`] judge plans, [`render`] draws them,
//! and [`service`] is the process's logic.

pub mod active_set;
pub mod bench;
pub mod convex;
pub mod evidence;
pub mod fidelity;
pub mod fitting;
pub mod foreground_fit;
pub mod hand;
#[cfg(feature = "physics")]
pub mod physics;
pub mod plan_output;
pub mod polish;
pub mod positions;
pub mod problem;
pub mod render;
pub mod reward;
pub mod search;
pub mod service;
pub mod settings;
pub mod simplex;
pub mod stability;
pub mod strips;
pub mod suite;
pub mod synth;
pub mod synth_files;
pub mod verify;

pub use plan_output::solve;
pub use problem::{Problem, ProblemError};
pub use settings::{QpForm, Reward, Search, Settings};

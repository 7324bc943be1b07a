//! The operator's tools that look at a running cell without disturbing it:
//!
//! - [`status`]: `copycell status [--json]`, one snapshot; [`top`]: the same, live.
//! - [`recording`]: `copycell record --out run.mcap` and `record --check`; [`mcap_read`]
//!   reads recordings back.
//! - [`replay`]: `copycell replay run.mcap [--only …] [--speed X]`.
//! - [`export`]: `copycell export run.mcap --channel … --csv`.
//!
//! [`observer`] and [`channels`] are what they share: taps on every channel
//! (`copycell_transport::tap`) and one type over all of the cell's messages.

pub mod channels;
pub mod cli;
pub mod export;
pub mod mcap_read;
pub mod observer;
pub mod recording;
pub mod replay;
pub mod status;
pub mod top;

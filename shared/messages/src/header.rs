//! The header every message carries: schema version, sequence number, monotonic time
//! stamp and the sender's start epoch (a new epoch means the sender restarted).

use std::sync::OnceLock;
use std::time::{SystemTime, UNIX_EPOCH};

use bytemuck::Zeroable;
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct Header {
    pub schema_version: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Counts up from 1 per publisher and sender epoch.
    pub sequence: u64,
    /// `CLOCK_MONOTONIC` at sending (ns); comparable between processes of one machine.
    pub stamp_ns: u64,
    /// When the sending process started (ns since the Unix epoch).
    pub sender_epoch_ns: u64,
}

/// `CLOCK_MONOTONIC` in nanoseconds, the clock all header stamps use.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc_timespec();
    // SAFETY: clock_gettime writes into the valid timespec we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

fn libc_timespec() -> libc::timespec {
    libc::timespec { tv_sec: 0, tv_nsec: 0 }
}

/// This process's start epoch (ns since the Unix epoch), fixed at its first use.
pub fn process_epoch_ns() -> u64 {
    static EPOCH: OnceLock<u64> = OnceLock::new();
    *EPOCH.get_or_init(|| SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(1).max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_move_forward() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a && a > 0);
        assert_eq!(process_epoch_ns(), process_epoch_ns());
    }
}

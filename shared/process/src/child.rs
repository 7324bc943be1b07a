//! Children that do not outlive their parent.
//!
//! A process the cell (or a test) starts must not run on unsupervised when whoever started
//! it dies without stopping it: killed, or aborted so that no drop runs. Linux sends a child
//! a chosen signal when its parent thread ends (`PR_SET_PDEATHSIG`); this sets it up, once,
//! for the supervisor and the test harness alike.

use std::os::unix::process::CommandExt;
use std::process::Command;

/// Makes the process `cmd` starts get SIGTERM (and stop as on any stop request) when the
/// thread that starts it ends. Start it from a thread that lives as long as it should.
pub fn stop_with_parent(cmd: &mut Command) {
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure runs in the forked child before `exec`, calls only
    // async-signal-safe functions (`prctl`, `getppid`, `_exit`) and allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // The parent may have ended between the fork and the `prctl`.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

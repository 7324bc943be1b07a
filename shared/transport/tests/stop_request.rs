//! A stop request that comes while a process starts up, after its node exists but before
//! its first wait, stops it in order at that wait: it does not kill it.
//!
//! The test sends SIGTERM to its own process, so it is the only test in this binary: a
//! second one could take the request, or be stopped by it.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::time::Duration;

use copycell_transport::testing::IsolatedPrefix;
use copycell_transport::{CellNode, SignalHandling};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::waitset::WaitSetRunResult;

#[test]
fn a_stop_request_before_the_first_wait_is_seen_by_it() {
    let iso = IsolatedPrefix::new();
    let node = CellNode::new("starting", &iso.config, SignalHandling::Iceoryx2).unwrap();
    // Without the node's handlers, SIGTERM's default action ends this test binary here.
    // SAFETY: `raise` only sends this process a signal.
    assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
    let waitset = node.waitset().unwrap();
    let result = waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, Duration::from_secs(5));
    assert!(matches!(result, Ok(WaitSetRunResult::TerminationRequest)), "the first wait returned {result:?}");
}

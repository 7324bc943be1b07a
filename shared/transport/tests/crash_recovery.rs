//! After a crash: a port slot held by a dead process is freed by cleaning up dead nodes,
//! and port creation retries until it is.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use copycell_messages::ExecutionMsg;
use copycell_transport::channels::{EXECUTION, Qos};
use copycell_transport::testing::{IsolatedPrefix, channel};
use copycell_transport::{CellNode, Channel, IceoryxConfig, SignalHandling};
use iceoryx2::prelude::{FileName, SemanticString};

const HOLDER_ENV: &str = "COPYCELL_TEST_HOLDER_PREFIX";

/// A channel with room for a single publisher.
fn one_slot() -> Channel<ExecutionMsg> {
    channel("test/one-publisher", Qos { max_publishers: 1, ..EXECUTION.qos })
}

fn config(prefix: &str) -> IceoryxConfig {
    let mut c = IceoryxConfig::default();
    c.global.prefix = FileName::new(prefix.as_bytes()).unwrap();
    c
}

/// Run as a child: takes the only publisher slot and waits to be killed. (A no-op test
/// when not run as the child.)
#[test]
fn holder() {
    let Ok(prefix) = std::env::var(HOLDER_ENV) else { return };
    let node = CellNode::new("holder", &config(&prefix), SignalHandling::Own).unwrap();
    let _publisher = node.publisher(&one_slot()).unwrap();
    println!("holding");
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn a_dead_processs_port_slot_is_reclaimed_on_retry() {
    let iso = IsolatedPrefix::new();
    // The replacement's node exists before the crash, so its own creation cannot have
    // cleaned up after the dead holder: only the retry can.
    let node = CellNode::new("replacement", &iso.config, SignalHandling::Own).unwrap();
    let service = || {
        node.node()
            .service_builder(&"test/one-publisher".try_into().unwrap())
            .publish_subscribe::<ExecutionMsg>()
            .max_publishers(1)
            .open()
            .unwrap()
    };

    let mut holder = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "holder", "--nocapture", "--test-threads=1"])
        .env(HOLDER_ENV, &iso.prefix)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(holder.stdout.take().unwrap());
    let mut line = String::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !line.contains("holding") {
        line.clear();
        std::io::BufRead::read_line(&mut out, &mut line).unwrap();
        assert!(Instant::now() < deadline, "the holder never took the slot");
    }
    // A service opened before the crash, as a process that outlives its peer holds it.
    let opened = service();
    holder.kill().unwrap();
    holder.wait().unwrap();

    // Without cleanup the dead process's slot is still taken …
    let raw = opened.publisher_builder().create();
    assert!(format!("{:?}", raw.err()).contains("ExceedsMaxSupportedPublishers"));
    // … and the cell's port creation cleans up the dead node and gets it.
    let mut publisher = node.publisher(&one_slot()).unwrap();
    publisher
        .publish(|m: &mut ExecutionMsg| {
            m.step_count = 1;
            Ok::<_, ()>(())
        })
        .unwrap();
}

//! Tools' taps over real iceoryx2 shared memory: they read without taking what the cell needs.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::time::{Duration, Instant};

use copycell_messages::ExecutionMsg;
use copycell_model::{ContentId, Execution, Outcome, Phase};
use copycell_transport::channels::EXECUTION;
use copycell_transport::testing::IsolatedPrefix;
use copycell_transport::{CellNode, Publisher, SignalHandling, Tap, TapError};

fn publish(publ: &mut Publisher<ExecutionMsg>, step: u32) {
    let e = Execution {
        plan_id: ContentId(7),
        step_index: step,
        step_count: 3,
        phase: Phase::Lift,
        outcome: Outcome::Completed,
        detail: String::new(),
    };
    publ.publish(|m: &mut ExecutionMsg| {
        m.fill(&e);
        Ok::<_, ()>(())
    })
    .unwrap();
}

/// Polls `tap` until it yields a message (the publisher hands history over on `maintain`).
fn next(tap: &mut Tap<ExecutionMsg>, publ: &mut Publisher<ExecutionMsg>) -> (u64, bool, Option<u64>) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        publ.maintain().unwrap();
        if let Some(m) = tap.receive().unwrap() {
            return (m.header().sequence, m.from_history, m.latency_ns());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("no message within 5 s");
}

#[test]
fn a_tap_never_creates_a_channel() {
    let iso = IsolatedPrefix::new();
    let tool = CellNode::new("tool", &iso.config, SignalHandling::Own).unwrap();
    assert!(matches!(tool.tap(&EXECUTION), Err(TapError::Absent { .. })));
    // Still absent: the failed tap created nothing.
    assert!(matches!(tool.tap(&EXECUTION), Err(TapError::Absent { .. })));
}

#[test]
fn a_tap_gets_the_history_then_live_messages_with_their_latency() {
    let iso = IsolatedPrefix::new();
    let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
    let mut publ = writer.publisher(&EXECUTION).unwrap();
    let reader = CellNode::new("reader", &iso.config, SignalHandling::Own).unwrap();
    let cell_reader = reader.subscriber(&EXECUTION).unwrap();
    publish(&mut publ, 0);
    let tool = CellNode::new("tool", &iso.config, SignalHandling::Own).unwrap();
    let mut tap = tool.tap(&EXECUTION).unwrap();
    let (seq, history, latency) = next(&mut tap, &mut publ);
    assert_eq!((seq, history, latency), (1, true, None));
    publish(&mut publ, 1);
    let (seq, history, latency) = next(&mut tap, &mut publ);
    assert_eq!((seq, history), (2, false));
    assert!(latency.is_some_and(|l| l < 5_000_000_000));
    assert_eq!((tap.publishers(), tap.subscribers()), (1, 2));
    // The cell's reader got both as well: the tap took nothing from it.
    let seqs: Vec<u64> = std::iter::from_fn(|| cell_reader.receive().unwrap().map(|m| m.header.sequence)).collect();
    assert_eq!(seqs, vec![1, 2]);
}

#[test]
fn tools_stop_taking_slots_while_the_cells_reserve_is_left() {
    let iso = IsolatedPrefix::new();
    let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
    let _publ = writer.publisher(&EXECUTION).unwrap();
    let q = EXECUTION.qos;
    let tool = CellNode::new("tool", &iso.config, SignalHandling::Own).unwrap();
    let mut taps = Vec::new();
    loop {
        match tool.tap(&EXECUTION) {
            Ok(t) => taps.push(t),
            Err(TapError::NoRoom { slot, reserved, .. }) => {
                assert_eq!((slot, reserved), ("subscriber", q.reserved_subscribers()));
                break;
            }
            Err(e) => panic!("{e}"),
        }
        assert!(taps.len() <= q.max_subscribers, "taps never stop");
    }
    assert_eq!(taps.len(), q.max_subscribers - q.reserved_subscribers());
    // The cell's readers, each with a crashed predecessor's slot still taken, still fit.
    let cell = CellNode::new("cell", &iso.config, SignalHandling::Own).unwrap();
    let readers: Vec<_> = (0..q.reserved_subscribers()).map(|_| cell.subscriber(&EXECUTION).unwrap()).collect();
    assert_eq!(readers.len(), 2 * q.cell_readers);
}

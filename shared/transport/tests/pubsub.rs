//! Pub/sub over real iceoryx2 shared memory, one isolated prefix per test.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::time::Duration;

use copycell_messages::{ExecutionMsg, SceneMsg};
use copycell_model::{ContentId, Execution, Outcome, Phase};
use copycell_transport::channels::{EXECUTION, SCENE};
use copycell_transport::testing::IsolatedPrefix;
use copycell_transport::waitset::{CallbackProgression, WaitSetRunResult};
use copycell_transport::{CellNode, SignalHandling, cleanup};

fn execution(step: u32) -> Execution {
    Execution {
        plan_id: ContentId(7),
        step_index: step,
        step_count: 3,
        phase: Phase::Lift,
        outcome: Outcome::Completed,
        detail: format!("step {step}"),
    }
}

#[test]
fn a_sleeping_reader_is_woken_and_gets_each_message_once() {
    let iso = IsolatedPrefix::new();
    let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
    let reader = CellNode::new("reader", &iso.config, SignalHandling::Own).unwrap();
    let sub = reader.subscriber(&EXECUTION).unwrap();
    let mut publ = writer.publisher(&EXECUTION).unwrap();

    let waitset = reader.waitset().unwrap();
    let guard = waitset.attach_notification(sub.listener()).unwrap();
    let _timeout = waitset.attach_interval(Duration::from_secs(5)).unwrap();

    for step in 0..3 {
        publ.publish(|m: &mut ExecutionMsg| {
            m.fill(&execution(step));
            Ok::<_, ()>(())
        })
        .unwrap();
    }
    let mut got = Vec::new();
    let result = waitset
        .wait_and_process_once(|id| {
            if id.has_event_from(&guard) {
                while let Some(m) = sub.receive().unwrap() {
                    assert_eq!(m.header.schema_version, 1);
                    got.push((m.header.sequence, m.to_domain().unwrap()));
                }
            }
            CallbackProgression::Stop
        })
        .unwrap();
    assert!(matches!(result, WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled), "{result:?}");
    assert_eq!(got.iter().map(|(s, _)| *s).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert_eq!(got[2].1, execution(2));
    assert!(sub.receive().unwrap().is_none(), "each message is delivered once");
}

#[test]
fn a_late_reader_gets_the_latest_message_from_history() {
    let iso = IsolatedPrefix::new();
    let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
    let mut publ = writer.publisher(&EXECUTION).unwrap();
    for step in 0..3 {
        publ.publish(|m: &mut ExecutionMsg| {
            m.fill(&execution(step));
            Ok::<_, ()>(())
        })
        .unwrap();
    }
    // A reader that starts (or restarts) after the fact.
    let reader = CellNode::new("reader", &iso.config, SignalHandling::Own).unwrap();
    let sub = reader.subscriber(&EXECUTION).unwrap();
    assert!(sub.receive().unwrap().is_none(), "history arrives only once the publisher looks");
    publ.maintain().unwrap();
    let m = sub.latest().unwrap().expect("history delivered");
    assert_eq!(m.to_domain().unwrap().step_index, 2, "history holds the latest message only");
}

#[test]
fn another_schema_version_is_ignored() {
    let iso = IsolatedPrefix::new();
    let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
    let reader = CellNode::new("reader", &iso.config, SignalHandling::Own).unwrap();
    let sub = reader.subscriber(&EXECUTION).unwrap();
    let mut publ = writer.publisher(&EXECUTION).unwrap();
    publ.publish(|m: &mut ExecutionMsg| {
        m.fill(&execution(0));
        Ok::<_, ()>(())
    })
    .unwrap();
    copycell_transport::testing::publish_as_version(&mut publ, 99, |m| m.fill(&execution(1)));
    publ.publish(|m: &mut ExecutionMsg| {
        m.fill(&execution(2));
        Ok::<_, ()>(())
    })
    .unwrap();
    let mut steps = Vec::new();
    while let Some(m) = sub.receive().unwrap() {
        steps.push(m.to_domain().unwrap().step_index);
    }
    assert_eq!(steps, vec![0, 2]);
    assert_eq!(sub.ignored(), 1);
}

#[test]
fn big_messages_travel_and_files_go_away_with_the_nodes() {
    let iso = IsolatedPrefix::new();
    {
        let writer = CellNode::new("writer", &iso.config, SignalHandling::Own).unwrap();
        let reader = CellNode::new("reader", &iso.config, SignalHandling::Own).unwrap();
        let sub = reader.subscriber(&SCENE).unwrap();
        let mut publ = writer.publisher(&SCENE).unwrap();
        publ.publish(|m: &mut SceneMsg| {
            m.scene_id = 42;
            Ok::<_, ()>(())
        })
        .unwrap();
        assert_eq!(sub.receive().unwrap().unwrap().scene_id, 42);
        assert!(cleanup::files(&iso.config).len() > 5, "data segments, services and nodes exist while running");
    }
    // Dropping the nodes removes everything but the prefix's 16-byte global record, which
    // stays until the instance is cleaned up.
    let left = cleanup::files(&iso.config);
    assert_eq!(left.len(), 1, "{left:#?}");
    assert!(left[0].to_string_lossy().ends_with(".global_mgmt"), "{left:#?}");
}

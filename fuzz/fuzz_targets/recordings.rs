//! Recordings and the messages' JSON form with arbitrary bytes: readers must refuse, never
//! crash, and a message that reads back must write the same JSON again.
#![no_main]
use std::path::Path;

use copycell_messages::json::{from_json, to_json};
use copycell_messages::*;
use copycell_supervisor::tools::recording;

fn json<M: Message>(data: &[u8]) {
    if let Ok(m) = from_json::<M>(data) {
        let again = to_json(&*m);
        assert_eq!(to_json(&*from_json::<M>(&again).expect("its own JSON reads back")), again);
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.mcap");
    if let Ok(messages) = recording::parse(path, data) {
        let _ = recording::check_messages(path, &messages);
    }
    json::<SceneMsg>(data);
    json::<PlanMsg>(data);
    json::<RobotCommandMsg>(data);
    json::<RobotStateMsg>(data);
    json::<ExecutionMsg>(data);
    json::<SupervisorMsg>(data);
});

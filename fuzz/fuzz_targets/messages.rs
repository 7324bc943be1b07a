//! Shared-memory messages with arbitrary bytes: decoders must refuse, never crash.
#![no_main]
use copycell_messages::*;

fn decode<M: Message>(data: &[u8], f: impl Fn(&M)) {
    let mut m = zeroed_box::<M>();
    let n = data.len().min(std::mem::size_of::<M>());
    // SAFETY: every message field is an integer, a float or an array of them: any bytes are
    // a value of the type.
    unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), (&mut *m as *mut M).cast::<u8>(), n) };
    f(&m);
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    decode::<SceneMsg>(data, |m| drop(m.to_domain()));
    decode::<PlanMsg>(data, |m| drop(m.to_domain()));
    decode::<RobotCommandMsg>(data, |m| drop(m.to_domain()));
    decode::<RobotStateMsg>(data, |m| drop(m.to_domain()));
    decode::<ExecutionMsg>(data, |m| drop(m.to_domain()));
    decode::<ControlRequestMsg>(data, |m| drop(m.to_domain()));
    decode::<ControlReplyMsg>(data, |m| drop(m.to_domain()));
    decode::<SupervisorMsg>(data, |m| drop(m.to_domain()));
});

//! A joint path streamed as servo frames into mock-ur's emulation of the control script, with
//! no socket: the arm ends within 1 mrad of the path's goal, never beyond the joint speed; when
//! the frames stop mid-path (the bridge killed), the watchdog stops the program within 100 ms
//! and the arm comes to rest; a stop frame brings it to rest too.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_mock_ur::controller::ControllerState;
use copycell_mock_ur::script_emulation::{Limits, STOPPED, ScriptEmulation};
use copycell_model::{JointPath, JointVector, Knot};
use copycell_ur_bridge::streamer::{Counter, Servo, Streamer};

const PERIOD: f64 = 0.002;

fn limits() -> Limits {
    Limits { velocity: [1.0; 6], acceleration: [4.0; 6] }
}

/// A smooth rest-to-rest move of every joint by `dq` over `t` s (knots 10 ms apart).
fn path(from: [f64; 6], dq: f64, t: f64) -> JointPath {
    let steps = (t / 0.01).ceil() as usize;
    let knots = (0..=steps)
        .map(|i| {
            let s = i as f64 / steps as f64;
            let (p, v) = (3.0 * s * s - 2.0 * s * s * s, (6.0 * s - 6.0 * s * s) / t);
            Knot { t: s * t, q: JointVector::from(from).add_scalar(dq * p), qd: JointVector::repeat(dq * v) }
        })
        .collect();
    JointPath::new(knots).unwrap()
}

#[test]
fn a_streamed_path_ends_within_a_milliradian_of_its_goal() {
    let start = [0.1, -1.5, 1.4, -1.2, -1.57, 0.3];
    let mut state = ControllerState::running_at(start);
    let mut script = ScriptEmulation::start(&mut state, limits(), 50.0);
    let p = path(start, 0.4, 1.0);
    let goal = p.knots().last().unwrap().q;
    let streamer = Streamer::new(p, 0.0, PERIOD, Servo::default());
    let mut counter = Counter::default();
    let mut now = 0.0;
    let mut fastest: f64 = 0.0;
    loop {
        let (frame, done) = streamer.frame(&mut counter, now);
        script.tick(&mut state, Some(&frame), PERIOD);
        fastest = state.qd.iter().fold(fastest, |m, v| m.max(v.abs()));
        now += PERIOD;
        if done {
            break;
        }
    }
    // A little settling at the goal, as the bridge holds the last target.
    for _ in 0..50 {
        let (frame, _) = streamer.frame(&mut counter, now);
        script.tick(&mut state, Some(&frame), PERIOD);
        now += PERIOD;
    }
    let off = (0..6).map(|j| (state.q[j] - goal[j]).abs()).fold(0.0, f64::max);
    assert!(off < 1e-3, "{off} rad from the goal");
    assert!(fastest <= 1.0 + 1e-9, "joint speed {fastest}");
    assert_eq!(state.outputs["output_int_register_24"], copycell_rtde::Value::Int32(counter.sequence));
}

#[test]
fn frames_that_stop_mid_path_trip_the_watchdog_within_100_ms() {
    let start = [0.0; 6];
    let mut state = ControllerState::running_at(start);
    let mut script = ScriptEmulation::start(&mut state, limits(), 50.0);
    let streamer = Streamer::new(path(start, 1.0, 2.0), 0.0, PERIOD, Servo::default());
    let mut counter = Counter::default();
    let mut now = 0.0;
    let mut last = None;
    while now < 1.0 {
        let (frame, _) = streamer.frame(&mut counter, now);
        script.tick(&mut state, Some(&frame), PERIOD);
        last = Some(frame);
        now += PERIOD;
    }
    assert!(state.qd[0].abs() > 0.1, "moving mid-path");
    // The bridge dies: the controller keeps the last frame it got, and it goes stale.
    let mut stopped_after = None;
    for k in 1..=500 {
        script.tick(&mut state, last.as_ref(), PERIOD);
        if state.runtime_state == STOPPED && stopped_after.is_none() {
            stopped_after = Some(k as f64 * PERIOD);
        }
    }
    let after = stopped_after.unwrap();
    assert!(after <= 0.1, "the watchdog stopped the program after {after} s");
    assert!(state.qd.iter().all(|v| v.abs() < 1e-9), "and the arm is at rest: {:?}", state.qd);

    // A stop frame brings a moving arm to rest, the program still playing.
    let mut state = ControllerState::running_at(start);
    let mut script = ScriptEmulation::start(&mut state, limits(), 50.0);
    let mut now = 0.0;
    while now < 1.0 {
        let (frame, _) = streamer.frame(&mut counter, now);
        script.tick(&mut state, Some(&frame), PERIOD);
        now += PERIOD;
    }
    for _ in 0..500 {
        let frame = counter.stop(4.0);
        script.tick(&mut state, Some(&frame), PERIOD);
    }
    assert!(state.qd.iter().all(|v| v.abs() < 1e-9));
    assert_eq!(state.outputs["output_int_register_25"], copycell_rtde::Value::Int32(2));
}

//! The rate of `cell/robot/state` through the real `ur-bridge` against the real `mock-ur`:
//! 125 Hz from a CB3, 500 Hz from an e-Series (the rate follows the controller's version).
//! One test in its own binary, so it runs alone; the bounds are generous, and the exact
//! figures are the benchmark's (`ur-bridge`'s `jitter` bench).
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Stdio;
use std::time::{Duration, Instant};

use cell_harness::{TestCell, start_mock_ur, wait_for};
use copycell_transport::channels::ROBOT_STATE;

fn rate(e_series: bool) -> f64 {
    let mut cell = TestCell::new();
    let (_, ports) = start_mock_ur(&mut cell, if e_series { &["--e-series"] } else { &[] });
    let mut cmd = cell.command("ur-bridge");
    cmd.args(["run", "--config"]).arg(&cell.config_path).args(ports.args()).stderr(Stdio::null());
    cell.spawn(cmd);
    let node = cell.node("test");
    let states = node.subscriber(&ROBOT_STATE).unwrap();
    wait_for(Duration::from_secs(10), "the program playing", || {
        let mut playing = None;
        while let Some(m) = states.receive().unwrap() {
            playing = m.to_domain().unwrap().program_running.then_some(());
        }
        playing
    });
    let started = Instant::now();
    let mut count = 0;
    while started.elapsed() < Duration::from_secs(2) {
        while states.receive().unwrap().is_some() {
            count += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    f64::from(count) / started.elapsed().as_secs_f64()
}

#[test]
fn the_state_comes_at_125_hz_from_a_cb3_and_500_hz_from_an_e_series() {
    let cb3 = rate(false);
    assert!((100.0..=150.0).contains(&cb3), "CB3: {cb3:.1} Hz");
    let e = rate(true);
    assert!((400.0..=600.0).contains(&e), "e-Series: {e:.1} Hz");
}

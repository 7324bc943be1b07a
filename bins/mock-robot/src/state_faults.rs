//! Faults of the state stream, injected for tests: a fraction of `cell/robot/state` messages
//! dropped, and every message held back for a delay, as a congested or failing robot link
//! would. Deterministic: the same settings drop the same messages.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use copycell_model::RobotState;

#[derive(Debug)]
pub struct StateFaults {
    drop_fraction: f64,
    delay: Duration,
    sent: u64,
    queue: VecDeque<(Instant, RobotState)>,
}

impl StateFaults {
    /// Drops `drop_fraction` (0..1) of the states, evenly spread, and delays the rest by `delay`.
    pub fn new(drop_fraction: f64, delay: Duration) -> StateFaults {
        StateFaults { drop_fraction: drop_fraction.clamp(0.0, 1.0), delay, sent: 0, queue: VecDeque::new() }
    }

    /// A state produced at `now`.
    pub fn push(&mut self, now: Instant, state: RobotState) {
        let n = self.sent as f64;
        self.sent += 1;
        // Dropped when the running count of drops steps up.
        if ((n + 1.0) * self.drop_fraction).floor() > (n * self.drop_fraction).floor() {
            return;
        }
        self.queue.push_back((now + self.delay, state));
    }

    /// The states due for publishing at `now`, oldest first.
    pub fn due(&mut self, now: Instant) -> Vec<RobotState> {
        let mut out = Vec::new();
        while self.queue.front().is_some_and(|(at, _)| *at <= now) {
            if let Some((_, s)) = self.queue.pop_front() {
                out.push(s);
            }
        }
        out
    }
}

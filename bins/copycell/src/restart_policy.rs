//! When to restart a crashed process: exponential backoff, capped, and a limit of
//! restarts within a time window after which the process is given up.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use copycell_config::RestartSection;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RestartPolicy {
    pub initial_backoff: Duration,
    pub max_backoff: Duration,
    pub max_restarts: u32,
    pub window: Duration,
    /// A run this long counts as healthy: the next crash starts from the first backoff.
    pub stable_after: Duration,
}

impl RestartPolicy {
    pub fn from_config(s: &RestartSection) -> RestartPolicy {
        RestartPolicy {
            initial_backoff: Duration::from_millis(s.initial_backoff_ms),
            max_backoff: Duration::from_millis(s.max_backoff_ms),
            max_restarts: s.max_restarts,
            window: Duration::from_secs(s.window_s),
            stable_after: Duration::from_secs(s.stable_after_s),
        }
    }
}

/// What to do after a process ended on its own.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Decision {
    RestartAfter(Duration),
    GiveUp(String),
}

/// The crash history of one process.
#[derive(Clone, Debug, Default)]
pub struct RestartTracker {
    restarts: VecDeque<Instant>,
    consecutive: u32,
}

impl RestartTracker {
    /// Decides after a crash at `now` of a run that lasted `ran_for`.
    pub fn on_crash(&mut self, policy: &RestartPolicy, now: Instant, ran_for: Duration) -> Decision {
        if ran_for >= policy.stable_after {
            self.consecutive = 0;
        }
        while self.restarts.front().is_some_and(|t| now.duration_since(*t) > policy.window) {
            self.restarts.pop_front();
        }
        if self.restarts.len() as u32 >= policy.max_restarts {
            return Decision::GiveUp(format!(
                "crashed {} times within {} s (restart.max_restarts = {})",
                self.restarts.len() + 1,
                policy.window.as_secs(),
                policy.max_restarts
            ));
        }
        let factor = 1u32.checked_shl(self.consecutive.min(20)).unwrap_or(u32::MAX);
        let backoff = policy.initial_backoff.saturating_mul(factor).min(policy.max_backoff);
        self.consecutive += 1;
        self.restarts.push_back(now);
        Decision::RestartAfter(backoff)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy() -> RestartPolicy {
        RestartPolicy {
            initial_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_millis(1000),
            max_restarts: 5,
            window: Duration::from_secs(60),
            stable_after: Duration::from_secs(30),
        }
    }

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let p = policy();
        let mut t = RestartTracker::default();
        let now = Instant::now();
        let waits: Vec<_> = (0..5)
            .map(|i| match t.on_crash(&p, now + Duration::from_millis(i), Duration::from_millis(10)) {
                Decision::RestartAfter(d) => d.as_millis(),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(waits, [100, 200, 400, 800, 1000]);
    }

    #[test]
    fn gives_up_after_too_many_restarts_in_the_window() {
        let p = policy();
        let mut t = RestartTracker::default();
        let now = Instant::now();
        for i in 0..5 {
            assert!(matches!(t.on_crash(&p, now + Duration::from_secs(i), Duration::ZERO), Decision::RestartAfter(_)));
        }
        assert!(
            matches!(t.on_crash(&p, now + Duration::from_secs(5), Duration::ZERO), Decision::GiveUp(r) if r.contains("6 times"))
        );
        // Long after, the window has emptied: restarts are allowed again.
        let mut t2 = t.clone();
        assert!(matches!(t2.on_crash(&p, now + Duration::from_secs(200), Duration::ZERO), Decision::RestartAfter(_)));
    }

    #[test]
    fn a_healthy_run_resets_the_backoff() {
        let p = policy();
        let mut t = RestartTracker::default();
        let now = Instant::now();
        t.on_crash(&p, now, Duration::ZERO);
        t.on_crash(&p, now, Duration::ZERO);
        assert_eq!(t.on_crash(&p, now, Duration::from_secs(31)), Decision::RestartAfter(Duration::from_millis(100)));
    }
}

//! The emulator's own delays, told apart from the client's. A real controller runs on a
//! real-time kernel: its clock ticks, its RTDE data packages go out and its clients' input is
//! taken on time, whatever the PC does. mock-ur is an ordinary process on the PC, and when the
//! machine stalls (a virtual machine whose CPUs its host holds up for 100 ms and more) mock-ur's
//! threads stall with it. The heartbeat watchdog must not blame the client for that: a client
//! such as `ur-bridge` answers each data package, so it cannot beat while the packages, or the
//! reading of its answers, are held up on mock-ur's side.
//!
//! So while mock-ur is behind its own schedule the emulated controller's clock stands still,
//! as if the whole controller had paused with the machine, and the time lost is never replayed
//! in a burst of ticks (which would count it all as a stale heartbeat). Behind means, by more
//! than [`SLACK`]:
//! - the control loop woke late for its tick ([`Schedule`]): the time lost is skipped;
//! - a session's streaming thread overslept the wake-up it asked for ([`SessionPace`]): the
//!   data package that paces the client's answer is late;
//! - a session's reader has left the client's input in the socket without reading on: the
//!   client's fresh frame has arrived but is not applied yet.
//!
//! A client that stops sending, or stops reading, is never mock-ur's delay: its stream still
//! goes out on time (a write blocked on a full socket, or a package held back by an injected
//! slow-controller fault, is not a sleep), nothing waits unread, and the watchdog trips as it
//! does on a real controller.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How far behind its own schedule a thread of mock-ur may fall before the emulated controller
/// waits for it: well above a busy machine's ordinary wake-up jitter (a millisecond or two),
/// well below the watchdog's timeout (50 ms at the cell's 20 Hz). Waiting when it was not
/// needed only slows the emulated clock a little.
pub const SLACK: Duration = Duration::from_millis(5);

/// Which of mock-ur's own threads is behind, and by how much.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lag {
    /// The control loop woke this late for its tick.
    Clock(Duration),
    /// A session's streaming thread is this far past the end of its sleep.
    Stream(Duration),
    /// A session's reader has left input unread this long.
    Reader(Duration),
}

impl Lag {
    pub fn duration(self) -> Duration {
        match self {
            Lag::Clock(d) | Lag::Stream(d) | Lag::Reader(d) => d,
        }
    }

    /// Which thread, in words.
    pub fn what(self) -> &'static str {
        match self {
            Lag::Clock(_) => "the control loop",
            Lag::Stream(_) => "an RTDE stream",
            Lag::Reader(_) => "an RTDE reader",
        }
    }
}

/// The control loop's schedule: a tick every period. A loop woken more than [`SLACK`] late
/// does not replay the periods it lost: it goes on from now.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    due: Instant,
    period: Duration,
}

impl Schedule {
    /// The first tick due at `start`.
    pub fn new(start: Instant, period: Duration) -> Schedule {
        Schedule { due: start, period }
    }

    /// Awake at `now` for the tick due: how late, if more than [`SLACK`] (the lost time is then
    /// skipped). A loop less late catches up, tick by tick.
    pub fn wake(&mut self, now: Instant) -> Option<Duration> {
        let late = now.saturating_duration_since(self.due);
        (late > SLACK).then(|| {
            self.due = now;
            late
        })
    }

    /// The tick done: when the next one is due.
    pub fn advance(&mut self) -> Instant {
        self.due += self.period;
        self.due
    }
}

/// One RTDE session's two threads as the control loop sees them: the streaming thread's
/// sleeps and the reader's progress.
#[derive(Debug, Default)]
pub struct SessionPace {
    /// The streaming thread sleeps until then; `None` while it is awake (sampling, writing,
    /// or holding a package back as an injected fault makes it).
    wake: Mutex<Option<Instant>>,
    /// Counts the reader's returns from the socket.
    reads: AtomicU64,
    /// Since when input has been seen waiting with no read, and the count of reads then.
    unread_since: Mutex<Option<(Instant, u64)>>,
}

impl SessionPace {
    /// The streaming thread goes to sleep until `at` (`None`: it is awake again).
    pub fn sleeping_until(&self, at: Option<Instant>) {
        if let Ok(mut w) = self.wake.lock() {
            *w = at;
        }
    }

    /// The reader has returned from the socket (with bytes, or with its end).
    pub fn read(&self) {
        self.reads.fetch_add(1, Ordering::Relaxed);
    }

    /// How far behind the session is at `now`, if by more than [`SLACK`]; `unread`: bytes of
    /// the client wait in the socket. Called each tick: input waiting is timed from the first
    /// tick that sees it with the reader no further on.
    pub fn lag(&self, now: Instant, unread: bool) -> Option<Lag> {
        let overslept = self.wake.lock().ok().and_then(|w| *w).map(|at| now.saturating_duration_since(at));
        if let Some(d) = overslept.filter(|d| *d > SLACK) {
            return Some(Lag::Stream(d));
        }
        let reads = self.reads.load(Ordering::Relaxed);
        let mut since = self.unread_since.lock().ok()?;
        match *since {
            Some((at, count)) if unread && count == reads => {
                let d = now.saturating_duration_since(at);
                (d > SLACK).then_some(Lag::Reader(d))
            }
            _ => {
                *since = unread.then_some((now, reads));
                None
            }
        }
    }
}

/// Whether a session's client has bytes waiting that its reader has not taken.
pub type Unread = Box<dyn Fn() -> bool + Send + Sync>;

/// Every RTDE session's pace, for the control loop.
#[derive(Default)]
pub struct Paces {
    sessions: Mutex<Vec<(u64, Arc<SessionPace>, Unread)>>,
    next_id: AtomicU64,
}

/// A session's place among the [`Paces`], given up when dropped (the session ended).
pub struct Registration<'a> {
    paces: &'a Paces,
    id: u64,
    pub pace: Arc<SessionPace>,
}

impl Drop for Registration<'_> {
    fn drop(&mut self) {
        if let Ok(mut s) = self.paces.sessions.lock() {
            s.retain(|(id, _, _)| *id != self.id);
        }
    }
}

impl Paces {
    /// A new session, whose client's waiting input `unread` tells.
    pub fn register(&self, unread: Unread) -> Registration<'_> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let pace = Arc::new(SessionPace::default());
        if let Ok(mut s) = self.sessions.lock() {
            s.push((id, pace.clone(), unread));
        }
        Registration { paces: self, id, pace }
    }

    /// The longest lag of any session at `now`, if one is behind.
    pub fn lag(&self, now: Instant) -> Option<Lag> {
        let sessions = self.sessions.lock().ok()?;
        sessions.iter().filter_map(|(_, pace, unread)| pace.lag(now, unread())).max_by_key(|l| l.duration())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_loop_a_little_late_catches_up_and_one_held_up_skips_the_time_lost() {
        let t0 = Instant::now();
        let mut s = Schedule::new(t0, 2 * MS);
        assert_eq!(s.wake(t0 + MS), None);
        assert_eq!(s.advance(), t0 + 2 * MS);
        // 4 ms late: the next ticks come back to back until the schedule is met.
        assert_eq!(s.wake(t0 + 6 * MS), None);
        assert_eq!(s.advance(), t0 + 4 * MS);
        // 100 ms late: no burst of 50 ticks, the schedule goes on from now.
        assert_eq!(s.wake(t0 + 104 * MS), Some(100 * MS));
        assert_eq!(s.advance(), t0 + 106 * MS);
    }

    #[test]
    fn a_stream_is_behind_only_when_it_oversleeps_a_sleep() {
        let t0 = Instant::now();
        let p = SessionPace::default();
        assert_eq!(p.lag(t0, false), None, "awake");
        p.sleeping_until(Some(t0 + 2 * MS));
        assert_eq!(p.lag(t0 + 6 * MS, false), None, "within the slack");
        assert_eq!(p.lag(t0 + 52 * MS, false), Some(Lag::Stream(50 * MS)));
        p.sleeping_until(None);
        // Awake for long (a blocked write, a package held back): not a stall of its own.
        assert_eq!(p.lag(t0 + 500 * MS, false), None);
    }

    #[test]
    fn input_left_unread_with_no_read_is_the_readers_delay() {
        let t0 = Instant::now();
        let p = SessionPace::default();
        assert_eq!(p.lag(t0, true), None, "just arrived");
        assert_eq!(p.lag(t0 + 4 * MS, true), None);
        assert_eq!(p.lag(t0 + 20 * MS, true), Some(Lag::Reader(20 * MS)));
        // The reader reads on: input waiting again is timed afresh.
        p.read();
        assert_eq!(p.lag(t0 + 21 * MS, true), None);
        assert_eq!(p.lag(t0 + 25 * MS, true), None);
        assert_eq!(p.lag(t0 + 27 * MS, true), Some(Lag::Reader(6 * MS)));
        // A client sending without pause, read as it comes, is never behind.
        for k in 28..100 {
            p.read();
            assert_eq!(p.lag(t0 + k * MS, true), None);
        }
        // Nothing waiting: nothing to be behind on, however long the client is silent.
        assert_eq!(p.lag(t0 + 200 * MS, false), None);
        assert_eq!(p.lag(t0 + 900 * MS, false), None);
    }

    #[test]
    fn sessions_count_while_registered_and_the_furthest_behind_is_reported() {
        let paces = Paces::default();
        let t0 = Instant::now();
        let a = paces.register(Box::new(|| false));
        let b = paces.register(Box::new(|| false));
        a.pace.sleeping_until(Some(t0));
        b.pace.sleeping_until(Some(t0 + 10 * MS));
        assert_eq!(paces.lag(t0 + 30 * MS), Some(Lag::Stream(30 * MS)));
        drop(a);
        assert_eq!(paces.lag(t0 + 30 * MS), Some(Lag::Stream(20 * MS)));
        drop(b);
        assert_eq!(paces.lag(t0 + 30 * MS), None, "no session, nothing to wait for");
    }
}

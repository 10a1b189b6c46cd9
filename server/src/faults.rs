//! What the server does when something keeps failing (a full disk, a locked database):
//! the pieces that make it wait, keep and say so instead of spinning, dropping and
//! flooding the log.
//!
//! - [`LogThrottle`] and [`error_throttled!`](crate::error_throttled): an error that repeats is logged at most once
//!   per interval, with the count of repeats held back since the last line.
//! - [`Backoff`]: exponential back-off between tries.
//! - [`Unwritten`]: what the database refused, kept in memory in order (bounded) until it
//!   is written; [`crate::arena`] keeps match results there, `/healthz` and the ladder's
//!   scheduler read it.
//!
//! Nothing here knows what it keeps or logs, so that every module may use it.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often one repeating error is logged.
pub const LOG_INTERVAL: Duration = Duration::from_secs(10);

/// The first wait before a failed write is tried again.
pub const RETRY_FIRST: Duration = Duration::from_millis(500);

/// The longest wait between tries of a failed write.
pub const RETRY_MAX: Duration = Duration::from_secs(30);

/// Locks `m`, also when a holder panicked: what it guards is counts and queues that stay
/// consistent between statements, and a panic in one request must not fail every later
/// one.
pub fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Lets one occurrence of a repeating event through per interval and counts the others.
/// `const`, so that a call site can keep its own in a `static`.
pub struct LogThrottle {
    interval: Duration,
    state: Mutex<ThrottleState>,
}

struct ThrottleState {
    last: Option<Instant>,
    held_back: u64,
}

impl LogThrottle {
    /// A throttle letting one occurrence through per `interval`.
    pub const fn new(interval: Duration) -> LogThrottle {
        LogThrottle {
            interval,
            state: Mutex::new(ThrottleState {
                last: None,
                held_back: 0,
            }),
        }
    }

    /// Whether this occurrence is to be logged: `Some(n)`, `n` the occurrences held back
    /// since the last one logged, or `None` (counted) within the interval.
    pub fn ready(&self) -> Option<u64> {
        self.ready_at(Instant::now())
    }

    fn ready_at(&self, now: Instant) -> Option<u64> {
        let mut s = lock(&self.state);
        match s.last {
            Some(last) if now.saturating_duration_since(last) < self.interval => {
                s.held_back += 1;
                None
            }
            _ => {
                s.last = Some(now);
                Some(std::mem::take(&mut s.held_back))
            }
        }
    }
}

/// `tracing::error!` through a [`LogThrottle`]: logged only when the throttle lets it
/// through, with field `suppressed` counting the repeats held back since the last line.
#[macro_export]
macro_rules! error_throttled {
    ($throttle:expr, $($arg:tt)+) => {
        if let Some(suppressed) = $throttle.ready() {
            tracing::error!(suppressed, $($arg)+);
        }
    };
}

/// Waits that double from a first one up to a longest one.
#[derive(Debug, Clone)]
pub struct Backoff {
    first: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// Waits from `first`, doubling, up to `max`.
    pub const fn new(first: Duration, max: Duration) -> Backoff {
        Backoff {
            first,
            max,
            next: first,
        }
    }

    /// The wait before the next try (each call doubles the one after, up to the longest).
    pub fn next_wait(&mut self) -> Duration {
        let wait = self.next;
        self.next = (self.next * 2).min(self.max);
        wait
    }

    /// Back to the first wait (a try worked).
    pub fn reset(&mut self) {
        self.next = self.first;
    }
}

/// Items (each with an id) that could not be written yet, oldest first, at most `cap`
/// before whoever keeps them refuses new work; with the last error, and whether a task is
/// trying to write them.
pub struct Unwritten<T> {
    cap: usize,
    inner: Mutex<Queue<T>>,
}

struct Queue<T> {
    items: VecDeque<(String, T)>,
    last_error: String,
    /// Failed tries since the queue was last empty.
    tries: u64,
    retrying: bool,
}

impl<T: Clone> Unwritten<T> {
    /// An empty queue that is full at `cap` items.
    pub fn new(cap: usize) -> Unwritten<T> {
        Unwritten {
            cap,
            inner: Mutex::new(Queue {
                items: VecDeque::new(),
                last_error: String::new(),
                tries: 0,
                retrying: false,
            }),
        }
    }

    /// Items kept now.
    pub fn len(&self) -> usize {
        lock(&self.inner).items.len()
    }

    /// Whether nothing is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether `cap` items are kept (or more: items already under way are kept past it).
    pub fn is_full(&self) -> bool {
        self.len() >= self.cap
    }

    /// The ids of the items kept, oldest first.
    pub fn ids(&self) -> Vec<String> {
        lock(&self.inner)
            .items
            .iter()
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// The last error that kept an item (empty before any).
    pub fn last_error(&self) -> String {
        lock(&self.inner).last_error.clone()
    }

    /// Failed tries since the queue was last empty.
    pub fn tries(&self) -> u64 {
        lock(&self.inner).tries
    }

    /// Keeps `item` at the back (with the `error` that refused it, if it was tried);
    /// whether the caller is to start the task that retries (none runs).
    pub fn keep(&self, id: String, item: T, error: Option<String>) -> bool {
        let mut q = lock(&self.inner);
        q.items.push_back((id, item));
        if let Some(e) = error {
            q.last_error = e;
            q.tries += 1;
        }
        !std::mem::replace(&mut q.retrying, true)
    }

    /// The oldest item, to try to write it.
    pub fn front(&self) -> Option<(String, T)> {
        lock(&self.inner).items.front().cloned()
    }

    /// Item `id`, the oldest, was written: it goes.
    pub fn written(&self, id: &str) {
        let mut q = lock(&self.inner);
        if q.items.front().is_some_and(|(i, _)| i == id) {
            q.items.pop_front();
        }
        if q.items.is_empty() {
            q.tries = 0;
        }
    }

    /// A try to write the oldest item failed with `error`.
    pub fn failed(&self, error: String) {
        let mut q = lock(&self.inner);
        q.last_error = error;
        q.tries += 1;
    }

    /// The retrying task stops if nothing is left (it is then no longer running); whether
    /// it stops.
    pub fn stop_if_empty(&self) -> bool {
        let mut q = lock(&self.inner);
        if q.items.is_empty() {
            q.retrying = false;
        }
        !q.retrying
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_throttle_lets_one_through_per_interval_and_counts_the_rest() {
        let t = LogThrottle::new(Duration::from_secs(10));
        let t0 = Instant::now();
        assert_eq!(t.ready_at(t0), Some(0));
        let let_through: Vec<Option<u64>> = (1..=1000)
            .map(|i| t.ready_at(t0 + Duration::from_millis(i * 12)))
            .collect();
        // 12 s of an error every 12 ms: one more line, just past 10 s, saying 833 were
        // held back.
        let lines: Vec<u64> = let_through.iter().flatten().copied().collect();
        assert_eq!(lines, [833]);
        assert_eq!(
            let_through.iter().position(Option::is_some),
            Some(833),
            "the second line comes at 10.008 s"
        );
        assert_eq!(t.ready_at(t0 + Duration::from_secs(30)), Some(166));
        assert_eq!(t.ready_at(t0 + Duration::from_secs(30)), None);
    }

    #[test]
    fn backoff_doubles_to_its_longest_and_resets() {
        let mut b = Backoff::new(RETRY_FIRST, RETRY_MAX);
        let waits: Vec<u128> = (0..9).map(|_| b.next_wait().as_millis()).collect();
        assert_eq!(
            waits,
            [500, 1000, 2000, 4000, 8000, 16000, 30000, 30000, 30000]
        );
        b.reset();
        assert_eq!(b.next_wait(), RETRY_FIRST);
    }

    #[test]
    fn unwritten_items_stay_in_order_until_written_and_one_retrier_runs() {
        let q: Unwritten<u32> = Unwritten::new(2);
        assert!(q.is_empty() && !q.is_full() && q.stop_if_empty());
        assert!(q.keep("a".into(), 1, Some("disk full".into())), "start one");
        assert!(!q.keep("b".into(), 2, None), "one runs already");
        assert!(q.is_full());
        assert!(
            !q.keep("c".into(), 3, None),
            "kept past the cap, not dropped"
        );
        assert_eq!(q.ids(), ["a", "b", "c"]);
        assert_eq!((q.last_error(), q.tries()), ("disk full".to_string(), 1));
        q.failed("locked".into());
        assert_eq!((q.last_error(), q.tries()), ("locked".to_string(), 2));
        assert_eq!(q.front(), Some(("a".to_string(), 1)));
        q.written("b");
        assert_eq!(q.len(), 3, "only the oldest goes");
        q.written("a");
        q.written("b");
        assert!(!q.stop_if_empty());
        q.written("c");
        assert!(q.is_empty() && q.tries() == 0);
        assert!(q.stop_if_empty());
        assert!(
            q.keep("d".into(), 4, None),
            "a new retrier after the last stopped"
        );
    }
}

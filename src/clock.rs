//! Clocks: the one [`Clock`] trait of the crate. Every place that reads or waits for the time
//! (the app, the simulation thread, the bridge's paced replay) goes through one, so tests mock
//! it ([`ManualClock`]) and get the same simulated time, the same trends and the same pixels
//! on every run, without waiting.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A monotonic clock that can also sleep: time since some fixed start.
pub trait Clock: Send + Sync + 'static {
    /// Time since the clock's start.
    fn now(&self) -> Duration;
    /// Whether the clock follows the wall (a mocked clock only moves when told to).
    fn is_real(&self) -> bool;
    /// Blocks until [`Clock::now`] ≥ `t` (returns at once when `t` is past).
    fn sleep_until(&self, t: Duration);
}

/// The wall clock (`Instant`), its start at construction.
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    start: Instant,
}

impl SystemClock {
    /// A clock that starts now.
    pub fn new() -> SystemClock {
        SystemClock { start: Instant::now() }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        SystemClock::new()
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
    fn is_real(&self) -> bool {
        true
    }
    fn sleep_until(&self, t: Duration) {
        let now = self.now();
        if t > now {
            std::thread::sleep(t - now);
        }
    }
}

/// A clock that moves only when advanced or slept on (tests): sleeping jumps to the target
/// time and counts the sleep. Clones share the same time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    inner: Arc<ManualState>,
}

#[derive(Debug, Default)]
struct ManualState {
    nanos: AtomicU64,
    sleeps: AtomicU64,
}

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl ManualClock {
    /// A clock at zero.
    pub fn new() -> ManualClock {
        ManualClock::default()
    }

    /// Moves the clock forward.
    pub fn advance(&self, d: Duration) {
        let n = nanos(d);
        // Saturating: a clock at its end stays there.
        let _ = self
            .inner
            .nanos
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |x| Some(x.saturating_add(n)));
    }

    /// Number of sleeps that moved the time.
    pub fn sleeps(&self) -> u64 {
        self.inner.sleeps.load(Ordering::SeqCst)
    }

    /// The clock as the `Arc<dyn Clock>` the app and the simulation thread take (sharing the
    /// time with this one).
    pub fn shared(&self) -> Arc<dyn Clock> {
        Arc::new(self.clone())
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.inner.nanos.load(Ordering::SeqCst))
    }
    fn is_real(&self) -> bool {
        false
    }
    fn sleep_until(&self, t: Duration) {
        let t = nanos(t);
        if self.inner.nanos.fetch_max(t, Ordering::SeqCst) < t {
            self.inner.sleeps.fetch_add(1, Ordering::SeqCst);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_when_told() {
        let c = ManualClock::new();
        assert_eq!(c.now(), Duration::ZERO);
        c.advance(Duration::from_millis(1500));
        assert_eq!(c.now(), Duration::from_millis(1500));
        assert!(!c.is_real() && SystemClock::new().is_real());
    }

    #[test]
    fn manual_clock_jumps_when_slept_on_and_clones_share_it() {
        let c = ManualClock::new();
        let d = c.clone();
        c.sleep_until(Duration::from_millis(5));
        c.sleep_until(Duration::from_millis(3));
        assert_eq!(d.now(), Duration::from_millis(5));
        assert_eq!(c.sleeps(), 1);
    }
}

//! Time as controllers see it: a [`Clock`] given by the caller, so that a controller with
//! a compute budget (VICS) can run on the wall clock in service and on a recorded clock in
//! a replay, and the [`Deadline`] a budget is measured by. Controllers never read the wall
//! clock themselves.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A monotonic clock: the time elapsed since an origin of the clock's choosing. Only
/// differences of two readings are used (budgets), so the origin does not matter.
pub trait Clock: std::fmt::Debug + Send + Sync {
    /// The current time since the clock's origin.
    fn now(&self) -> Duration;
}

/// The machine's monotonic clock (`std::time::Instant`): the default.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    origin: Instant,
}

impl WallClock {
    /// A wall clock whose origin is now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }

    /// A shared wall clock, as controllers hold it.
    pub fn shared() -> Arc<dyn Clock> {
        Arc::new(Self::new())
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
}

/// A clock that moves only when told to (tests, replays of recorded time). Clones share
/// one time, so a caller can keep one handle and give another to a controller.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    nanos: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock standing at its origin.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the time (saturating at about 584 years).
    pub fn set(&self, t: Duration) {
        let n = u64::try_from(t.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.store(n, Ordering::Relaxed);
    }

    /// Moves the time forward by `dt`.
    pub fn advance(&self, dt: Duration) {
        self.set(self.now().saturating_add(dt));
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::Relaxed))
    }
}

/// A deadline measured from the start of a solve on a clock.
#[derive(Debug, Clone, Copy)]
pub struct Deadline<'a> {
    clock: &'a dyn Clock,
    start: Duration,
    budget: Duration,
}

impl<'a> Deadline<'a> {
    /// A deadline `budget_ms` from now on `clock` (non-finite or negative budgets: none
    /// left).
    pub fn after_ms(clock: &'a dyn Clock, budget_ms: f64) -> Self {
        let budget = if budget_ms.is_finite() && budget_ms > 0.0 {
            Duration::from_secs_f64(budget_ms / 1000.0)
        } else {
            Duration::ZERO
        };
        Self {
            clock,
            start: clock.now(),
            budget,
        }
    }

    fn used(&self) -> Duration {
        self.clock.now().saturating_sub(self.start)
    }

    /// Whether the budget is used up.
    #[inline]
    pub fn expired(&self) -> bool {
        self.used() >= self.budget
    }

    /// Time used so far (s).
    pub fn elapsed_s(&self) -> f64 {
        self.used().as_secs_f64()
    }

    /// Time left (s, 0 when expired).
    pub fn remaining_s(&self) -> f64 {
        self.budget.saturating_sub(self.used()).as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manual_clock_moves_only_when_told_and_clones_share_it() {
        let c = ManualClock::new();
        let handle: Arc<dyn Clock> = Arc::new(c.clone());
        assert_eq!(handle.now(), Duration::ZERO);
        c.advance(Duration::from_millis(30));
        c.advance(Duration::from_millis(20));
        assert_eq!(handle.now(), Duration::from_millis(50));
        c.set(Duration::from_secs(2));
        assert_eq!(handle.now(), Duration::from_secs(2));
        let w = WallClock::new();
        let (a, b) = (w.now(), w.now());
        assert!(b >= a);
    }

    #[test]
    fn a_deadline_runs_on_its_clock() {
        let c = ManualClock::new();
        let d = Deadline::after_ms(&c, 50.0);
        assert!(!d.expired());
        c.advance(Duration::from_millis(49));
        assert!(!d.expired() && (d.remaining_s() - 0.001).abs() < 1e-9);
        c.advance(Duration::from_millis(1));
        assert!(d.expired() && d.remaining_s() == 0.0);
        assert!(Deadline::after_ms(&c, f64::NAN).expired());
    }
}

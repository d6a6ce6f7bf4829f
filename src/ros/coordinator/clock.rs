//! Where the coordinator's logic reads time: a [`Clock`] passed in, so that the same intake,
//! registry, chain and cycle code runs on the system clock in `crossway serve` and on a
//! recording's clock in `crossway replay`.
//!
//! The monotonic side ([`Clock::now`]) drives the cycle trigger, staleness, latencies and
//! compute times; the wall side ([`Clock::wall`]) stamps outgoing messages and is what
//! incoming stamps are compared with. A controller that needs a clock of its own (VICS's
//! solve budget) can take the monotonic side alone.

use std::cell::Cell;
use std::time::{Duration, Instant};

use crate::ros::msgs::Time;

/// A source of monotonic and wall-clock time.
pub trait Clock {
    /// Monotonic time now.
    fn now(&self) -> Instant;
    /// Wall-clock time now (the clock ROS 2 stamps use).
    fn wall(&self) -> Time;
}

/// The host's clocks (`Instant::now`, the system clock).
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }
    fn wall(&self) -> Time {
        Time::now()
    }
}

/// A clock that shows what it was last set to (a recording's clock, tests): time stands
/// still between two [`ManualClock::set_ns`] calls, so compute times read on it are zero.
#[derive(Debug, Clone)]
pub struct ManualClock {
    origin: Instant,
    origin_ns: i64,
    now_ns: Cell<i64>,
}

impl ManualClock {
    /// A clock at `start_ns` (ns since the epoch); its monotonic side starts at an arbitrary
    /// instant and advances exactly as the wall side is set.
    pub fn new(start_ns: i64) -> Self {
        Self {
            origin: Instant::now(),
            origin_ns: start_ns,
            now_ns: Cell::new(start_ns),
        }
    }

    /// Sets the clock to `ns` since the epoch; times before the start read as the start.
    pub fn set_ns(&self, ns: i64) {
        self.now_ns.set(ns.max(self.origin_ns));
    }

    /// Sets the clock to the monotonic instant `at` (from [`Self::instant_at`] or later).
    pub fn set_to(&self, at: Instant) {
        let offset = at.saturating_duration_since(self.origin).as_nanos();
        self.set_ns(self.origin_ns + i64::try_from(offset).unwrap_or(i64::MAX / 2));
    }

    /// The monotonic instant of `ns` since the epoch on this clock.
    pub fn instant_at(&self, ns: i64) -> Instant {
        let offset = u64::try_from(ns - self.origin_ns).unwrap_or(0);
        self.origin + Duration::from_nanos(offset)
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Instant {
        self.instant_at(self.now_ns.get())
    }
    fn wall(&self) -> Time {
        Time::from_nanos(self.now_ns.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_when_set_and_both_sides_agree() {
        let c = ManualClock::new(1_000_000_000);
        let t0 = c.now();
        assert_eq!(c.now(), t0);
        c.set_ns(1_250_000_000);
        assert_eq!(c.now() - t0, Duration::from_millis(250));
        assert_eq!(c.wall(), Time::from_nanos(1_250_000_000));
        c.set_to(t0 + Duration::from_millis(400));
        assert_eq!(c.wall(), Time::from_nanos(1_400_000_000));
        c.set_ns(0);
        assert_eq!(c.now(), t0);
    }
}

//! The budget of one solve, measured on the controller's [`Clock`] (the wall clock by
//! default, a recorded one in a replay: see [`super::Vics::set_clock`]).

use crate::control::clock::Clock;
use std::time::Duration;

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
    use crate::control::clock::ManualClock;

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

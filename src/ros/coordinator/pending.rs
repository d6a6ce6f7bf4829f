//! Statuses waiting for their shadow result.
//!
//! A cycle offered to the shadow controller keeps its status back until the shadow's compute
//! time on the same states is in (or `shadow_wait` has passed), so that one status carries
//! both times; statuses go out in cycle order. Commands never wait for this.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use super::shadow::ShadowResult;
use crate::ros::msgs::CoordinatorStatus;

/// A status waiting for its shadow result.
struct Pending {
    status: CoordinatorStatus,
    since: Instant,
}

/// The statuses held back, oldest first.
#[derive(Default)]
pub(super) struct PendingStatuses {
    queue: VecDeque<Pending>,
}

impl PendingStatuses {
    /// Holds back `status` from `since`.
    pub(super) fn push(&mut self, status: CoordinatorStatus, since: Instant) {
        self.queue.push_back(Pending { status, since });
    }

    /// Completes the status of `r`'s cycle with its shadow time and hands it to `publish`,
    /// after every older status (whose result will not come: it was skipped or lost).
    pub(super) fn complete(&mut self, r: ShadowResult, mut publish: impl FnMut(CoordinatorStatus)) {
        while self.queue.front().is_some_and(|p| p.status.cycle < r.cycle) {
            if let Some(p) = self.queue.pop_front() {
                publish(p.status);
            }
        }
        if self
            .queue
            .front()
            .is_some_and(|p| p.status.cycle == r.cycle)
        {
            if let Some(mut p) = self.queue.pop_front() {
                // On the wire, NaN says "did not run" (see CoordinatorStatus.msg).
                p.status.vics_compute_s = r.compute_s.unwrap_or(f64::NAN);
                publish(p.status);
            }
        }
    }

    /// Hands to `publish`, without a shadow time, every status that waited `wait` at `now`.
    pub(super) fn expire(
        &mut self,
        now: Instant,
        wait: Duration,
        mut publish: impl FnMut(CoordinatorStatus),
    ) {
        while self
            .queue
            .front()
            .is_some_and(|p| now.duration_since(p.since) >= wait)
        {
            if let Some(p) = self.queue.pop_front() {
                publish(p.status);
            }
        }
    }

    /// When the oldest status will have waited `wait`.
    pub(super) fn next_expiry(&self, wait: Duration) -> Option<Instant> {
        self.queue.front().map(|p| p.since + wait)
    }

    /// Hands every status to `publish` (shutdown).
    pub(super) fn drain(&mut self, publish: impl FnMut(CoordinatorStatus)) {
        self.queue.drain(..).map(|p| p.status).for_each(publish);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(cycle: u64) -> CoordinatorStatus {
        CoordinatorStatus {
            cycle,
            vics_compute_s: f64::NAN,
            ..CoordinatorStatus::default()
        }
    }

    #[test]
    fn statuses_wait_for_their_result_in_cycle_order() {
        let t0 = Instant::now();
        let wait = Duration::from_millis(500);
        let mut p = PendingStatuses::default();
        assert_eq!(p.next_expiry(wait), None);
        for c in 0..4 {
            p.push(status(c), t0 + Duration::from_millis(c * 100));
        }
        assert_eq!(p.next_expiry(wait), Some(t0 + wait));
        let mut out = Vec::new();
        // Cycle 0's result never comes; cycle 1's does.
        p.complete(
            ShadowResult {
                cycle: 1,
                compute_s: Some(0.02),
            },
            |s| out.push(s),
        );
        let got: Vec<(u64, bool)> = out
            .iter()
            .map(|s| (s.cycle, s.vics_compute_s.is_nan()))
            .collect();
        assert_eq!(got, vec![(0, true), (1, false)]);
        out.clear();
        // Cycle 2 waited long enough at 0.7 s, cycle 3 not yet.
        p.expire(t0 + Duration::from_millis(700), wait, |s| out.push(s));
        assert_eq!(out.iter().map(|s| s.cycle).collect::<Vec<_>>(), vec![2]);
        assert_eq!(
            p.next_expiry(wait),
            Some(t0 + Duration::from_millis(300) + wait)
        );
        out.clear();
        p.drain(|s| out.push(s));
        assert_eq!(out.iter().map(|s| s.cycle).collect::<Vec<_>>(), vec![3]);
        assert_eq!(p.next_expiry(wait), None);
    }
}

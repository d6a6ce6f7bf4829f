//! The either-or conditions' commitments: when the vehicle with priority is to be past
//! its release point, kept from cycle to cycle.

use super::{Prediction, Problem};
use crate::scenario::dynamics::step_prior;
use crate::scenario::params::ACCEL_MAX_MPS2;

/// The either-or conditions whose switching step is committed ([`Commitments`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Either {
    /// Car following on an approach until the leader has left the shared stretch.
    ApproachRelease,
    /// Stretch exclusion between vehicles of different lanes.
    Exclusion,
    /// A merge into a shared exit lane.
    Merge,
}

/// Committed switching steps of either-or conditions, by (kind, key with priority, key
/// yielding): the absolute step at which the vehicle with priority is to be past its
/// release point. Kept from cycle to cycle so that noise cannot push a commitment later.
pub type Commitments = std::collections::HashMap<(Either, usize, usize), u64>;

/// Margin (m) beyond a release point that the warm start must reach for a new
/// commitment: a commitment made with no slack could slip by a step under noise.
pub const COMMIT_SLACK_M: f64 = 0.2;

impl Problem {
    /// First step `t` in `1..=T` at which the prediction puts vehicle `i` at or past
    /// `s_m` (`T + 1` when it does not get there within the horizon).
    pub(super) fn first_past(&self, pred: &Prediction, i: usize, s_m: f64) -> usize {
        (1..=self.horizon)
            .find(|&t| pred.s_m[self.at(i, t)] >= s_m)
            .unwrap_or(self.horizon + 1)
    }

    /// The step (1..=T, or T + 1 for "not within the horizon") at which vehicle `first`
    /// is to be past `release_m` for the either-or condition `tag` with `second`, which
    /// waits before `entry_m` until then (`None`: no such wait, car following). It is the
    /// first step at which the warm start reaches `release_m + COMMIT_SLACK_M`; when that
    /// is later than the previous cycle's commitment (the first vehicle fell behind, by
    /// noise), the later step is taken only if the waiting vehicle can still stop before
    /// `entry_m` by then at full braking: otherwise the commitment stands. Records it.
    pub(super) fn commit(
        &mut self,
        tag: Either,
        first: usize,
        second: usize,
        release_m: f64,
        entry_m: Option<f64>,
        warm: &Prediction,
    ) -> usize {
        let key = (tag, self.start[first].key, self.start[second].key);
        let warm_t = self.first_past(warm, first, release_m + COMMIT_SLACK_M);
        let t_c = match self.previous.get(&key).copied() {
            Some(prev) => {
                let prev_t = (prev.saturating_sub(self.cycle) as usize).clamp(1, self.horizon);
                let can_wait = entry_m.is_none_or(|e| self.can_wait(second, e, warm_t));
                if warm_t <= prev_t || can_wait {
                    warm_t
                } else {
                    prev_t
                }
            }
            None => warm_t,
        };
        if t_c <= self.horizon {
            self.commitments.insert(key, self.cycle + t_c as u64);
        }
        t_c
    }

    /// Whether vehicle `i`, braking at 5 m/s^2 from now, is still before `entry_m` at
    /// step `t_c - 1` (for `t_c > T`: stops before it).
    pub(super) fn can_wait(&self, i: usize, entry_m: f64, t_c: usize) -> bool {
        let v0 = self.start[i];
        if t_c > self.horizon {
            return v0.s_m + v0.speed_mps * v0.speed_mps / (2.0 * ACCEL_MAX_MPS2) <= entry_m;
        }
        let (mut s, mut v) = (v0.s_m, v0.speed_mps);
        for _ in 1..t_c {
            (s, v) = step_prior(s, v, -ACCEL_MAX_MPS2);
        }
        s <= entry_m
    }
}

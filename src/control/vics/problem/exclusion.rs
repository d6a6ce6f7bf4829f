//! Stretch exclusion between vehicles of different lanes, and merges into a shared exit.

use super::{Either, Prediction, Problem, Ranks, Row, RowTag};
use crate::control::vics::config::{CarFollowing, VicsConfig};
use crate::scenario::lanes::{follow_gap_m, lane_offset_m, SharedLane};
use crate::scenario::{conflict, share_approach, share_exit};

impl Problem {
    /// Exclusion rows for every conflicting pair in different approach lanes, in the order
    /// of `ranks` (a vehicle already inside its stretch goes first whatever its rank).
    ///
    /// "The later vehicle is not in its stretch while the earlier one has not left its own"
    /// is an either-or condition at every step. The warm start fixes its branch: if it has
    /// the earlier vehicle past its stretch at step `t_c`, the rows are "earlier one past at
    /// `t_c`" and "later one still before its stretch at `t_c - 1`" (positions only grow,
    /// so this covers every step before); if not within the horizon, the later one must be
    /// able to stop before its stretch at `T`. Both are linear or convex, and the warm start
    /// (the last plan, shifted) satisfies them, so each cycle keeps the last cycle's
    /// commitments and can only bring `t_c` earlier.
    pub(super) fn add_exclusion(
        &mut self,
        config: &VicsConfig,
        ranks: Ranks<'_>,
        warm: &Prediction,
        cycle: u64,
    ) {
        let Some(ex) = config.exclusion else { return };
        let n = self.start.len();
        for a in 0..n {
            for b in a + 1..n {
                let (ra, rb) = (self.start[a].route, self.start[b].route);
                if share_approach(ra, rb) {
                    continue;
                }
                let Some(c) = conflict(ra, rb) else { continue };
                let Some(first_idx) = self.pair_order(a, b, c, ex.margin_m, ranks) else {
                    continue;
                };
                let clear = [
                    c.stretch_m[0].1 + ex.margin_m,
                    c.stretch_m[1].1 + ex.margin_m,
                ];
                let entry = [
                    c.stretch_m[0].0 - ex.margin_m,
                    c.stretch_m[1].0 - ex.margin_m,
                ];
                let (first, second, fc, se) = if first_idx == a {
                    (a, b, clear[0], entry[1])
                } else {
                    (b, a, clear[1], entry[0])
                };
                if share_exit(ra, rb) {
                    if let Some(cf) = config.car_following {
                        self.add_merge(first, second, se, cf, warm, cycle);
                        continue;
                    }
                }
                let t_c = self.commit(Either::Exclusion, first, second, fc, Some(se), warm);
                self.push_wait_rows(first, second, t_c, fc, se, cycle);
            }
        }
    }

    /// The rows of an either-or condition decided for "`second` waits": `first` is past
    /// `release_m` at `t_c` and `second` still before `entry_m` at `t_c - 1`; when `t_c` is
    /// beyond the horizon, `second` can stop before `entry_m` at `T` instead. False in that
    /// last case.
    fn push_wait_rows(
        &mut self,
        first: usize,
        second: usize,
        t_c: usize,
        release_m: f64,
        entry_m: f64,
        cycle: u64,
    ) -> bool {
        let (kf, ks) = (self.start[first].key, self.start[second].key);
        if t_c > self.horizon {
            self.push_row(
                Row::StopBefore {
                    i: second,
                    t: self.horizon,
                    s_m: entry_m,
                    decel_mps2: self.stop_decel_mps2,
                },
                RowTag::StopBefore,
                ks,
                kf,
                cycle,
                self.horizon,
            );
            return false;
        }
        self.push_row(
            Row::Past {
                i: first,
                t: t_c,
                s_m: release_m,
            },
            RowTag::Past,
            kf,
            ks,
            cycle,
            t_c,
        );
        if t_c > 1 {
            self.push_row(
                Row::Before {
                    i: second,
                    t: t_c - 1,
                    s_m: entry_m,
                },
                RowTag::Before,
                ks,
                kf,
                cycle,
                t_c - 1,
            );
        }
        true
    }

    /// A merge (same exit, different entrances) in the priority order: the two share the
    /// exit lane, so rather than wait until `first` has left the whole merge stretch (which
    /// ends where it leaves the scene), `second` may enter its stretch once `first` is far
    /// enough ahead that `second` at the entry would already be a following gap behind, and
    /// from then on follows it in exit-lane coordinates (`u = s - s_merge`). The warm start
    /// says when `first` gets that far (`t_c`), as for [`Problem::add_exclusion`].
    pub(super) fn add_merge(
        &mut self,
        first: usize,
        second: usize,
        entry_s_m: f64,
        cf: CarFollowing,
        warm: &Prediction,
        cycle: u64,
    ) {
        let (rf, rs) = (self.start[first].route, self.start[second].route);
        let (kf, ks) = (self.start[first].key, self.start[second].key);
        let (of, os) = (
            lane_offset_m(rf, SharedLane::Exit),
            lane_offset_m(rs, SharedLane::Exit),
        );
        let base = follow_gap_m(rf, rs) + cf.standstill_gap_m;
        let release = of + (entry_s_m - os) + base;
        let t_c = self.commit(Either::Merge, first, second, release, Some(entry_s_m), warm);
        if !self.push_wait_rows(first, second, t_c, release, entry_s_m, cycle) {
            return;
        }
        for t in t_c..=self.horizon {
            self.push_row(
                Row::Follow {
                    lead: first,
                    follow: second,
                    t,
                    base_gap_m: base,
                    headway_s: cf.headway_s,
                    lead_offset_m: of,
                    follow_offset_m: os,
                },
                RowTag::MergeFollow,
                ks,
                kf,
                cycle,
                t,
            );
        }
        self.push_follow_stop(
            first,
            second,
            base,
            (of, os),
            warm,
            RowTag::MergeFollowStop,
            cycle,
        );
    }
}

//! Car-following rows on a shared approach lane, and the terminal following row.

use super::{Either, Prediction, Problem, Row, RowTag};
use crate::control::vics::config::VicsConfig;
use crate::scenario::lanes::follow_gap_m;
use crate::scenario::params::ACCEL_MAX_MPS2;
use crate::scenario::{conflict, share_approach};

impl Problem {
    /// Car-following rows for every pair sharing an approach lane (same route included).
    /// For different routes the gap is needed only until the leader has left the stretch
    /// where the two can touch (`release`); the warm start says when (`t_r`): the rows hold
    /// for `t < t_r` and the leader is held to be past `release` at `t_r`.
    pub(super) fn add_car_following(&mut self, config: &VicsConfig, warm: &Prediction, cycle: u64) {
        let Some(cf) = config.car_following else {
            return;
        };
        let margin = config.exclusion.map_or(0.0, |e| e.margin_m);
        let n = self.start.len();
        for a in 0..n {
            for b in a + 1..n {
                let (ra, rb) = (self.start[a].route, self.start[b].route);
                if !share_approach(ra, rb) {
                    continue;
                }
                let (lead, follow) = if self.start[a].s_m >= self.start[b].s_m {
                    (a, b)
                } else {
                    (b, a)
                };
                let (rl, rf) = (self.start[lead].route, self.start[follow].route);
                let release = if rl == rf {
                    f64::INFINITY
                } else {
                    match conflict(rl, rf) {
                        Some(c) => c.stretch_m[0].1 + margin,
                        None => continue,
                    }
                };
                let (l0, f0) = (self.start[lead], self.start[follow]);
                if l0.s_m >= release {
                    continue;
                }
                let t_r = self.commit(Either::ApproachRelease, lead, follow, release, None, warm);
                let base = follow_gap_m(rl, rf) + cf.standstill_gap_m;
                // A gap already shorter than required (spawned vehicles, noise) is restored
                // over the horizon rather than at once: the requirement starts at the
                // current gap and reaches its full value at t = T.
                let shortfall = (base + cf.headway_s * f0.speed_mps - (l0.s_m - f0.s_m)).max(0.0);
                for t in 1..t_r.min(self.horizon + 1) {
                    let relax = shortfall * (1.0 - t as f64 / self.horizon as f64);
                    self.push_row(
                        Row::Follow {
                            lead,
                            follow,
                            t,
                            base_gap_m: base - relax,
                            headway_s: cf.headway_s,
                            lead_offset_m: 0.0,
                            follow_offset_m: 0.0,
                        },
                        RowTag::ApproachFollow,
                        f0.key,
                        l0.key,
                        cycle,
                        t,
                    );
                }
                if t_r > self.horizon {
                    self.push_follow_stop(
                        lead,
                        follow,
                        base,
                        (0.0, 0.0),
                        warm,
                        RowTag::ApproachFollowStop,
                        cycle,
                    );
                } else {
                    self.push_row(
                        Row::Past {
                            i: lead,
                            t: t_r,
                            s_m: release,
                        },
                        RowTag::ApproachRelease,
                        l0.key,
                        f0.key,
                        cycle,
                        t_r,
                    );
                }
            }
        }
    }

    /// The terminal following row of a pair whose gap rows reach `T`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn push_follow_stop(
        &mut self,
        lead: usize,
        follow: usize,
        base_gap_m: f64,
        offsets: (f64, f64),
        warm: &Prediction,
        tag: RowTag,
        cycle: u64,
    ) {
        let t = self.horizon;
        let v_lead = warm.v_mps[self.at(lead, t)].max(0.0);
        self.push_row(
            Row::FollowStop {
                lead,
                follow,
                t,
                base_gap_m,
                lead_stop_m: v_lead * v_lead / (2.0 * ACCEL_MAX_MPS2),
                decel_mps2: self.stop_decel_mps2,
                lead_offset_m: offsets.0,
                follow_offset_m: offsets.1,
            },
            tag,
            self.start[follow].key,
            self.start[lead].key,
            cycle,
            t,
        );
    }
}

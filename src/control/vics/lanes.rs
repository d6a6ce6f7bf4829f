//! Gaps for car following in a shared lane, derived from the geometry (like the conflict
//! table, never typed in): for two routes sharing their approach lane or their exit lane,
//! the largest lead of one vehicle over the other, in lane coordinates, at which their
//! bodies can still overlap. A follower that stays at least this far behind its leader
//! cannot touch it, wherever the two are on their routes.
//!
//! Lane coordinates: on a shared approach, `u = s` (both routes start at the same point);
//! on a shared exit, `u = s - s_merge` (the distance past the merge point, the box exit).

use crate::scenario::body::bodies_overlap;
use crate::scenario::params::VEHICLE_LENGTH_M;
use crate::scenario::{conflict, share_approach, share_exit, Route};
use std::sync::OnceLock;

/// Sampling step of the search (m).
const SAMPLE_M: f64 = 0.05;

/// Which lane two routes share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SharedLane {
    /// Same entrance: the approach lane.
    Approach,
    /// Same exit (different entrances): the exit lane.
    Exit,
}

/// The lane two distinct routes share, if any (the same route shares both).
pub fn shared_lane(a: Route, b: Route) -> Option<SharedLane> {
    if share_approach(a, b) {
        Some(SharedLane::Approach)
    } else if share_exit(a, b) {
        Some(SharedLane::Exit)
    } else {
        None
    }
}

/// Offset of the lane coordinate on route `r` for a lane shared as `lane`.
pub fn lane_offset_m(r: Route, lane: SharedLane) -> f64 {
    match lane {
        SharedLane::Approach => 0.0,
        SharedLane::Exit => r.box_exit_s_m(),
    }
}

/// Least lead (m, lane coordinates) of a vehicle on `lead` over one on `follow` that rules
/// out any overlap of their bodies; at least the body length. The body length for routes
/// that share no lane.
pub fn follow_gap_m(lead: Route, follow: Route) -> f64 {
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    TABLE.get_or_init(build)[lead.index() * 12 + follow.index()]
}

fn build() -> Vec<f64> {
    let mut table = vec![VEHICLE_LENGTH_M; 144];
    for r in Route::ALL {
        table[r.index() * 13] = same_route_gap_m(r);
    }
    for lead in Route::ALL {
        for follow in Route::ALL {
            if lead == follow {
                continue;
            }
            let (Some(lane), Some(c)) = (shared_lane(lead, follow), conflict(lead, follow)) else {
                continue;
            };
            let (ol, of) = (lane_offset_m(lead, lane), lane_offset_m(follow, lane));
            let (l_lo, l_hi) = c.stretch_m[0];
            let (f_lo, f_hi) = c.stretch_m[1];
            let f_poses: Vec<(f64, _)> = samples(f_lo, f_hi).map(|s| (s, follow.pose(s))).collect();
            let mut worst = VEHICLE_LENGTH_M;
            for sl in samples(l_lo, l_hi) {
                let pl = lead.pose(sl);
                for (sf, pf) in &f_poses {
                    let lead_by = (sl - ol) - (sf - of);
                    if lead_by > worst && bodies_overlap(&pl, pf) {
                        worst = lead_by;
                    }
                }
            }
            // One sampling step of each route on top, as the conflict table does.
            table[lead.index() * 12 + follow.index()] = worst + 2.0 * SAMPLE_M;
        }
    }
    table
}

/// Same route: on a turn the chord between two centres is shorter than the arc, so more
/// than a body length may be needed. Bodies whose arc positions differ by more than two
/// body lengths cannot touch, so only such configurations are sampled.
fn same_route_gap_m(r: Route) -> f64 {
    let mut worst = VEHICLE_LENGTH_M;
    for sl in samples(0.0, r.passed_s_m()) {
        let pl = r.pose(sl);
        for sf in samples((sl - 2.0 * VEHICLE_LENGTH_M).max(0.0), sl) {
            let lead_by = sl - sf;
            if lead_by > worst && bodies_overlap(&pl, &r.pose(sf)) {
                worst = lead_by;
            }
        }
    }
    worst + 2.0 * SAMPLE_M
}

fn samples(lo: f64, hi: f64) -> impl Iterator<Item = f64> {
    let n = ((hi - lo) / SAMPLE_M).ceil().max(0.0) as usize;
    (0..=n).map(move |k| (lo + k as f64 * SAMPLE_M).min(hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn gaps_rule_out_every_sampled_overlap() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut checked = 0;
        for lead in Route::ALL {
            for follow in Route::ALL {
                let Some(lane) = shared_lane(lead, follow) else {
                    continue;
                };
                let gap = follow_gap_m(lead, follow);
                assert!(
                    (VEHICLE_LENGTH_M..2.0 * VEHICLE_LENGTH_M).contains(&gap),
                    "{lead}-{follow}: {gap}"
                );
                let (ol, of) = (lane_offset_m(lead, lane), lane_offset_m(follow, lane));
                for _ in 0..20_000 {
                    let sl = rng.random_range(0.0..lead.passed_s_m());
                    let sf = rng.random_range(0.0..follow.passed_s_m());
                    if (sl - ol) - (sf - of) >= gap {
                        checked += 1;
                        assert!(
                            !bodies_overlap(&lead.pose(sl), &follow.pose(sf)),
                            "{lead} at {sl} leads {follow} at {sf} by the gap {gap} yet they overlap"
                        );
                    }
                }
            }
        }
        assert!(
            checked > 10_000,
            "too few configurations checked: {checked}"
        );
    }

    #[test]
    fn turns_and_merges_need_more_than_a_body_length() {
        // On a turn the chord is shorter than the arc; where paths part or join, a turning
        // body's corner reaches beyond a straight body's bumper.
        for (a, b) in [
            (Route::DL, Route::DL),
            (Route::DR, Route::DU),
            (Route::DL, Route::RL),
        ] {
            let gap = follow_gap_m(a, b);
            assert!(gap > VEHICLE_LENGTH_M + 0.1, "{a} leads {b}: {gap}");
        }
        // A straight route: exactly a body length plus the sampling allowance.
        assert!((follow_gap_m(Route::DU, Route::DU) - VEHICLE_LENGTH_M).abs() < 0.11);
    }
}

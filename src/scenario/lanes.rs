//! Shared lanes: which vehicles share an approach lane or an exit lane, who is ahead of
//! whom in a lane, and the gap between their bodies. One home for every user (`fcfs`,
//! `vics`, car-following drivers), derived from the geometry like the conflict table,
//! never typed in.
//!
//! Two routes of one entrance share the approach lane (a route shares it with itself);
//! two routes of one exit and different entrances share the exit lane. Along a shared lane
//! a common *lane coordinate* `u` orders the vehicles: `u = s` on an approach (every route
//! of an entrance starts at the same point), `u = s - box_exit_s` on an exit (the distance
//! past the merge point).
//!
//! # API
//! - [`shared_lane`]`(a, b) -> Option<SharedLane>`: the lane two routes share
//!   ([`SharedLane::Approach`] wins when both would apply, i.e. for the same route).
//! - [`lane_offset_m`]`(route, lane)` and [`lane_position_m`]`(route, s_m, lane)`: the lane
//!   coordinate `u = s - offset` of a position.
//! - [`follow_gap_m`]`(lead, follow) -> f64`: the least lead `u_lead - u_follow` (m) at which
//!   a vehicle on `lead` and one on `follow` cannot overlap wherever they are on their
//!   routes; at least the body length, and the body length for routes sharing no lane.
//! - [`lead_by_m`]`(lead, follow) -> Option<(SharedLane, f64)>`: the lead of one
//!   [`LanePlace`] over another in their shared lane (negative: it is behind).
//! - [`in_contact`]`(lead, follow) -> Option<SharedLane>`: whether a follower has to keep
//!   its gap to a leader (they share a lane, the leader is ahead, and their bodies can still
//!   meet: on an approach until the leader has left the stretch where the two routes can
//!   touch, on an exit once the follower has reached the stretch where it merges).
//! - [`nearest_ahead_on_approach`]`(me, others)`: the vehicle directly ahead on the
//!   approach lane, touching or not (the insertion rule's "vehicle ahead").
//! - [`LaneLeaders`]: for any number of vehicles on any routes (several per route
//!   included), each vehicle's [`Leader`]: the vehicle ahead in its lane that it is closest
//!   to, the lead and the gap `lead_by - follow_gap` (m) it can still close before the
//!   bodies can touch. Built in `O(n log n)` plus the vehicles sharing a lane; buffers are
//!   reused, so a driver can rebuild it every step.
//!
//! ```
//! use crossway::scenario::lanes::{LaneLeaders, LanePlace};
//! use crossway::scenario::Route;
//! let places = [
//!     LanePlace { route: Route::DU, s_m: 30.0 },
//!     LanePlace { route: Route::DL, s_m: 20.0 },
//!     LanePlace { route: Route::RL, s_m: 25.0 },
//! ];
//! let mut leaders = LaneLeaders::default();
//! leaders.build(&places);
//! let l = leaders.leader(1).expect("DL follows DU on the south approach");
//! assert_eq!(l.index, 0);
//! assert!((l.lead_by_m - 10.0).abs() < 1e-9 && l.gap_m < 10.0 - 4.7 + 1e-9);
//! assert!(leaders.leader(0).is_none() && leaders.leader(2).is_none());
//! ```

use super::body::bodies_overlap;
use super::conflicts::{conflict, share_approach, share_exit};
use super::params::VEHICLE_LENGTH_M;
use super::route::{Arm, Route};
use std::sync::OnceLock;

/// Sampling step of the gap search (m).
const SAMPLE_M: f64 = 0.05;

/// Which lane two routes share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SharedLane {
    /// Same entrance: the approach lane, lane coordinate `u = s`.
    Approach,
    /// Same exit, different entrances: the exit lane, `u = s - box_exit_s`.
    Exit,
}

/// The lane two routes share, if any (the same route shares its approach lane).
pub fn shared_lane(a: Route, b: Route) -> Option<SharedLane> {
    if share_approach(a, b) {
        Some(SharedLane::Approach)
    } else if share_exit(a, b) {
        Some(SharedLane::Exit)
    } else {
        None
    }
}

/// Offset of the lane coordinate on `route` in `lane`: `u = s - offset` (m).
pub fn lane_offset_m(route: Route, lane: SharedLane) -> f64 {
    match lane {
        SharedLane::Approach => 0.0,
        SharedLane::Exit => route.box_exit_s_m(),
    }
}

/// Lane coordinate `u` (m) of arc length `s_m` on `route` in `lane`.
pub fn lane_position_m(route: Route, s_m: f64, lane: SharedLane) -> f64 {
    s_m - lane_offset_m(route, lane)
}

/// Least lead (m, lane coordinates) of a vehicle on `lead` over one on `follow` that rules
/// out any overlap of their bodies; at least the body length. The body length for routes
/// that share no lane.
pub fn follow_gap_m(lead: Route, follow: Route) -> f64 {
    gap_table().gap_m[lead.index() * 12 + follow.index()]
}

/// Largest [`follow_gap_m`] over all pairs (m).
pub fn max_follow_gap_m() -> f64 {
    gap_table().max_m
}

/// Where a vehicle is: its route and arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanePlace {
    /// Route followed.
    pub route: Route,
    /// Arc length along the route (m).
    pub s_m: f64,
}

/// The lead (m) of `lead` over `follow` in the lane they share, and which lane; `None`
/// when they share none. Negative when `lead` is in fact behind.
pub fn lead_by_m(lead: LanePlace, follow: LanePlace) -> Option<(SharedLane, f64)> {
    let lane = shared_lane(lead.route, follow.route)?;
    let by = lane_position_m(lead.route, lead.s_m, lane)
        - lane_position_m(follow.route, follow.s_m, lane);
    Some((lane, by))
}

/// The nearest of `others` strictly ahead of `me` on its approach lane: a vehicle of the
/// same entrance (any route) with a larger arc length, the first of equals; by position in
/// `others`, with its place. Whether the two can still touch does not matter here (that is
/// [`in_contact`]): this is the "vehicle ahead" of the insertion rule, which open traffic
/// and the drivers' desired-speed estimate both look at.
pub fn nearest_ahead_on_approach(
    me: LanePlace,
    others: impl IntoIterator<Item = LanePlace>,
) -> Option<(usize, LanePlace)> {
    others
        .into_iter()
        .enumerate()
        .filter(|(_, o)| share_approach(me.route, o.route) && o.s_m > me.s_m)
        .min_by(|a, b| a.1.s_m.total_cmp(&b.1.s_m))
}

/// Whether a vehicle at `follow` has to keep its gap to one at `lead` (see the module doc):
/// the lane they share when `lead` is ahead (`u_lead >= u_follow`) and their bodies can
/// still meet, `None` otherwise.
pub fn in_contact(lead: LanePlace, follow: LanePlace) -> Option<SharedLane> {
    let (lane, by) = lead_by_m(lead, follow)?;
    if by < 0.0 {
        return None;
    }
    if lead.route == follow.route {
        return Some(lane);
    }
    // Seen from the leader: stretch 0 is the leader's, stretch 1 the follower's.
    let c = conflict(lead.route, follow.route)?;
    let meets = match lane {
        SharedLane::Approach => lead.s_m <= c.stretch_m[0].1,
        SharedLane::Exit => follow.s_m >= c.stretch_m[1].0 && lead.s_m <= c.stretch_m[0].1,
    };
    meets.then_some(lane)
}

/// The vehicle ahead of another in its lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    /// Index of the leader among the places given to [`LaneLeaders::build`].
    pub index: usize,
    /// The lane the two share.
    pub lane: SharedLane,
    /// Lead of the leader in lane coordinates (m, >= 0).
    pub lead_by_m: f64,
    /// Gap the follower can still close before the bodies can touch:
    /// `lead_by_m - follow_gap_m(leader, follower)` (m; negative when already too close).
    pub gap_m: f64,
}

/// Each vehicle's leader in its lane, for any number of vehicles (buffers kept between
/// builds). Ties in the lane coordinate go to the lower index as the one ahead.
#[derive(Debug, Clone, Default)]
pub struct LaneLeaders {
    /// Per approach lane (by entrance), then per exit lane (by exit): indices sorted by
    /// lane coordinate, furthest along first.
    lanes: [Vec<usize>; 8],
    places: Vec<LanePlace>,
    leaders: Vec<Option<Leader>>,
}

fn arm_index(a: Arm) -> usize {
    match a {
        Arm::D => 0,
        Arm::U => 1,
        Arm::L => 2,
        Arm::R => 3,
    }
}

impl LaneLeaders {
    /// Finds the leader of every vehicle of `places` (any order, any routes).
    pub fn build(&mut self, places: &[LanePlace]) {
        self.places.clear();
        self.places.extend_from_slice(places);
        for lane in &mut self.lanes {
            lane.clear();
        }
        for (i, p) in places.iter().enumerate() {
            self.lanes[arm_index(p.route.entrance())].push(i);
            self.lanes[4 + arm_index(p.route.exit())].push(i);
        }
        for (k, lane) in self.lanes.iter_mut().enumerate() {
            let kind = if k < 4 {
                SharedLane::Approach
            } else {
                SharedLane::Exit
            };
            let u = |i: usize| lane_position_m(places[i].route, places[i].s_m, kind);
            lane.sort_by(|&a, &b| u(b).total_cmp(&u(a)).then(a.cmp(&b)));
        }
        self.leaders.clear();
        self.leaders.resize(places.len(), None);
        let reach_m = max_follow_gap_m();
        for k in 0..8 {
            let lane = &self.lanes[k];
            for (pos, &i) in lane.iter().enumerate() {
                let follow = places[i];
                let mut best = self.leaders[i];
                // Walk ahead from the nearest; a leader further than the best gap plus the
                // largest follow gap cannot be closer.
                for &j in lane[..pos].iter().rev() {
                    let lead = places[j];
                    let Some((shared, by)) = lead_by_m(lead, follow) else {
                        continue;
                    };
                    // The exit list also holds same-route pairs, found on the approach.
                    if (k < 4) != (shared == SharedLane::Approach) {
                        continue;
                    }
                    if best.is_some_and(|b| by > b.gap_m + reach_m) {
                        break;
                    }
                    if in_contact(lead, follow).is_none() {
                        continue;
                    }
                    let gap_m = by - follow_gap_m(lead.route, follow.route);
                    if best.is_none_or(|b| gap_m < b.gap_m) {
                        best = Some(Leader {
                            index: j,
                            lane: shared,
                            lead_by_m: by,
                            gap_m,
                        });
                    }
                }
                self.leaders[i] = best;
            }
        }
    }

    /// The leader of vehicle `i` (index into the last build's places), if any.
    pub fn leader(&self, i: usize) -> Option<Leader> {
        self.leaders.get(i).copied().flatten()
    }

    /// Every vehicle's leader, in the order of the last build's places.
    pub fn leaders(&self) -> &[Option<Leader>] {
        &self.leaders
    }

    /// Indices of the vehicles in the approach lane of `entrance`, furthest along first.
    pub fn approach_queue(&self, entrance: Arm) -> &[usize] {
        &self.lanes[arm_index(entrance)]
    }
}

/// The derived gaps, by `lead * 12 + follow`, and their largest value.
struct GapTable {
    gap_m: Vec<f64>,
    max_m: f64,
}

fn gap_table() -> &'static GapTable {
    static TABLE: OnceLock<GapTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        let gap_m = build_gaps();
        let max_m = gap_m.iter().copied().fold(VEHICLE_LENGTH_M, f64::max);
        GapTable { gap_m, max_m }
    })
}

fn build_gaps() -> Vec<f64> {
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
#[path = "lanes_tests.rs"]
mod tests;

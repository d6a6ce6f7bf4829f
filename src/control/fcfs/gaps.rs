//! Car-following gaps derived from the geometry. Two routes of one entrance share the
//! approach lane, two routes of one exit share the exit lane; along that lane a common
//! coordinate orders them (arc length `s` for one entrance, `s` minus the box exit for one
//! exit). The gap is the least lead in that coordinate that keeps a follower's body clear
//! of its leader's wherever the follower is (for one exit: anywhere on its conflict
//! stretch, where it may meet the leader while merging).

use crate::scenario::body::bodies_overlap;
use crate::scenario::params::{APPROACH_M, VEHICLE_LENGTH_M};
use crate::scenario::{conflict, share_approach, share_exit, Route};
use std::sync::OnceLock;

/// Sampling step of the follower's position (m).
const FOLLOWER_STEP_M: f64 = 0.1;
/// Sampling step of the leader's lead over the follower (m).
const LEAD_STEP_M: f64 = 0.02;
/// Largest lead examined (m); beyond it no two bodies on one lane can meet.
const LEAD_MAX_M: f64 = 4.0 * VEHICLE_LENGTH_M;
/// Before this arc length both routes of one entrance run on the same straight lane, where
/// the least gap is the body length.
const STRAIGHT_UNTIL_M: f64 = APPROACH_M - 1.0;

/// Whether two routes share a lane and which: the approach lane (same entrance, includes
/// the same route twice) or only the exit lane (same exit, different entrances).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SharedLane {
    /// Same entrance: the common coordinate is `s`.
    Approach,
    /// Same exit, different entrances: the common coordinate is `s - box_exit_s`.
    Exit,
}

/// Which lane two routes share, if any.
pub fn shared_lane(a: Route, b: Route) -> Option<SharedLane> {
    if share_approach(a, b) {
        Some(SharedLane::Approach)
    } else if share_exit(a, b) {
        Some(SharedLane::Exit)
    } else {
        None
    }
}

/// Offset that maps the route's `s` to the lane coordinate of `lane` (subtract it).
pub fn lane_origin_m(route: Route, lane: SharedLane) -> f64 {
    match lane {
        SharedLane::Approach => 0.0,
        SharedLane::Exit => route.box_exit_s_m(),
    }
}

/// Least lead in the shared lane's coordinate (m) beyond which a follower on `follower`
/// and a leader on `leader` never overlap (see the module doc). `None` for routes that
/// share no lane.
pub fn follow_gap_m(follower: Route, leader: Route) -> Option<f64> {
    static TABLE: OnceLock<[[f64; 12]; 12]> = OnceLock::new();
    shared_lane(follower, leader)?;
    let t = TABLE.get_or_init(|| {
        let mut t = [[0.0; 12]; 12];
        for f in Route::ALL {
            for l in Route::ALL {
                if let Some(lane) = shared_lane(f, l) {
                    t[f.index()][l.index()] = derive_gap_m(f, l, lane);
                }
            }
        }
        t
    });
    Some(t[follower.index()][leader.index()])
}

fn derive_gap_m(follower: Route, leader: Route, lane: SharedLane) -> f64 {
    let (from, mut worst) = match lane {
        SharedLane::Approach => (STRAIGHT_UNTIL_M, VEHICLE_LENGTH_M),
        SharedLane::Exit => (
            conflict(follower, leader).map_or(follower.box_entry_s_m(), |c| c.stretch_m[0].0),
            0.0,
        ),
    };
    let (of, ol) = (lane_origin_m(follower, lane), lane_origin_m(leader, lane));
    let n = ((follower.passed_s_m() - from) / FOLLOWER_STEP_M).ceil() as usize;
    let m = (LEAD_MAX_M / LEAD_STEP_M) as usize;
    for i in 0..=n {
        let sf = (from + i as f64 * FOLLOWER_STEP_M).min(follower.passed_s_m());
        let pf = follower.pose(sf);
        for j in 0..=m {
            let lead = j as f64 * LEAD_STEP_M;
            let sl = sf - of + ol + lead;
            if sl > leader.passed_s_m() {
                break;
            }
            if lead > worst && sl >= 0.0 && bodies_overlap(&pf, &leader.pose(sl)) {
                worst = lead;
            }
        }
    }
    worst + LEAD_STEP_M
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_keep_bodies_apart() {
        let mut exits = 0;
        for f in Route::ALL {
            for l in Route::ALL {
                let Some(g) = follow_gap_m(f, l) else {
                    continue;
                };
                let lane = shared_lane(f, l).unwrap();
                let (of, ol) = (lane_origin_m(f, lane), lane_origin_m(l, lane));
                let from = match lane {
                    SharedLane::Approach => {
                        assert!(
                            (VEHICLE_LENGTH_M..2.0 * VEHICLE_LENGTH_M).contains(&g),
                            "{f}-{l}: {g}"
                        );
                        0.0
                    }
                    SharedLane::Exit => {
                        exits += 1;
                        // Merging bodies need more than a body length before they are in line.
                        assert!(
                            (VEHICLE_LENGTH_M..3.0 * VEHICLE_LENGTH_M).contains(&g),
                            "{f}-{l}: {g}"
                        );
                        conflict(f, l).unwrap().stretch_m[0].0
                    }
                };
                let mut sf = from;
                while sf < f.passed_s_m() {
                    for extra in [0.0, 0.37, 1.1, 2.9] {
                        let sl = sf - of + ol + g + extra;
                        if (0.0..l.passed_s_m()).contains(&sl) {
                            assert!(!bodies_overlap(&f.pose(sf), &l.pose(sl)), "{f}-{l} {sf}");
                        }
                    }
                    sf += 0.05;
                }
            }
        }
        assert_eq!(exits, 24, "12 merging pairs, both ways");
        assert!(follow_gap_m(Route::DL, Route::LU).is_none());
        assert_eq!(shared_lane(Route::DL, Route::RL), Some(SharedLane::Exit));
    }
}

//! What the supervisor needs to know about two routes, seen from a follower on one and a
//! leader on the other: where the follower's body can start to meet the leader's, where the
//! leader's stops being able to, and, for routes sharing a lane, the gap that rules out any
//! contact. Derived from the conflict table and the lane gaps (never typed in).

use crate::scenario::lanes::{follow_gap_m, lane_offset_m, shared_lane};
use crate::scenario::{conflict, Route};
use std::sync::OnceLock;

/// Car following in a shared lane (lane coordinate `u = s - offset`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneGap {
    /// Lane offset of the follower's route (m).
    pub follower_offset_m: f64,
    /// Lane offset of the leader's route (m).
    pub leader_offset_m: f64,
    /// Least lead in lane coordinates that rules out contact anywhere (m).
    pub gap_m: f64,
}

/// A follower route against a leader route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeometry {
    /// Start of the follower's stretch: at or before it the bodies cannot meet (m; minus
    /// infinity when the stretch starts at the route's start).
    pub follower_lo_m: f64,
    /// End of the leader's stretch: beyond it the bodies cannot meet (m; infinity when the
    /// stretch runs to where the leader leaves the scene, since its body is still checked
    /// at the position it reaches in the step it passes).
    pub leader_hi_m: f64,
    /// Lane following, when the routes share a lane (approach, exit, or the whole route).
    pub lane: Option<LaneGap>,
}

/// The geometry of a follower on `follower` behind a leader on `leader`; `None` when the
/// bodies can never meet.
pub fn pair_geometry(follower: Route, leader: Route) -> Option<&'static PairGeometry> {
    geometry_table()[follower.index() * 12 + leader.index()].as_ref()
}

/// The geometry of every (follower, leader) pair of routes, at `12 * follower + leader`
/// (route indices): [`pair_geometry`] for loops over many pairs, which fetch it once.
pub fn geometry_table() -> &'static [Option<PairGeometry>] {
    static TABLE: OnceLock<Vec<Option<PairGeometry>>> = OnceLock::new();
    TABLE.get_or_init(build)
}

fn build() -> Vec<Option<PairGeometry>> {
    let mut table = Vec::with_capacity(144);
    for f in Route::ALL {
        for l in Route::ALL {
            table.push(derive(f, l));
        }
    }
    table
}

fn derive(follower: Route, leader: Route) -> Option<PairGeometry> {
    if follower == leader {
        // One route: following all along it.
        return Some(PairGeometry {
            follower_lo_m: f64::NEG_INFINITY,
            leader_hi_m: f64::INFINITY,
            lane: Some(LaneGap {
                follower_offset_m: 0.0,
                leader_offset_m: 0.0,
                gap_m: follow_gap_m(leader, follower),
            }),
        });
    }
    let c = conflict(follower, leader)?;
    let lane = shared_lane(follower, leader).map(|lane| LaneGap {
        follower_offset_m: lane_offset_m(follower, lane),
        leader_offset_m: lane_offset_m(leader, lane),
        gap_m: follow_gap_m(leader, follower),
    });
    // A stretch that starts where the route starts (a shared approach lane) cannot be
    // stopped before: the follower's only way to keep clear is the lane gap.
    let lo = c.stretch_m[0].0;
    let hi = c.stretch_m[1].1;
    Some(PairGeometry {
        follower_lo_m: if lo <= 0.0 { f64::NEG_INFINITY } else { lo },
        leader_hi_m: if hi >= leader.passed_s_m() - 1e-9 {
            f64::INFINITY
        } else {
            hi
        },
        lane,
    })
}

/// A follower (scene index) and its leader, with their geometry.
#[derive(Debug, Clone, Copy)]
pub struct OrderedPair {
    /// Scene index of the follower.
    pub follower: usize,
    /// Scene index of the leader.
    pub leader: usize,
    /// Geometry of the follower's route against the leader's.
    pub geometry: &'static PairGeometry,
    /// Whether the follower's state keeps its bound behind the leader by braking (the
    /// state has the property for this pair, `order::keeps_by_braking`).
    pub follower_keeps: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::body::bodies_overlap;
    use rand::{Rng, SeedableRng};

    /// The geometry's promise: a follower at or before its stretch start, or a lane gap
    /// behind, or a leader past its stretch end, never touches.
    #[test]
    fn positions_the_geometry_allows_never_touch() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut allowed = 0;
        for f in Route::ALL {
            for l in Route::ALL {
                for _ in 0..3000 {
                    let sf = rng.random_range(0.0..f.passed_s_m());
                    let sl = rng.random_range(0.0..l.passed_s_m());
                    if f == l && (sf - sl).abs() < 1e-9 {
                        continue;
                    }
                    let ok = match pair_geometry(f, l) {
                        None => true,
                        Some(g) => {
                            sf <= g.follower_lo_m
                                || sl > g.leader_hi_m
                                || g.lane.is_some_and(|lane| {
                                    (sl - lane.leader_offset_m) - (sf - lane.follower_offset_m)
                                        >= lane.gap_m
                                })
                        }
                    };
                    if ok {
                        allowed += 1;
                        assert!(
                            !bodies_overlap(&f.pose(sf), &l.pose(sl)),
                            "{f} at {sf} behind {l} at {sl}: {:?}",
                            pair_geometry(f, l)
                        );
                    }
                }
            }
        }
        assert!(allowed > 100_000, "{allowed}");
    }
}

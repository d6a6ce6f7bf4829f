//! The vehicles ahead of a driver in its lane, as [`Leader`]s of the following rule, from
//! the shared-lane geometry of [`crate::scenario::lanes`]: every vehicle ahead of it in a
//! lane they share while their bodies can still meet ([`in_contact`]), with the gap it can
//! still close ([`follow_gap_m`]). The rule keeps its gap to each of them (the tightest
//! gap is not always the tightest constraint: a close fast leader may matter less than a
//! slightly further stopped one).

use super::{free_accel_mps2, FollowingRule, Leader};
use crate::control::SceneVehicle;
use crate::scenario::lanes::{follow_gap_m, in_contact, lead_by_m, LanePlace, SharedLane};

/// Which lanes a driver follows in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneScope {
    /// Only its approach lane: vehicles of other entrances are ignored (the overpass).
    Approach,
    /// Its approach lane and, once merging, its exit lane (vehicles of any entrance).
    AnyLane,
}

/// The leaders of `scene[i]` within `scope` (see the module doc).
pub fn lane_leaders(
    scene: &[SceneVehicle],
    i: usize,
    scope: LaneScope,
) -> impl Iterator<Item = Leader> + '_ {
    let place = |v: &SceneVehicle| LanePlace {
        route: v.route,
        s_m: v.s_m,
    };
    let me = place(&scene[i]);
    scene
        .iter()
        .enumerate()
        .filter(move |&(j, _)| j != i)
        .filter_map(move |(_, o)| {
            let lead = place(o);
            let lane = in_contact(lead, me)?;
            if scope == LaneScope::Approach && lane != SharedLane::Approach {
                return None;
            }
            let (_, by) = lead_by_m(lead, me)?;
            Some(Leader {
                gap_m: by - follow_gap_m(lead.route, me.route),
                speed_mps: o.speed_mps,
            })
        })
}

impl FollowingRule {
    /// Command of `scene[i]` heading for `target_mps`: the free-road command capped by every
    /// leader within `scope`.
    pub fn accel_in_lane_mps2(
        &self,
        scene: &[SceneVehicle],
        i: usize,
        target_mps: f64,
        scope: LaneScope,
    ) -> f64 {
        let me = scene[i];
        lane_leaders(scene, i, scope).fold(free_accel_mps2(me.speed_mps, target_mps), |a, l| {
            a.min(self.accel_behind_mps2(me.speed_mps, l))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Route;

    use crate::control::following::test_vehicle as v;

    #[test]
    fn leaders_are_the_vehicles_ahead_in_the_lane() {
        // DL follows DU and DR on the south approach; RL merges into DL's exit lane ahead
        // of it only once DL is on its merging stretch.
        let scene = [
            v(0, Route::DU, 30.0, 5.0),
            v(1, Route::DL, 20.0, 5.0),
            v(2, Route::DR, 40.0, 5.0),
            v(3, Route::LR, 25.0, 5.0),
        ];
        let gaps: Vec<f64> = lane_leaders(&scene, 1, LaneScope::Approach)
            .map(|l| l.gap_m)
            .collect();
        assert_eq!(gaps.len(), 2, "{gaps:?}");
        assert!(gaps
            .iter()
            .any(|g| (g - (10.0 - follow_gap_m(Route::DU, Route::DL))).abs() < 1e-9));
        assert_eq!(lane_leaders(&scene, 2, LaneScope::Approach).count(), 0);
        assert_eq!(lane_leaders(&scene, 3, LaneScope::AnyLane).count(), 0);
        // A stopped leader makes the follower brake; without it the follower speeds up.
        let rule = FollowingRule::human();
        let stopped = [v(0, Route::DU, 30.0, 0.0), v(1, Route::DU, 22.0, 6.0)];
        assert!(rule.accel_in_lane_mps2(&stopped, 1, 10.0, LaneScope::Approach) < 0.0);
        assert_eq!(
            rule.accel_in_lane_mps2(&stopped[1..], 0, 10.0, LaneScope::Approach),
            5.0
        );
    }

    #[test]
    fn exit_lane_leaders_only_in_the_wider_scope() {
        // LU has passed its merge with DU's exit lane; DU is on its merging stretch behind.
        let lu = Route::LU;
        let du = Route::DU;
        let lead_s = lu.box_exit_s_m() + 1.0;
        let follow_s = du.box_exit_s_m() - 2.0;
        let scene = [v(0, lu, lead_s, 3.0), v(1, du, follow_s, 6.0)];
        assert_eq!(lane_leaders(&scene, 1, LaneScope::Approach).count(), 0);
        assert_eq!(lane_leaders(&scene, 1, LaneScope::AnyLane).count(), 1);
    }
}

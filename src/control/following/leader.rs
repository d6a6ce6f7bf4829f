//! The vehicles ahead of a driver in its approach lane, as [`Leader`]s of the following
//! rule: vehicles of the same entrance further along, while their bodies can still touch
//! the driver's (past its conflict stretch with the driver, a leader that turned off the
//! lane no longer matters). Gaps come from the geometry's car-following table.

use super::{FollowingRule, Leader};
use crate::control::fcfs::gaps::follow_gap_m;
use crate::control::SceneVehicle;
use crate::scenario::params::VEHICLE_LENGTH_M;
use crate::scenario::{conflict, share_approach};

/// The leaders of `scene[i]` in its approach lane (see the module doc).
pub fn lane_leaders(scene: &[SceneVehicle], i: usize) -> impl Iterator<Item = Leader> + '_ {
    let me = scene[i];
    scene
        .iter()
        .enumerate()
        .filter(move |&(j, o)| {
            j != i && share_approach(me.route, o.route) && o.s_m > me.s_m && still_touching(&me, o)
        })
        .map(move |(_, o)| Leader {
            gap_m: o.s_m - me.s_m - follow_gap_m(me.route, o.route).unwrap_or(VEHICLE_LENGTH_M),
            speed_mps: o.speed_mps,
        })
}

/// Whether `leader` is still where its body can overlap `me`'s (always for the same route).
fn still_touching(me: &SceneVehicle, leader: &SceneVehicle) -> bool {
    conflict(me.route, leader.route).is_none_or(|c| leader.s_m <= c.stretch_m[1].1)
}

impl FollowingRule {
    /// Command of `scene[i]` heading for `target_mps`: the free-road command capped by every
    /// leader in its lane.
    pub fn accel_in_lane_mps2(&self, scene: &[SceneVehicle], i: usize, target_mps: f64) -> f64 {
        let me = scene[i];
        lane_leaders(scene, i).fold(
            super::free_accel_mps2(me.speed_mps, target_mps),
            |a, l| a.min(self.accel_behind_mps2(me.speed_mps, l)),
        )
    }
}

//! `stop`: the all-way stop (docs/scenario.md, "Reference controllers for open traffic"), what
//! such an intersection usually has today. Every vehicle stops before the box entry (the
//! stop line), then goes in the order of arrival at the stop line once no vehicle of another
//! entrance whose body can overlap its own (a conflict of the geometry's table, touching
//! pairs included) is in the box or committed to it (given the right of way and not yet
//! passed). Vehicles of one entrance follow each other by the reference rule
//! (`t_r = 0.9 s`), heading for their desired speed before the box and 10 m/s in it.
//!
//! Choices (*ours*):
//! - a vehicle has *arrived* at the stop line in the first cycle it stands
//!   ([`STOPPED_SPEED_MPS`]) with its front within [`STOP_ZONE_M`] of the line; it aims to
//!   stop [`crate::control::signal::timing::STOP_MARGIN_M`] before it;
//! - the order is strict: the right of way is given in order of arrival (ties: entrance D,
//!   U, L, R, then key), and a waiting vehicle that may not go yet holds back every later
//!   one (a later vehicle never overtakes it in the order, even without a conflict);
//! - a vehicle that could not stop before the line at 5 m/s^2 any more (only in an initial
//!   state made elsewhere, never in open traffic) is committed at once, so that the others
//!   give way to it.

use super::following::{DesiredSpeeds, FollowingRule, LaneScope};
use super::signal::stop_at_line_mps2;
use super::signal::timing::{can_stop_for, LINE_SLACK_M};
use super::{ControlError, Controller, DecisionInfo, Scene, SceneVehicle};
use crate::scenario::conflict;
use crate::scenario::params::{ACCEL_MAX_MPS2, SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use std::collections::{HashMap, HashSet};

/// A vehicle slower than this (m/s) stands.
pub const STOPPED_SPEED_MPS: f64 = 0.05;
/// A standing vehicle whose front is this close to the stop line (m) has arrived at it.
pub const STOP_ZONE_M: f64 = 1.0;

/// The all-way stop controller.
#[derive(Debug, Clone)]
pub struct AllWayStop {
    rule: FollowingRule,
    desired: DesiredSpeeds,
    /// Waiting at the stop line: key -> (arrival cycle, entrance index).
    waiting: HashMap<usize, (u64, usize)>,
    /// Given the right of way and not yet passed.
    committed: HashSet<usize>,
    /// Keys in the scene of the current cycle (buffer).
    present: HashMap<usize, usize>,
    /// Waiting keys in order of arrival (buffer).
    order: Vec<(u64, usize, usize)>,
}

impl Default for AllWayStop {
    fn default() -> Self {
        Self {
            rule: FollowingRule::human(),
            desired: DesiredSpeeds::default(),
            waiting: HashMap::new(),
            committed: HashSet::new(),
            present: HashMap::new(),
            order: Vec::new(),
        }
    }
}

/// Front of `v` before the stop line (m; negative once it has crossed).
fn front_gap_m(v: &SceneVehicle) -> f64 {
    v.route.box_entry_s_m() - (v.s_m + VEHICLE_LENGTH_M / 2.0)
}

impl AllWayStop {
    /// Keys given the right of way and not yet passed, in no particular order.
    pub fn committed_keys(&self) -> impl Iterator<Item = usize> + '_ {
        self.committed.iter().copied()
    }

    /// Whether `me` may go now: no conflicting vehicle of another entrance in the box or
    /// committed.
    fn clear_to_go(&self, scene: &[SceneVehicle], me: &SceneVehicle) -> bool {
        scene.iter().all(|o| {
            o.key == me.key
                || o.route.entrance() == me.route.entrance()
                || conflict(me.route, o.route).is_none()
                || !(self.committed.contains(&o.key) || front_gap_m(o) <= -LINE_SLACK_M)
        })
    }

    /// Records arrivals, forgets vehicles that left, and gives the right of way in order.
    fn update_right_of_way(&mut self, scene: &[SceneVehicle], cycle: u64) {
        self.present.clear();
        self.present
            .extend(scene.iter().enumerate().map(|(i, v)| (v.key, i)));
        let present = &self.present;
        self.waiting.retain(|k, _| present.contains_key(k));
        self.committed.retain(|k| present.contains_key(k));
        for v in scene {
            if self.committed.contains(&v.key) {
                continue;
            }
            let gap = front_gap_m(v);
            if !can_stop_for(v.speed_mps, gap, ACCEL_MAX_MPS2) {
                self.waiting.remove(&v.key);
                self.committed.insert(v.key);
            } else if gap <= STOP_ZONE_M && v.speed_mps < STOPPED_SPEED_MPS {
                let entrance = crate::scenario::traffic::entrance_index(v.route.entrance());
                self.waiting.entry(v.key).or_insert((cycle, entrance));
            }
        }
        self.order.clear();
        self.order
            .extend(self.waiting.iter().map(|(&k, &(c, e))| (c, e, k)));
        self.order.sort_unstable();
        for n in 0..self.order.len() {
            let key = self.order[n].2;
            let me = scene[self.present[&key]];
            if !self.clear_to_go(scene, &me) {
                break;
            }
            self.waiting.remove(&key);
            self.committed.insert(key);
        }
    }
}

impl Controller for AllWayStop {
    fn name(&self) -> &str {
        "stop"
    }

    fn reset(&mut self) {
        self.desired.clear();
        self.waiting.clear();
        self.committed.clear();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        super::following::check_command_slots(scene, accel_mps2)?;
        self.desired.update(scene.vehicles, scene.cycle);
        self.update_right_of_way(scene.vehicles, scene.cycle);
        for (i, v) in scene.vehicles.iter().enumerate() {
            let gap = front_gap_m(v);
            let target = if gap > -LINE_SLACK_M {
                self.desired.get_mps(v.key)
            } else {
                SPEED_MAX_MPS
            };
            let mut a = self
                .rule
                .accel_in_lane_mps2(scene.vehicles, i, target, LaneScope::AnyLane);
            if !self.committed.contains(&v.key) {
                a = a.min(stop_at_line_mps2(v.speed_mps, gap));
            }
            accel_mps2[i] = a;
        }
        Ok(DecisionInfo::default())
    }
}

#[cfg(test)]
#[path = "stop_tests.rs"]
mod tests;

//! Each driver's desired entry speed `v0`, which the signal's and the all-way stop's
//! drivers head for before the box (docs/scenario.md). A [`Scene`](crate::control::Scene) carries
//! no `v0`, so the controller infers it from what it sees when a vehicle first appears
//! (*ours*):
//! - open traffic inserts a vehicle at `v_in = min(v0, speed of the vehicle ahead)` (that
//!   vehicle's centre at `s <= 50 m`), else at `v0`. A vehicle first seen slower than the
//!   vehicle ahead of it (or with none near) entered at its own `v0`: the estimate is exact.
//! - A vehicle first seen at the speed of the vehicle ahead may have been held down to it:
//!   its `v0` is only known to be at least that speed, and the estimate is the mean of
//!   `U[20, 30] km/h` above it, `(max(v, 20 km/h) + 30 km/h) / 2`.
//! - Estimates are kept within the drawn range [20, 30] km/h (scenes not made by open
//!   traffic, such as the paper's episodes, get their first-seen speed within that range).

use crate::control::SceneVehicle;
use crate::scenario::lanes::{nearest_ahead_on_approach, LanePlace};
use crate::scenario::params::SPAWN_SPEED_RANGE_KMH;
use std::collections::HashMap;

/// A vehicle ahead at or before this centre `s` (m) limits the entry speed in open traffic
/// (the insertion rule's 50 m).
const ENTRY_LEADER_NEAR_S_M: f64 = 50.0;
/// Speeds closer than this (m/s) count as equal (the insertion copies the speed exactly).
const SAME_SPEED_MPS: f64 = 1e-9;

/// Lowest and highest desired speed (m/s).
pub fn desired_speed_range_mps() -> (f64, f64) {
    (SPAWN_SPEED_RANGE_KMH.0 / 3.6, SPAWN_SPEED_RANGE_KMH.1 / 3.6)
}

/// The desired speeds of the vehicles in the scene, by key.
#[derive(Debug, Clone, Default)]
pub struct DesiredSpeeds {
    by_key: HashMap<usize, (f64, u64)>,
}

impl DesiredSpeeds {
    /// Records the vehicles first seen in `scene` and forgets those no longer in it.
    pub fn update(&mut self, scene: &[SceneVehicle], cycle: u64) {
        for (i, v) in scene.iter().enumerate() {
            match self.by_key.get_mut(&v.key) {
                Some(entry) => entry.1 = cycle,
                None => {
                    self.by_key
                        .insert(v.key, (first_sight_estimate_mps(scene, i), cycle));
                }
            }
        }
        self.by_key.retain(|_, (_, seen)| *seen == cycle);
    }

    /// Desired speed of `key` (m/s); the middle of the range for a key never seen.
    pub fn get_mps(&self, key: usize) -> f64 {
        let (lo, hi) = desired_speed_range_mps();
        self.by_key.get(&key).map_or((lo + hi) / 2.0, |e| e.0)
    }

    /// Forgets every vehicle.
    pub fn clear(&mut self) {
        self.by_key.clear();
    }
}

/// The estimate of `scene[i]`'s `v0` at its first sight (see the module doc).
fn first_sight_estimate_mps(scene: &[SceneVehicle], i: usize) -> f64 {
    let me = scene[i];
    let (lo, hi) = desired_speed_range_mps();
    let place = |v: &SceneVehicle| LanePlace {
        route: v.route,
        s_m: v.s_m,
    };
    let ahead =
        nearest_ahead_on_approach(place(&me), scene.iter().map(place)).map(|(j, _)| scene[j]);
    let held = ahead.is_some_and(|o| {
        o.s_m <= ENTRY_LEADER_NEAR_S_M && (o.speed_mps - me.speed_mps).abs() <= SAME_SPEED_MPS
    });
    if held {
        (me.speed_mps.clamp(lo, hi) + hi) / 2.0
    } else {
        me.speed_mps.clamp(lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Route;

    use crate::control::following::test_vehicle as v;

    #[test]
    fn free_entries_are_exact_held_ones_get_the_conditional_mean() {
        let (lo, hi) = desired_speed_range_mps();
        let mut d = DesiredSpeeds::default();
        d.update(&[v(0, Route::DU, 30.0, 3.0), v(1, Route::LR, 0.0, 7.0)], 0);
        assert_eq!(d.get_mps(1), 7.0);
        // Key 2 enters behind key 0 at key 0's speed: held, v0 somewhere in [20, 30] km/h.
        d.update(
            &[
                v(0, Route::DU, 30.3, 3.0),
                v(1, Route::LR, 0.7, 7.0),
                v(2, Route::DL, 0.0, 3.0),
            ],
            1,
        );
        assert!((d.get_mps(2) - (lo + hi) / 2.0).abs() < 1e-12);
        // Key 3 enters slower than the vehicle ahead: its own v0.
        d.update(&[v(1, Route::LR, 1.4, 7.0), v(3, Route::LD, 0.0, 6.0)], 2);
        assert_eq!(d.get_mps(3), 6.0);
        // Key 0 and key 2 left; a returning key 0 would be new.
        assert_eq!(d.by_key.len(), 2);
        assert_eq!(d.get_mps(1), 7.0);
    }
}

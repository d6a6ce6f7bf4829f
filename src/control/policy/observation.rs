//! The policy's observation (paper Section IV): `(d, v)` per slot in slot order, 16 numbers.
//!
//! `d` is the distance to the centre of the vehicle's trajectory (m, positive while
//! approaching), `v` its speed (m/s). A slot whose vehicle has left the scene (or that has no
//! vehicle at all) holds the fixed marker `(LEFT_D_M, LEFT_SPEED_MPS)` = (-10 m, 0 m/s): a
//! position no vehicle in the scene can have (the farthest a vehicle gets past its centre
//! before it passes is about -8.6 m, on a left turn), standing still.

use crate::scenario::params::SLOT_COUNT;
use crate::scenario::{Route, VehicleState, SLOT_ROUTES};

/// Length of the observation vector: `(d, v)` for each of the eight slots.
pub const OBS_DIM: usize = 2 * SLOT_COUNT;
/// Length of the action vector: one acceleration per slot.
pub const ACTION_DIM: usize = SLOT_COUNT;
/// `d` written for a slot whose vehicle has left (m).
pub const LEFT_D_M: f32 = -10.0;
/// `v` written for a slot whose vehicle has left (m/s).
pub const LEFT_SPEED_MPS: f32 = 0.0;

/// Slot index of a route in the paper's slot order, `None` for the four non-slot routes.
pub fn slot_of_route(route: Route) -> Option<usize> {
    SLOT_ROUTES.iter().position(|&r| r == route)
}

/// Writes the observation of one slot.
#[inline]
pub fn write_slot(out: &mut [f32], slot: usize, route: Route, s_m: f64, speed_mps: f64) {
    out[2 * slot] = route.distance_to_centre_m(s_m) as f32;
    out[2 * slot + 1] = speed_mps as f32;
}

/// Fills every slot with the "left" marker.
#[inline]
pub fn clear_slots(out: &mut [f32]) {
    for pair in out.chunks_exact_mut(2) {
        pair[0] = LEFT_D_M;
        pair[1] = LEFT_SPEED_MPS;
    }
}

/// Observation of simulator vehicles (each vehicle's `slot` field says where it goes; slots
/// of 8 and above are ignored, vehicles no longer in the scene get the marker). `out` has
/// `OBS_DIM` entries. Does not allocate.
pub fn encode_vehicles(vehicles: &[VehicleState], out: &mut [f32]) {
    debug_assert_eq!(out.len(), OBS_DIM);
    clear_slots(out);
    for v in vehicles {
        if v.in_scene && v.slot < SLOT_COUNT {
            write_slot(out, v.slot, v.route, v.s_m, v.speed_mps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::EpisodeSpec;

    #[test]
    fn slot_lookup_follows_slot_order() {
        for (k, &r) in SLOT_ROUTES.iter().enumerate() {
            assert_eq!(slot_of_route(r), Some(k));
        }
        for r in [Route::DU, Route::RD, Route::LR, Route::UR] {
            assert_eq!(slot_of_route(r), None);
        }
    }

    #[test]
    fn encodes_d_and_v_per_slot_and_marks_departed() {
        let spec = EpisodeSpec::generate(7);
        let mut vehicles: Vec<VehicleState> = spec
            .vehicles
            .iter()
            .map(|v| VehicleState {
                slot: v.slot,
                route: v.route,
                s_m: v.s,
                speed_mps: v.v,
                in_scene: true,
            })
            .collect();
        vehicles[3].in_scene = false;
        let mut obs = [0.0f32; OBS_DIM];
        encode_vehicles(&vehicles, &mut obs);
        for (k, v) in spec.vehicles.iter().enumerate() {
            if k == 3 {
                assert_eq!((obs[6], obs[7]), (LEFT_D_M, LEFT_SPEED_MPS));
                continue;
            }
            // Spawned r = 15-30 m from the centre: d = r - B + L/2 > 9 m.
            let d = v.route.centre_s_m() - v.s;
            assert!((obs[2 * k] - d as f32).abs() < 1e-5);
            assert!(obs[2 * k] > 9.0);
            assert!((obs[2 * k + 1] - v.v as f32).abs() < 1e-6);
        }
    }
}

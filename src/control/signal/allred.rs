//! The signal's all-red (docs/scenario.md): the longest time, after amber ends, that a vehicle
//! which could not stop at 3 m/s^2 at amber onset needs to leave the box at up to 5 m/s^2,
//! rounded up to a step, plus one step. Computed from the geometry, never typed in.
//!
//! Reading (*ours*): the vehicles examined are the signal's own drivers on a free road, who
//! head for their desired speed `v0` before the box and for 10 m/s in it, at up to
//! 5 m/s^2 ([`crate::control::following::free_accel_mps2`]); `v0` runs over the drawn range
//! [20, 30] km/h, the speed at amber onset over [0, v0], every route. A driver that cannot
//! stop is the one the amber decision sends on ([`super::timing::can_stop_for`] false); the
//! longest of them starts just beyond the stopping distance. The time to leave the box is
//! counted in whole steps until the vehicle has passed (rear bumper past the box exit).

use super::timing::{stop_distance_m, AMBER_STOP_DECEL_MPS2};
use crate::control::following::desired_speed::desired_speed_range_mps;
use crate::control::following::free_accel_mps2;
use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use crate::scenario::Route;

/// Grid of desired speeds examined (km/h steps over the drawn range).
const V0_GRID_KMH: f64 = 0.5;
/// Grid of speeds at amber onset (m/s).
const SPEED_GRID_MPS: f64 = 0.05;
/// Most steps simulated per vehicle (a vehicle that has not passed by then is a bug).
const MAX_STEPS: u32 = 1000;

/// Steps, counted from amber onset, that the slowest vehicle sent on by the amber needs to
/// have passed, over every route, desired speed and speed at amber onset.
pub fn longest_clearance_steps() -> u32 {
    let (lo, hi) = desired_speed_range_mps();
    let n_v0 = ((hi - lo) * 3.6 / V0_GRID_KMH).round() as usize;
    let mut worst = 0;
    for route in Route::ALL {
        for k in 0..=n_v0 {
            let v0 = lo + (hi - lo) * k as f64 / n_v0 as f64;
            let n_v = (v0 / SPEED_GRID_MPS).ceil() as usize;
            for j in 0..=n_v {
                let v = (j as f64 * SPEED_GRID_MPS).min(v0);
                // Just too close to stop: the front at the stopping distance from the line.
                let front_gap_m = stop_distance_m(v, AMBER_STOP_DECEL_MPS2);
                worst = worst.max(clearance_steps(route, front_gap_m, v, v0));
            }
        }
    }
    worst
}

/// All-red steps after an amber of `amber_steps`: the longest clearance after amber ends,
/// plus one step.
pub fn all_red_steps(amber_steps: u32) -> u32 {
    longest_clearance_steps().saturating_sub(amber_steps) + 1
}

/// Steps until a free-road driver on `route`, its front `front_gap_m` before the box entry
/// at `speed_mps`, heading for `v0_mps` before the box and 10 m/s in it, has passed.
fn clearance_steps(route: Route, front_gap_m: f64, speed_mps: f64, v0_mps: f64) -> u32 {
    let line = route.box_entry_s_m();
    let (mut s, mut v) = (line - front_gap_m - VEHICLE_LENGTH_M / 2.0, speed_mps);
    let mut steps = 0;
    while s < route.passed_s_m() && steps < MAX_STEPS {
        let before = s + VEHICLE_LENGTH_M / 2.0 < line;
        let target = if before { v0_mps } else { SPEED_MAX_MPS };
        (s, v) = step_prior(s, v, free_accel_mps2(v, target));
        steps += 1;
    }
    steps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_red_covers_the_slowest_vehicle_that_must_go() {
        let amber = 30;
        let all_red = all_red_steps(amber);
        assert!(all_red >= 1);
        // A left-turner at 30 km/h just too close to stop is among the slowest to clear.
        let v0 = 30.0 / 3.6;
        let left = clearance_steps(Route::DL, stop_distance_m(v0, 3.0), v0, v0);
        assert!(left < amber + all_red, "{left} vs {amber} + {all_red}");
        // Hand check: 30 km/h, 12.3 m to the line, 12.57 m of arc and 4.7 m of body:
        // about 1.5 s to the line and 1.75 s in the box, 3.2 to 3.3 s in all.
        assert!((31..=34).contains(&left), "{left}");
        // Free flow: a straight car at 10 m/s would need less.
        let fast = clearance_steps(Route::DU, stop_distance_m(v0, 3.0), v0, v0);
        assert!(fast < left);
    }
}

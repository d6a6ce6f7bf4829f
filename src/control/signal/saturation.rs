//! The saturation flow and lost time of one approach of this geometry under the signal's
//! drivers: measured once (not assumed) and recorded in the two constants below, which
//! Webster's method reads.
//!
//! Measurement ([`measure`]): all demand on entrance D, far above what one approach can
//! serve (3600 veh/h, default movement shares), so that its entry queue never empties; the
//! signal runs with D's green set to each of [`MEASURED_GREENS_S`] in turn (the other
//! phases at the 5 s minimum), and the vehicles whose front crosses the stop line are
//! counted per cycle, over [`MEASURED_CYCLES`] cycles after [`SKIPPED_CYCLES`] to fill the
//! queue. A least-squares line `N = a + b G` through vehicles per cycle against displayed
//! green gives the saturation flow `s = b` and the lost time per phase `l = amber - a / b`
//! (so that `N = s (G + amber - l)`: the effective green is `G + amber - l`).
//!
//! Command that measures them (and checks the constants against a fresh measurement):
//! `cargo test --release --lib control::signal::saturation -- --nocapture`.

use super::timing::{SignalTiming, AMBER_S, MIN_GREEN_S};
use super::Signal;
use crate::control::open_traffic::run_controller;
use crate::control::ControlError;
use crate::scenario::params::{DT_S, VEHICLE_LENGTH_M};
use crate::scenario::traffic::demand::MOVEMENT_SHARES_DEFAULT;
use crate::scenario::traffic::{entrance_index, Demand, TrafficConfig};
use crate::scenario::Arm;
use std::collections::HashSet;

/// Saturation flow of one approach (veh/h of effective green), measured by [`measure`]
/// (seed 1, noise c1 = 1/30; see the module doc): 1707.2 veh/h, r^2 0.9998 over 12 greens
/// (seed 2: 1704.9 veh/h).
/// Below the 1800-1900 veh/h of a real lane: the platoon entering the 44 m approach keeps
/// the insertion headway (2 m + 1 s) at the slowest desired speed ahead (20-30 km/h).
pub const SATURATION_FLOW_VPH: f64 = 1707.0;
/// Lost time per phase `l` (s): start-up plus clearance, measured by [`measure`]: -0.848 s
/// (seed 2: -0.876 s).
/// Negative: the reference drivers start the moment the light turns green and follow their
/// leader without a start-up delay, the queue standing on the approach at 2 m gaps leaves
/// faster than the saturation flow, and drivers that cannot stop at 3 m/s^2 use the amber.
/// Webster's cycle formula reads a negative total lost time as 0 (see [`super::webster`]).
pub const LOST_TIME_PER_PHASE_S: f64 = -0.85;

/// Displayed greens of entrance D in the measurement (s).
pub const MEASURED_GREENS_S: [f64; 12] = [
    5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0,
];
/// Cycles counted per green.
pub const MEASURED_CYCLES: u64 = 40;
/// Cycles skipped at the start of each run (the queue builds up).
pub const SKIPPED_CYCLES: u64 = 2;
/// Demand on the measured approach (veh/h): far above its capacity.
pub const OVERLOAD_FLOW_VPH: f64 = 3600.0;

/// Vehicles per cycle at one displayed green.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturationPoint {
    /// Displayed green (s).
    pub green_s: f64,
    /// Mean vehicles crossing the stop line per cycle.
    pub vehicles_per_cycle: f64,
    /// The entry queue never emptied during the counted cycles.
    pub queue_never_empty: bool,
}

/// The fitted line and its points.
#[derive(Debug, Clone, PartialEq)]
pub struct SaturationFit {
    /// Saturation flow (veh/h).
    pub saturation_vph: f64,
    /// Lost time per phase (s).
    pub lost_per_phase_s: f64,
    /// Coefficient of determination of the fit.
    pub r_squared: f64,
    /// The measured points.
    pub points: Vec<SaturationPoint>,
}

/// Measures the saturation flow and lost time (see the module doc) on run seed `seed`.
pub fn measure(seed: u64) -> Result<SaturationFit, ControlError> {
    let points = MEASURED_GREENS_S
        .iter()
        .map(|&g| measure_green(g, seed))
        .collect::<Result<Vec<_>, _>>()?;
    let n = points.len() as f64;
    let mean_g = points.iter().map(|p| p.green_s).sum::<f64>() / n;
    let mean_n = points.iter().map(|p| p.vehicles_per_cycle).sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for p in &points {
        let (dx, dy) = (p.green_s - mean_g, p.vehicles_per_cycle - mean_n);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    let slope = sxy / sxx;
    let intercept = mean_n - slope * mean_g;
    Ok(SaturationFit {
        saturation_vph: slope * 3600.0,
        lost_per_phase_s: AMBER_S - intercept / slope,
        r_squared: if syy > 0.0 {
            sxy * sxy / (sxx * syy)
        } else {
            1.0
        },
        points,
    })
}

/// Vehicles per cycle over the stop line of entrance D with its green at `green_s`.
fn measure_green(green_s: f64, seed: u64) -> Result<SaturationPoint, ControlError> {
    let mut greens = [MIN_GREEN_S; 4];
    greens[entrance_index(Arm::D)] = green_s;
    let timing = SignalTiming::with_greens(greens)
        .map_err(|e| ControlError::Failed(format!("saturation timing: {e}")))?;
    let cycle_steps = u64::from(timing.cycle_steps());
    let mut shares = [0.0; 4];
    shares[entrance_index(Arm::D)] = 1.0;
    let demand = Demand::with_shares(OVERLOAD_FLOW_VPH, shares, MOVEMENT_SHARES_DEFAULT)
        .map_err(|e| ControlError::Failed(format!("saturation demand: {e}")))?;
    let mut config = TrafficConfig::new(demand, seed);
    let (first, last) = (
        SKIPPED_CYCLES * cycle_steps,
        (SKIPPED_CYCLES + MEASURED_CYCLES) * cycle_steps,
    );
    config.warmup_s = 0.0;
    config.window_s = last as f64 * DT_S;
    config.drain_s = 0.0;
    let mut signal = Signal::with_timing(timing);
    let mut crossed = HashSet::new();
    let mut counted = 0u64;
    let log = run_controller(&mut signal, config, |step, scene| {
        for v in scene {
            let front = v.s_m + VEHICLE_LENGTH_M / 2.0;
            if front >= v.route.box_entry_s_m()
                && crossed.insert(v.key)
                && (first..last).contains(&step)
            {
                counted += 1;
            }
        }
    })?;
    // The entry queue never emptied when every vehicle that entered in the counted cycles
    // had waited in it.
    let queue_never_empty = log
        .vehicles
        .iter()
        .filter(|r| r.entry_step.is_some_and(|e| (first..last).contains(&e)))
        .all(|r| r.entry_step.is_some_and(|e| e > r.join_step));
    Ok(SaturationPoint {
        green_s,
        vehicles_per_cycle: counted as f64 / MEASURED_CYCLES as f64,
        queue_never_empty,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recorded_constants_match_a_fresh_measurement() {
        let fit = measure(1).unwrap();
        println!("saturation measurement (seed 1):");
        for p in &fit.points {
            println!(
                "  green {:5.1} s: {:6.2} vehicles per cycle{}",
                p.green_s,
                p.vehicles_per_cycle,
                if p.queue_never_empty {
                    ""
                } else {
                    " (queue emptied!)"
                }
            );
        }
        println!(
            "  fit: saturation flow {:.1} veh/h, lost time {:.3} s per phase, r^2 {:.5}",
            fit.saturation_vph, fit.lost_per_phase_s, fit.r_squared
        );
        check(&fit, 0.01, 0.1);
    }

    #[test]
    fn another_seed_measures_the_same_within_its_noise() {
        let fit = measure(2).unwrap();
        println!(
            "seed 2: saturation flow {:.1} veh/h, lost time {:.3} s per phase",
            fit.saturation_vph, fit.lost_per_phase_s
        );
        check(&fit, 0.03, 0.6);
    }

    fn check(fit: &SaturationFit, rel_flow: f64, lost_s: f64) {
        assert!(fit.points.iter().all(|p| p.queue_never_empty));
        assert!(fit.r_squared > 0.99, "not a line: {fit:?}");
        let rel = (fit.saturation_vph - SATURATION_FLOW_VPH).abs() / SATURATION_FLOW_VPH;
        assert!(
            rel < rel_flow,
            "saturation flow {} vs recorded {SATURATION_FLOW_VPH}",
            fit.saturation_vph
        );
        assert!(
            (fit.lost_per_phase_s - LOST_TIME_PER_PHASE_S).abs() < lost_s,
            "lost time {} vs recorded {LOST_TIME_PER_PHASE_S}",
            fit.lost_per_phase_s
        );
    }
}

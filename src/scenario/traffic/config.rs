//! The settings of one open-traffic run: demand, seed, noise, the run's phases and the
//! simulator switches.

use super::demand::Demand;
use crate::scenario::params::{WorldParams, DT_S};

/// Default warm-up (s): its vehicles are not measured.
pub const WARMUP_S_DEFAULT: f64 = 300.0;
/// Default measured window (s).
pub const WINDOW_S_DEFAULT: f64 = 3600.0;
/// Longest drain after the window, arrivals off (s).
pub const DRAIN_S_MAX: f64 = 600.0;
/// Deadlock: no vehicle passed for this long while vehicles are in the scene (s).
pub const DEADLOCK_S: f64 = 60.0;

/// One run's settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrafficConfig {
    /// Who arrives, where and when.
    pub demand: Demand,
    /// Run seed: arrivals (stream 0) and each vehicle's noise (stream 1 + arrival index).
    pub seed: u64,
    /// Noise of the world (`max_steps` is not used: the phases below fix the length).
    pub world: WorldParams,
    /// Warm-up (s).
    pub warmup_s: f64,
    /// Measured window (s).
    pub window_s: f64,
    /// Longest drain (s), arrivals off; the run ends earlier once the road and queues are empty.
    pub drain_s: f64,
    /// Extra time before a deadlock is declared, beyond [`DEADLOCK_S`] (s): one signal cycle
    /// under a fixed-time signal, 0 otherwise.
    pub deadlock_extra_s: f64,
    /// Apply the collision test between vehicles of different entrances. `false` only for the
    /// overpass (vehicles of different entrances ignore each other).
    pub cross_entrance_collisions: bool,
}

impl TrafficConfig {
    /// docs/scenario.md defaults (300 s warm-up, 3600 s window, 600 s drain, paper noise) for a
    /// demand and seed.
    pub fn new(demand: Demand, seed: u64) -> Self {
        Self {
            demand,
            seed,
            world: WorldParams::default(),
            warmup_s: WARMUP_S_DEFAULT,
            window_s: WINDOW_S_DEFAULT,
            drain_s: DRAIN_S_MAX,
            deadlock_extra_s: 0.0,
            cross_entrance_collisions: true,
        }
    }

    /// First step of the measured window.
    pub fn window_start_step(&self) -> u64 {
        steps_of(self.warmup_s)
    }

    /// First step after the measured window (arrivals stop joining from here).
    pub fn window_end_step(&self) -> u64 {
        self.window_start_step() + steps_of(self.window_s)
    }

    /// Last step of the run plus one (end of the longest drain).
    pub fn end_step(&self) -> u64 {
        self.window_end_step() + steps_of(self.drain_s)
    }

    /// Steps without a pass, vehicles in the scene, that make a deadlock.
    pub fn deadlock_steps(&self) -> u64 {
        steps_of(DEADLOCK_S + self.deadlock_extra_s).max(1)
    }
}

/// Whole steps in `time_s` (rounded to the nearest step; negative or NaN gives 0).
pub fn steps_of(time_s: f64) -> u64 {
    if time_s.is_finite() && time_s > 0.0 {
        (time_s / DT_S).round() as u64
    } else {
        0
    }
}

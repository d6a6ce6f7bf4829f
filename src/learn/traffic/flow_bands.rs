//! The flow bands of the PPO stage's validation, each scored per flow against the initial
//! policy so that each of its flows counts alike: the supervised policy at every flow of the
//! band for an hour (near capacity, optionally longer) on four validation seeds of the
//! band's own.
//!
//! - The low flows (`--ppo-val-low-flow-weight-s`), 300-3300 veh/h: the sweep validation's
//!   score is a mean of delays and so is carried by the high flows, where delays are ten
//!   times larger; at the low flows the differences between iterates are a percent or less
//!   of delays of a tenth of a second. Seeds 1,000,005-1,000,008: validation seeds that stop
//!   28's rule 1' and stop 29's rule 4 (1,000,001-1,000,004) do not use, so those rules still
//!   judge a run chosen by this one on arrivals it never saw.
//! - Near capacity (`--ppo-val-high-flow-weight-s`), 5100-5700 veh/h: above the sweep
//!   validation's 4800, where the shipped stages' delays moved by factors from one stage to
//!   the next because nothing scored them. Seeds 1,000,009-1,000,012.

use super::evaluate::{traffic_runs, TrafficJob};
use super::TrafficTrainError;
use crate::control::policy::set::SetPolicy;
use crate::eval::VALIDATION_FIRST_SEED;
use crate::scenario::WorldParams;
use serde::{Deserialize, Serialize};

/// A band of flows, each run on the same seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowBand {
    /// Its flows (veh/h).
    pub flows_vph: &'static [f64],
    /// Its seeds: the validation set's first seed plus these offsets.
    pub seed_offsets: &'static [u64],
}

/// The low flows, 300-3300 veh/h.
pub const LOW_FLOWS: FlowBand = FlowBand {
    flows_vph: &[
        300.0, 600.0, 900.0, 1200.0, 1500.0, 1800.0, 2100.0, 2400.0, 2700.0, 3000.0, 3300.0,
    ],
    seed_offsets: &[5, 6, 7, 8],
};

/// Near capacity: the default sweep's flows above the sweep validation's highest (4800) up
/// to the best baseline's capacity (5700).
pub const NEAR_CAPACITY: FlowBand = FlowBand {
    flows_vph: &[5100.0, 5400.0, 5700.0],
    seed_offsets: &[9, 10, 11, 12],
};
/// Warm-up of each run (s).
const WARMUP_S: f64 = 120.0;
/// Measured window of each run (s): an hour (the near-capacity band's can be longer,
/// `--ppo-val-high-flow-window-s`).
pub const BAND_WINDOW_S: f64 = 3600.0;

/// Pooled figures of a band's validation: per flow, the total delay over the vehicles
/// served on all its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandFigures {
    /// Mean supervised delay per flow of the band, pooled over the seeds (s).
    pub delay_mean_s: Vec<f64>,
    /// Collisions over all the runs (supervised: 0 expected).
    pub collisions: u64,
    /// Measured vehicles not served by the end of their run, over all the runs.
    #[serde(default)]
    pub unserved: u64,
    /// Runs that ended in a deadlock.
    #[serde(default)]
    pub deadlocks: u64,
}

impl BandFigures {
    /// Whether every run served all its vehicles without a collision or a deadlock: a
    /// delay mean over the served vehicles alone would reward a policy that leaves some.
    pub fn all_served_safely(&self) -> bool {
        self.collisions == 0 && self.unserved == 0 && self.deadlocks == 0
    }

    /// The mean over the flows of this run's pooled delay over `reference`'s (1: the same).
    pub fn ratio_to(&self, reference: &BandFigures) -> f64 {
        let n = self.delay_mean_s.len().min(reference.delay_mean_s.len());
        if n == 0 {
            return f64::NAN;
        }
        let sum: f64 = (self.delay_mean_s.iter().zip(&reference.delay_mean_s))
            .map(|(d, r)| d / r)
            .sum();
        sum / n as f64
    }
}

/// Runs `band`'s validation of `policy`, supervised, `window_s` measured per flow and seed
/// after the warm-up, over `threads`.
pub fn band_figures(
    band: &FlowBand,
    policy: &SetPolicy,
    world: &WorldParams,
    window_s: f64,
    threads: usize,
) -> Result<BandFigures, TrafficTrainError> {
    let jobs: Vec<TrafficJob> = (band.flows_vph.iter())
        .flat_map(|&flow_vph| {
            (band.seed_offsets.iter()).map(move |&k| TrafficJob {
                supervised: true,
                flow_vph,
                seed: VALIDATION_FIRST_SEED + k,
            })
        })
        .collect();
    let runs = traffic_runs(policy, world, &jobs, WARMUP_S, window_s, threads)?;
    let mut total_s = vec![0.0; band.flows_vph.len()];
    let mut served = vec![0u64; band.flows_vph.len()];
    let (mut collisions, mut unserved, mut deadlocks) = (0, 0, 0);
    for (k, f) in runs.iter().enumerate() {
        let flow = k / band.seed_offsets.len();
        if f.served > 0 && f.delay_mean_s.is_finite() {
            total_s[flow] += f.delay_mean_s * f.served as f64;
            served[flow] += f.served;
        }
        collisions += f.collisions;
        unserved += f.unserved;
        deadlocks += u64::from(f.deadlock);
    }
    let delay_mean_s = (total_s.iter().zip(&served))
        .map(|(t, &n)| if n > 0 { t / n as f64 } else { f64::INFINITY })
        .collect();
    Ok(BandFigures {
        delay_mean_s,
        collisions,
        unserved,
        deadlocks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ratio_weighs_each_flow_alike() {
        let reference = figures(vec![0.1, 1.0]);
        let run = figures(vec![0.11, 1.0]);
        assert!((run.ratio_to(&reference) - 1.05).abs() < 1e-12);
        assert!((reference.ratio_to(&reference) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn an_unserved_vehicle_a_deadlock_or_a_collision_is_not_a_clean_run() {
        assert!(figures(vec![0.1]).all_served_safely());
        for spoil in [
            |f: &mut BandFigures| f.unserved = 1,
            |f: &mut BandFigures| f.deadlocks = 1,
            |f: &mut BandFigures| f.collisions = 2,
        ] {
            let mut f = figures(vec![0.1]);
            spoil(&mut f);
            assert!(!f.all_served_safely(), "{f:?}");
        }
    }

    #[test]
    fn the_bands_use_seeds_of_their_own() {
        // 1-4 are stop 28's rule 1' and stop 29's rule 4: a run chosen on a band is judged
        // there on arrivals it never saw.
        for k in LOW_FLOWS.seed_offsets {
            assert!(!NEAR_CAPACITY.seed_offsets.contains(k));
        }
        for k in LOW_FLOWS
            .seed_offsets
            .iter()
            .chain(NEAR_CAPACITY.seed_offsets)
        {
            assert!(*k > 4, "{k}");
        }
    }

    #[test]
    fn the_window_is_what_each_run_measures() {
        use rand::SeedableRng;
        let band = FlowBand {
            flows_vph: &[1200.0],
            seed_offsets: &[9],
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let policy = SetPolicy::new(-0.7, &mut rng).expect("policy");
        let world = WorldParams::default();
        let run = |window_s| band_figures(&band, &policy, &world, window_s, 1).expect("runs");
        let (short, long) = (run(60.0), run(600.0));
        assert_eq!(short, run(60.0), "deterministic");
        assert_ne!(short.delay_mean_s, long.delay_mean_s);
    }

    fn figures(delay_mean_s: Vec<f64>) -> BandFigures {
        BandFigures {
            delay_mean_s,
            collisions: 0,
            unserved: 0,
            deadlocks: 0,
        }
    }
}

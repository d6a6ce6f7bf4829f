//! The low-flow validation of the PPO stage (`--ppo-val-low-flow-weight-s`): the supervised
//! policy at every 300 veh/h from 300 to 3300 for an hour on four validation seeds of their
//! own, scored per flow against the initial policy, so that each low flow counts alike. The
//! sweep validation's score is a mean of delays and so is carried by the high flows, where
//! delays are ten times larger; at the low flows the differences between iterates are a
//! percent or less of delays of a tenth of a second.
//!
//! The seeds (1,000,005-1,000,008) are validation seeds that stop 28's rule 1' and stop 29's
//! rule 4 (1,000,001-1,000,004) do not use, so those rules still judge a run chosen by this
//! one on arrivals it never saw.

use super::evaluate::{traffic_runs, TrafficJob};
use super::TrafficTrainError;
use crate::control::policy::set::SetPolicy;
use crate::eval::VALIDATION_FIRST_SEED;
use crate::scenario::WorldParams;
use serde::{Deserialize, Serialize};

/// Flows of the low-flow validation (veh/h).
pub const LOW_FLOWS_VPH: [f64; 11] = [
    300.0, 600.0, 900.0, 1200.0, 1500.0, 1800.0, 2100.0, 2400.0, 2700.0, 3000.0, 3300.0,
];
/// Its seeds: the validation set's first seed plus these offsets.
pub const LOW_FLOW_SEED_OFFSETS: [u64; 4] = [5, 6, 7, 8];
/// Warm-up of each run (s).
const WARMUP_S: f64 = 120.0;
/// Measured window of each run (s).
const WINDOW_S: f64 = 3600.0;

/// Pooled figures of the low-flow validation: per flow, the total delay over the vehicles
/// served on all its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LowFlowFigures {
    /// Mean supervised delay per flow of [`LOW_FLOWS_VPH`], pooled over the seeds (s).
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

impl LowFlowFigures {
    /// Whether every run served all its vehicles without a collision or a deadlock: a
    /// delay mean over the served vehicles alone would reward a policy that leaves some.
    pub fn all_served_safely(&self) -> bool {
        self.collisions == 0 && self.unserved == 0 && self.deadlocks == 0
    }

    /// The mean over the flows of this run's pooled delay over `reference`'s (1: the same).
    pub fn ratio_to(&self, reference: &LowFlowFigures) -> f64 {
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

/// Runs the low-flow validation of `policy`, supervised, over `threads`.
pub fn low_flow_figures(
    policy: &SetPolicy,
    world: &WorldParams,
    threads: usize,
) -> Result<LowFlowFigures, TrafficTrainError> {
    let jobs: Vec<TrafficJob> = LOW_FLOWS_VPH
        .iter()
        .flat_map(|&flow_vph| {
            (LOW_FLOW_SEED_OFFSETS.iter()).map(move |&k| TrafficJob {
                supervised: true,
                flow_vph,
                seed: VALIDATION_FIRST_SEED + k,
            })
        })
        .collect();
    let runs = traffic_runs(policy, world, &jobs, WARMUP_S, WINDOW_S, threads)?;
    let mut total_s = vec![0.0; LOW_FLOWS_VPH.len()];
    let mut served = vec![0u64; LOW_FLOWS_VPH.len()];
    let (mut collisions, mut unserved, mut deadlocks) = (0, 0, 0);
    for (k, f) in runs.iter().enumerate() {
        let flow = k / LOW_FLOW_SEED_OFFSETS.len();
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
    Ok(LowFlowFigures {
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
            |f: &mut LowFlowFigures| f.unserved = 1,
            |f: &mut LowFlowFigures| f.deadlocks = 1,
            |f: &mut LowFlowFigures| f.collisions = 2,
        ] {
            let mut f = figures(vec![0.1]);
            spoil(&mut f);
            assert!(!f.all_served_safely(), "{f:?}");
        }
    }

    fn figures(delay_mean_s: Vec<f64>) -> LowFlowFigures {
        LowFlowFigures {
            delay_mean_s,
            collisions: 0,
            unserved: 0,
            deadlocks: 0,
        }
    }
}

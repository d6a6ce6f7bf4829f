//! Summary statistics of per-step compute times, by the crate's one rule ([`crate::stats`]).

pub use crate::stats::nearest_rank;
use crate::stats::Summary;
use serde::{Deserialize, Serialize};

/// Mean, variance and order statistics of a sample (seconds for compute times).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ComputeStats {
    /// Arithmetic mean.
    pub mean: f64,
    /// Population variance (mean squared deviation).
    pub variance: f64,
    /// Median (nearest rank).
    pub p50: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Largest value.
    pub max: f64,
}

impl ComputeStats {
    /// Statistics of `samples` (all zero for an empty sample). Sorts the slice in place.
    pub fn from_samples(samples: &mut [f64]) -> Self {
        Summary::of(samples).map_or_else(Self::default, |s| Self {
            mean: s.mean,
            variance: s.variance,
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_known_sample() {
        let mut x: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let s = ComputeStats::from_samples(&mut x);
        assert_eq!(s.mean, 50.5);
        assert!((s.variance - 833.25).abs() < 1e-9);
        assert_eq!((s.p50, s.p99, s.max), (50.0, 99.0, 100.0));
        assert_eq!(ComputeStats::from_samples(&mut []), ComputeStats::default());
        let s = ComputeStats::from_samples(&mut [3.0]);
        assert_eq!((s.p50, s.p99, s.max, s.variance), (3.0, 3.0, 3.0, 0.0));
    }
}

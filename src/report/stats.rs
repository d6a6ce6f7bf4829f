//! Summary statistics of a sample (mean, variance, p50, p99, max), the
//! figures the paper's Table IV and the latency report give.
//!
//! - Non-finite samples (NaN = "did not run") are left out before anything is computed.
//! - The figures follow the crate's one rule ([`crate::stats`]): population variance
//!   (divide by `n`) and nearest-rank percentiles, as in the offline evaluation.

use serde::{Deserialize, Serialize};

use crate::stats::Summary;

/// Summary of a sample; every figure is NaN (`null` in JSON) when the sample is empty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Number of finite samples summarised.
    pub n: usize,
    /// Arithmetic mean.
    #[serde(with = "nan_as_null")]
    pub mean: f64,
    /// Population variance (divide by `n`), in the square of the sample's unit.
    #[serde(with = "nan_as_null")]
    pub variance: f64,
    /// Median (nearest rank).
    #[serde(with = "nan_as_null")]
    pub p50: f64,
    /// 99th percentile (nearest rank).
    #[serde(with = "nan_as_null")]
    pub p99: f64,
    /// Largest sample.
    #[serde(with = "nan_as_null")]
    pub max: f64,
}

impl Stats {
    /// The summary of an empty sample (n = 0, every figure NaN).
    pub const EMPTY: Stats = Stats {
        n: 0,
        mean: f64::NAN,
        variance: f64::NAN,
        p50: f64::NAN,
        p99: f64::NAN,
        max: f64::NAN,
    };

    /// Summarises the finite values of `samples` (NaN and infinities are skipped),
    /// by the crate's one rule ([`crate::stats`]).
    pub fn of(samples: impl IntoIterator<Item = f64>) -> Stats {
        let mut xs: Vec<f64> = samples.into_iter().filter(|x| x.is_finite()).collect();
        Summary::of(&mut xs).map_or(Stats::EMPTY, |s| Stats {
            n: s.n,
            mean: s.mean,
            variance: s.variance,
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        })
    }

    /// Whether the sample was empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

/// Ratio `num / den` of two summaries' figures (for "VICS takes k times the
/// policy's time"); NaN where either figure is missing or the denominator is 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StatsRatio {
    /// Ratio of the means.
    #[serde(with = "nan_as_null")]
    pub mean: f64,
    /// Ratio of the variances.
    #[serde(with = "nan_as_null")]
    pub variance: f64,
    /// Ratio of the medians.
    #[serde(with = "nan_as_null")]
    pub p50: f64,
    /// Ratio of the 99th percentiles.
    #[serde(with = "nan_as_null")]
    pub p99: f64,
    /// Ratio of the maxima.
    #[serde(with = "nan_as_null")]
    pub max: f64,
}

impl StatsRatio {
    /// Figure by figure `num / den`.
    pub fn of(num: &Stats, den: &Stats) -> StatsRatio {
        let r = |a: f64, b: f64| if b != 0.0 { a / b } else { f64::NAN };
        StatsRatio {
            mean: r(num.mean, den.mean),
            variance: r(num.variance, den.variance),
            p50: r(num.p50, den.p50),
            p99: r(num.p99, den.p99),
            max: r(num.max, den.max),
        }
    }
}

/// Serde helpers writing a non-finite float as JSON `null` (JSON has no NaN)
/// and reading `null` back as NaN; use as `#[serde(with = "nan_as_null")]`.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `x`, or `null` when it is not finite.
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }

    /// Reads a number, or `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_sample_gives_known_figures() {
        // 1..=100 shuffled, plus NaNs that must be ignored.
        let mut xs: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        xs.insert(10, f64::NAN);
        xs.push(f64::INFINITY);
        let s = Stats::of(xs);
        assert_eq!(s.n, 100);
        assert_eq!(s.mean, 50.5);
        assert!((s.variance - 833.25).abs() < 1e-9, "{}", s.variance);
        assert_eq!(s.p50, 50.0);
        assert_eq!(s.p99, 99.0);
        assert_eq!(s.max, 100.0);
    }

    #[test]
    fn small_samples_use_nearest_rank() {
        let s = Stats::of([3.0, 1.0, 2.0, 4.0]);
        assert_eq!((s.p50, s.p99, s.max), (2.0, 4.0, 4.0));
        let one = Stats::of([7.0]);
        assert_eq!(
            (one.mean, one.variance, one.p50, one.p99),
            (7.0, 0.0, 7.0, 7.0)
        );
    }

    #[test]
    fn empty_sample_is_null_in_json_and_reads_back() {
        let s = Stats::of([f64::NAN]);
        assert!(s.is_empty() && s.mean.is_nan());
        let j = serde_json::to_value(s).unwrap();
        assert_eq!(j["n"], 0);
        assert!(j["mean"].is_null() && j["p99"].is_null());
        let back: Stats = serde_json::from_value(j).unwrap();
        assert!(back.max.is_nan() && back.n == 0);
    }

    #[test]
    fn ratio_of_figures() {
        let a = Stats::of([2.0, 4.0]);
        let b = Stats::of([1.0, 2.0]);
        let r = StatsRatio::of(&a, &b);
        assert_eq!((r.mean, r.variance, r.max), (2.0, 4.0, 2.0));
        assert!(StatsRatio::of(&a, &Stats::of([0.0])).mean.is_nan());
        assert!(StatsRatio::of(&a, &Stats::EMPTY).p50.is_nan());
    }
}

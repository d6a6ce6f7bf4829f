//! The crate's one rule for summarising a sample (compute times, latencies, solver gaps):
//! population variance (divide by `n`) and nearest-rank percentiles. The `q`-quantile is
//! the smallest sample with at least a share `q` of the samples at or below it (rank
//! `ceil(q n)`, at least 1), so it is always one of the samples and never interpolated.
//! The offline evaluation ([`crate::eval::ComputeStats`]), the latency report
//! ([`crate::report::Stats`]) and the benchmarks all use it.

/// Sorts a sample ascending (total order: NaN last), as [`nearest_rank`] expects.
pub fn sort(samples: &mut [f64]) {
    samples.sort_by(f64::total_cmp);
}

/// The `q`-quantile (`q` in [0, 1]) of an ascending sample by the nearest-rank rule; NaN
/// for an empty sample.
pub fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let rank = (q * n as f64).ceil();
    // `as` saturates: NaN and negative ranks become 0, huge ones usize::MAX.
    sorted[(rank as usize).clamp(1, n) - 1]
}

/// Size, mean, population variance, median, 99th percentile and maximum of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of samples.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Population variance (mean squared deviation).
    pub variance: f64,
    /// Median (nearest rank).
    pub p50: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Largest sample.
    pub max: f64,
}

impl Summary {
    /// Summary of `samples`, sorting the slice in place; `None` when it is empty.
    pub fn of(samples: &mut [f64]) -> Option<Summary> {
        sort(samples);
        Self::of_sorted(samples)
    }

    /// Summary of an ascending sample; `None` when it is empty.
    pub fn of_sorted(sorted: &[f64]) -> Option<Summary> {
        let last = *sorted.last()?;
        let n = sorted.len() as f64;
        let mean = sorted.iter().sum::<f64>() / n;
        let variance = sorted.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        Some(Summary {
            n: sorted.len(),
            mean,
            variance,
            p50: nearest_rank(sorted, 0.50),
            p99: nearest_rank(sorted, 0.99),
            max: last,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_is_always_a_sample() {
        let x: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(nearest_rank(&x, 0.5), 50.0);
        assert_eq!(nearest_rank(&x, 0.99), 99.0);
        assert_eq!(nearest_rank(&x, 0.991), 100.0);
        assert_eq!(nearest_rank(&x, 0.0), 1.0);
        assert_eq!(nearest_rank(&x, 1.0), 100.0);
        assert_eq!(nearest_rank(&[3.0], 0.99), 3.0);
        // Four samples: the median is the second, not an interpolation.
        assert_eq!(nearest_rank(&[1.0, 2.0, 3.0, 4.0], 0.5), 2.0);
        assert!(nearest_rank(&[], 0.5).is_nan());
        assert_eq!(nearest_rank(&x, f64::NAN), 1.0);
    }

    #[test]
    fn summary_of_a_known_sample() {
        let mut x: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let s = Summary::of(&mut x).unwrap();
        assert_eq!((s.n, s.mean), (100, 50.5));
        assert!((s.variance - 833.25).abs() < 1e-9);
        assert_eq!((s.p50, s.p99, s.max), (50.0, 99.0, 100.0));
        assert_eq!(x[0], 1.0, "sorted in place");
        assert!(Summary::of(&mut []).is_none());
        let one = Summary::of(&mut [7.0]).unwrap();
        assert_eq!((one.variance, one.p50, one.p99), (0.0, 7.0, 7.0));
    }
}

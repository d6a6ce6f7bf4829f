//! A bounded summary of cycle latencies for a long-running `serve`: a fixed-bucket
//! histogram (log-spaced, 20 buckets per decade from 1 µs to 100 s, so a quantile is within
//! 12% of the true value) plus the exact count, sum and maximum. Memory does not grow with
//! the number of cycles.

/// Smallest bucket edge (s).
const LOWEST_S: f64 = 1e-6;
/// Buckets per factor of ten.
const PER_DECADE: usize = 20;
/// Decades covered above [`LOWEST_S`].
const DECADES: usize = 8;
/// Buckets: one below [`LOWEST_S`], the log-spaced ones, one above the top.
const BUCKETS: usize = PER_DECADE * DECADES + 2;

/// Histogram of latencies (s) with exact count, sum and max.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    count: u64,
    sum_s: f64,
    max_s: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS],
            count: 0,
            sum_s: 0.0,
            max_s: 0.0,
        }
    }
}

/// Upper edge of log bucket `k` (1-based among the log-spaced ones).
fn upper_edge_s(k: usize) -> f64 {
    LOWEST_S * 10f64.powf(k as f64 / PER_DECADE as f64)
}

fn bucket_of(latency_s: f64) -> usize {
    if latency_s.is_nan() || latency_s < LOWEST_S {
        return 0;
    }
    let k = ((latency_s / LOWEST_S).log10() * PER_DECADE as f64).floor() as usize + 1;
    k.min(BUCKETS - 1)
}

impl LatencyHistogram {
    /// Adds one latency (s); negative or NaN ones count in the lowest bucket.
    pub fn add(&mut self, latency_s: f64) {
        self.counts[bucket_of(latency_s)] += 1;
        self.count += 1;
        if latency_s.is_finite() {
            self.sum_s += latency_s.max(0.0);
            self.max_s = self.max_s.max(latency_s);
        }
    }

    /// Latencies added.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Exact largest latency (s); 0 when empty.
    pub fn max_s(&self) -> f64 {
        self.max_s
    }

    /// Exact mean (s); `None` when empty.
    pub fn mean_s(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum_s / self.count as f64)
    }

    /// The `q` quantile (0..=1) as the upper edge of the bucket holding it, capped at the
    /// exact max (s); `None` when empty.
    pub fn quantile_s(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let edge = if k == 0 { LOWEST_S } else { upper_edge_s(k) };
                return Some(edge.min(self.max_s));
            }
        }
        Some(self.max_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_within_a_bucket_and_exact_max() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_s(0.5), None);
        // 1..=1000 µs.
        for k in 1..=1000 {
            h.add(k as f64 * 1e-6);
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.max_s(), 1e-3);
        let p50 = h.quantile_s(0.5).unwrap();
        let p99 = h.quantile_s(0.99).unwrap();
        assert!((500e-6..=500e-6 * 1.13).contains(&p50), "{p50}");
        assert!((990e-6..=1e-3).contains(&p99), "{p99}");
        assert!((h.mean_s().unwrap() - 500.5e-6).abs() < 1e-12);
        h.add(1e9);
        assert_eq!(h.max_s(), 1e9);
        h.add(f64::NAN);
        assert_eq!(h.count(), 1002);
    }
}

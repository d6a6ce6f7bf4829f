//! Dense Cholesky factorisation of the small symmetric systems of block Newton.

/// In-place Cholesky of a symmetric `m x m` matrix (lower triangle `L`, row-major);
/// false if not positive definite.
pub fn cholesky_in_place(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let d = a[j * m + j] - dot4(&a[j * m..j * m + j], &a[j * m..j * m + j]);
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let (upper, lower) = a.split_at_mut(i * m);
            let row_j = &upper[j * m..j * m + j];
            let s = lower[j] - dot4(&lower[..j], row_j);
            lower[j] = s / d;
        }
    }
    true
}

/// Dot product with four independent accumulators (the one-accumulator loop is bound by
/// the latency of the additions).
#[inline]
fn dot4(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (mut s0, mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0, 0.0);
    let chunks = n / 4;
    for c in 0..chunks {
        let k = 4 * c;
        s0 += x[k] * y[k];
        s1 += x[k + 1] * y[k + 1];
        s2 += x[k + 2] * y[k + 2];
        s3 += x[k + 3] * y[k + 3];
    }
    for k in 4 * chunks..n {
        s0 += x[k] * y[k];
    }
    (s0 + s1) + (s2 + s3)
}

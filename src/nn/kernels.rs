//! Single-observation forward kernel (the real-time path): no allocation, cache-friendly.
//!
//! Layer `l` is stored as `W` (out x in, column-major, i.e. for each input `j` a contiguous run
//! of `out` weights) followed by the bias. The matrix-vector product is computed in "axpy" form,
//! `y = b + sum_j x_j * W[:, j]`, over blocks of 32/16/8 outputs held in registers, with two
//! interleaved accumulator sets for instruction-level parallelism; no horizontal reductions are
//! needed. The code is generic and autovectorised; AVX-512 (64-output blocks) and AVX2+FMA
//! instances are selected at run time when the CPU supports them, so no `-C target-cpu` flag
//! is required.

use super::activation::{madd, tanh_with};

/// Outputs `col0..col0+BW` of one dense layer.
#[inline(always)]
fn block<const BW: usize, const FMA: bool>(
    w: &[f32],
    n_out: usize,
    col0: usize,
    x: &[f32],
    bias: &[f32],
    y: &mut [f32],
) {
    let mut a0 = [0.0f32; BW];
    let mut a1 = [0.0f32; BW];
    for (rows, xs) in w.chunks_exact(2 * n_out).zip(x.chunks_exact(2)) {
        let r0 = &rows[col0..col0 + BW];
        let r1 = &rows[n_out + col0..n_out + col0 + BW];
        for k in 0..BW {
            a0[k] = madd::<FMA>(xs[0], r0[k], a0[k]);
            a1[k] = madd::<FMA>(xs[1], r1[k], a1[k]);
        }
    }
    if x.len() % 2 == 1 {
        let j = x.len() - 1;
        let r = &w[j * n_out + col0..j * n_out + col0 + BW];
        for k in 0..BW {
            a0[k] = madd::<FMA>(x[j], r[k], a0[k]);
        }
    }
    let b = &bias[col0..col0 + BW];
    let yb = &mut y[col0..col0 + BW];
    for k in 0..BW {
        yb[k] = b[k] + (a0[k] + a1[k]);
    }
}

/// Dot product with 16 independent partial sums (used for single-output layers).
#[inline(always)]
fn dot<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let ca = a.chunks_exact(16);
    let cb = b.chunks_exact(16);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..16 {
            acc[k] = madd::<FMA>(x[k], y[k], acc[k]);
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail = madd::<FMA>(*x, *y, tail);
    }
    acc.iter().sum::<f32>() + tail
}

/// `y = b + W x` for one layer; `w` holds `y.len() * x.len()` weights (see module docs).
#[inline(always)]
fn dense<const FMA: bool, const WIDE: bool>(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n_out = y.len();
    if n_out == 1 {
        y[0] = bias[0] + dot::<FMA>(w, x);
        return;
    }
    // Widest blocks first (64 only where 512-bit registers exist), then narrower ones.
    let mut col = if WIDE {
        blocks::<64, FMA>(w, 0, x, bias, y)
    } else {
        0
    };
    col = blocks::<32, FMA>(w, col, x, bias, y);
    col = blocks::<16, FMA>(w, col, x, bias, y);
    col = blocks::<8, FMA>(w, col, x, bias, y);
    blocks::<1, FMA>(w, col, x, bias, y);
}

/// Computes as many whole `BW`-wide output blocks as fit from `col` on; returns the next column.
#[inline(always)]
fn blocks<const BW: usize, const FMA: bool>(
    w: &[f32],
    mut col: usize,
    x: &[f32],
    bias: &[f32],
    y: &mut [f32],
) -> usize {
    let n_out = y.len();
    while col + BW <= n_out {
        block::<BW, FMA>(w, n_out, col, x, bias, y);
        col += BW;
    }
    col
}

/// Arguments of one single-observation forward pass (see [`forward_one`]).
pub(crate) struct Job<'a> {
    /// Flat parameter vector of [`super::Mlp`].
    pub params: &'a [f32],
    /// Layer widths.
    pub sizes: &'a [usize],
    /// The observation.
    pub x: &'a [f32],
    /// Scratch, at least as long as the widest layer.
    pub buf_a: &'a mut [f32],
    /// Scratch, at least as long as the widest layer.
    pub buf_b: &'a mut [f32],
    /// Output, as long as the output layer.
    pub out: &'a mut [f32],
}

#[inline(always)]
fn forward_generic<const FMA: bool, const WIDE: bool>(job: Job<'_>) {
    let Job {
        params,
        sizes,
        x,
        buf_a,
        buf_b,
        out,
    } = job;
    let n_layers = sizes.len() - 1;
    let mut offset = 0;
    // The input of layer l is `x` (l = 0) or buffer a/b alternately.
    for l in 0..n_layers {
        let (n_in, n_out) = (sizes[l], sizes[l + 1]);
        let w = &params[offset..offset + n_in * n_out];
        let b = &params[offset + n_in * n_out..offset + n_in * n_out + n_out];
        offset += n_in * n_out + n_out;
        let last = l + 1 == n_layers;
        let (src, dst): (&[f32], &mut [f32]) = match (l, l % 2, last) {
            (0, _, true) => (x, &mut out[..]),
            (0, _, false) => (x, &mut buf_a[..n_out]),
            (_, 1, true) => (&buf_a[..n_in], &mut out[..]),
            (_, 1, false) => (&buf_a[..n_in], &mut buf_b[..n_out]),
            (_, _, true) => (&buf_b[..n_in], &mut out[..]),
            (_, _, false) => (&buf_b[..n_in], &mut buf_a[..n_out]),
        };
        dense::<FMA, WIDE>(w, b, src, dst);
        if !last {
            for v in dst.iter_mut() {
                *v = tanh_with::<FMA>(*v);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn forward_avx2(job: Job<'_>) {
    forward_generic::<true, false>(job);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn forward_avx512(job: Job<'_>) {
    forward_generic::<true, true>(job);
}

/// Which compiled instance of the kernel to run (tests check every available one).
#[cfg(test)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    /// Plain code (SSE2 on x86-64), no FMA.
    Portable,
    /// AVX2 + FMA, 256-bit vectors.
    Avx2,
    /// AVX-512F, 512-bit vectors.
    Avx512,
}

/// The instances this CPU can run, best first.
#[cfg(test)]
pub(crate) fn available_isas() -> Vec<Isa> {
    let mut v = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
            v.push(Isa::Avx512);
        }
        if avx2 {
            v.push(Isa::Avx2);
        }
    }
    v.push(Isa::Portable);
    v
}

/// Runs one forward pass with the given instance. Panics if the CPU lacks its features.
#[cfg(test)]
pub(crate) fn forward_with(isa: Isa, job: Job<'_>) {
    match isa {
        Isa::Portable => forward_generic::<false, false>(job),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            assert!(
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            );
            // SAFETY: the required CPU features were checked just above.
            unsafe { forward_avx2(job) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            assert!(
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            );
            // SAFETY: the required CPU features were checked just above.
            unsafe { forward_avx512(job) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => forward_generic::<false, false>(job),
    }
}

/// Full MLP forward pass for one observation (tanh hidden layers, linear output) with the
/// best instance for this CPU (feature detection is a cached atomic load per call).
pub(crate) fn forward_one(job: Job<'_>) {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: avx512f, avx2 and fma were detected just above.
            unsafe { forward_avx512(job) };
            return;
        }
        if avx2 {
            // SAFETY: avx2 and fma were detected just above.
            unsafe { forward_avx2(job) };
            return;
        }
    }
    forward_generic::<false, false>(job);
}

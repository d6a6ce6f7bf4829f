//! Dense layers over a batch stored one sample per column (`in x batch`), without packing:
//! the set network's real-time path ([`super::SetNet::forward_inference`]).
//!
//! A sample's input may come in two pieces (the set encoder's `[x_owner, r_pair]` is read
//! straight from the element's and the pair's rows, never copied together). Every output is
//! `b + (sum_k w_k x_k)`, the sum a chain of multiply-adds over the inputs in order from zero
//! (fused when the CPU has FMA), the bias added last: exactly the arithmetic of the
//! matrixmultiply kernels behind [`super::Mlp::forward`], so training and the real-time path
//! give the same bits on x86-64 with AVX2 and FMA (tested; elsewhere the portable instance
//! agrees to rounding). Blocks of up to 32 outputs for two samples at a time stay in
//! registers; the weights (column-major, `out x in`) stream from L1.

use super::activation::{madd, tanh_in_place};

/// One dense layer's parameters: `w` is `n_out x n_in` column-major, then `bias` (`n_out`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dense<'a> {
    /// Weights, column-major `n_out x n_in`.
    pub w: &'a [f32],
    /// Bias, `n_out`.
    pub bias: &'a [f32],
}

impl Dense<'_> {
    fn n_out(&self) -> usize {
        self.bias.len()
    }
}

/// Input `k` of a sample given in two pieces.
#[inline(always)]
fn input_at((first, second): (&[f32], &[f32]), k: usize) -> f32 {
    if k < first.len() {
        first[k]
    } else {
        second[k - first.len()]
    }
}

/// Outputs `row0..row0 + BW` of samples `cols` (`P` of them) into `out` (`n_out x batch`).
#[inline(always)]
fn block<const BW: usize, const P: usize, const FMA: bool>(
    layer: Dense<'_>,
    row0: usize,
    inputs: [(&[f32], &[f32]); P],
    cols: [usize; P],
    out: &mut [f32],
) {
    let n_out = layer.n_out();
    let mut acc = [[0.0f32; BW]; P];
    let n_in = inputs[0].0.len() + inputs[0].1.len();
    for k in 0..n_in {
        let wk = &layer.w[k * n_out + row0..k * n_out + row0 + BW];
        for p in 0..P {
            let x = input_at(inputs[p], k);
            for r in 0..BW {
                acc[p][r] = madd::<FMA>(wk[r], x, acc[p][r]);
            }
        }
    }
    let b = &layer.bias[row0..row0 + BW];
    for p in 0..P {
        let y = &mut out[cols[p] * n_out + row0..cols[p] * n_out + row0 + BW];
        for r in 0..BW {
            y[r] = acc[p][r] + b[r];
        }
    }
}

/// All outputs of `P` samples, widest blocks first.
#[inline(always)]
fn samples<const P: usize, const FMA: bool>(
    layer: Dense<'_>,
    inputs: [(&[f32], &[f32]); P],
    cols: [usize; P],
    out: &mut [f32],
) {
    let n_out = layer.n_out();
    let mut row = 0;
    while row + 32 <= n_out {
        block::<32, P, FMA>(layer, row, inputs, cols, out);
        row += 32;
    }
    while row + 8 <= n_out {
        block::<8, P, FMA>(layer, row, inputs, cols, out);
        row += 8;
    }
    while row < n_out {
        block::<1, P, FMA>(layer, row, inputs, cols, out);
        row += 1;
    }
}

/// The portable instance (no fused multiply-adds; any CPU).
fn dense_portable<'x>(
    layer: Dense<'_>,
    batch: usize,
    input: &impl Fn(usize) -> (&'x [f32], &'x [f32]),
    out: &mut [f32],
) {
    let mut col = 0;
    while col + 2 <= batch {
        samples::<2, false>(layer, [input(col), input(col + 1)], [col, col + 1], out);
        col += 2;
    }
    if col < batch {
        samples::<1, false>(layer, [input(col)], [col], out);
    }
}

/// The AVX2 + FMA instance: the portable code's arithmetic, fused, with the output blocks held in
/// 256-bit registers explicitly (the compiler does not keep `[f32; 8]` blocks of two samples
/// in registers by itself).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Dense;
    use std::arch::x86_64::{
        __m256, _mm256_add_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_setzero_ps,
        _mm256_storeu_ps,
    };

    /// Outputs `row0..row0 + 8 V` of the `P` samples `cols`.
    #[inline(always)]
    unsafe fn block<const V: usize, const P: usize>(
        layer: Dense<'_>,
        row0: usize,
        inputs: [(&[f32], &[f32]); P],
        cols: [usize; P],
        out: &mut [f32],
    ) {
        let n_out = layer.n_out();
        let mut acc = [[_mm256_setzero_ps(); V]; P];
        let n_in = inputs[0].0.len() + inputs[0].1.len();
        for k in 0..n_in {
            let wk = &layer.w[k * n_out + row0..k * n_out + row0 + 8 * V];
            let mut x = [_mm256_setzero_ps(); P];
            for p in 0..P {
                x[p] = _mm256_set1_ps(super::input_at(inputs[p], k));
            }
            for v in 0..V {
                // SAFETY: `wk[8 v..8 v + 8]` is in bounds (a checked slice of 8 V values).
                let wv: __m256 = _mm256_loadu_ps(wk[8 * v..8 * v + 8].as_ptr());
                for p in 0..P {
                    acc[p][v] = _mm256_fmadd_ps(wv, x[p], acc[p][v]);
                }
            }
        }
        let b = &layer.bias[row0..row0 + 8 * V];
        for p in 0..P {
            let y = &mut out[cols[p] * n_out + row0..cols[p] * n_out + row0 + 8 * V];
            for v in 0..V {
                // SAFETY: both slices hold 8 V values, so 8 from 8 v are in bounds.
                let bv = _mm256_loadu_ps(b[8 * v..8 * v + 8].as_ptr());
                _mm256_storeu_ps(
                    y[8 * v..8 * v + 8].as_mut_ptr(),
                    _mm256_add_ps(acc[p][v], bv),
                );
            }
        }
    }

    /// Rows `row..row + 8 V` of every sample, `P` samples at a time (then one at a time).
    #[inline(always)]
    unsafe fn rows<'x, const V: usize, const P: usize>(
        layer: Dense<'_>,
        row: usize,
        batch: usize,
        input: &impl Fn(usize) -> (&'x [f32], &'x [f32]),
        out: &mut [f32],
    ) {
        let mut col = 0;
        while col + P <= batch {
            let inputs = std::array::from_fn(|p| input(col + p));
            let cols = std::array::from_fn(|p| col + p);
            block::<V, P>(layer, row, inputs, cols, out);
            col += P;
        }
        while col < batch {
            block::<V, 1>(layer, row, [input(col)], [col], out);
            col += 1;
        }
    }

    /// [`super::dense_columns`]'s work with AVX2 and FMA: the outputs in blocks of up to
    /// four vectors (32 rows), each block for two or four samples at once so that at least
    /// six independent multiply-add chains are in flight; rows past the last whole vector
    /// (a one-output layer) as scalar chains of eight samples at once.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn dense<'x>(
        layer: Dense<'_>,
        batch: usize,
        input: &impl Fn(usize) -> (&'x [f32], &'x [f32]),
        out: &mut [f32],
    ) {
        let n_out = layer.n_out();
        let (mut row, mut vectors) = (0, n_out / 8);
        // SAFETY (all kernel calls below): this function is only entered once AVX2 and FMA
        // were detected, and the kernels index only through checked slices.
        while vectors > 0 {
            let v = vectors.min(4);
            unsafe {
                match v {
                    4 => rows::<4, 2>(layer, row, batch, input, out),
                    3 => rows::<3, 2>(layer, row, batch, input, out),
                    2 => rows::<2, 4>(layer, row, batch, input, out),
                    _ => rows::<1, 4>(layer, row, batch, input, out),
                }
            }
            row += 8 * v;
            vectors -= v;
        }
        for r in row..n_out {
            let mut col = 0;
            while col + 8 <= batch {
                let inputs = std::array::from_fn(|p| input(col + p));
                let cols = std::array::from_fn(|p| col + p);
                super::block::<1, 8, true>(layer, r, inputs, cols, out);
                col += 8;
            }
            while col < batch {
                super::block::<1, 1, true>(layer, r, [input(col)], [col], out);
                col += 1;
            }
        }
    }
}

/// `out[:, j] = W [a_j; b_j] + bias` for the `batch` samples `input(j) = (a_j, b_j)` (the two
/// pieces together `n_in` long), then tanh when `hidden`. `out` is `n_out x batch`.
/// Panics if the pieces' lengths do not match the weights or `out` is not `n_out x batch`.
pub(crate) fn dense_columns<'x>(
    layer: Dense<'_>,
    batch: usize,
    input: impl Fn(usize) -> (&'x [f32], &'x [f32]),
    hidden: bool,
    out: &mut [f32],
) {
    let n_out = layer.n_out();
    assert_eq!(out.len(), n_out * batch, "dense_columns: output shape");
    assert_eq!(layer.w.len() % n_out.max(1), 0, "dense_columns: weights");
    let n_in = layer.w.len() / n_out.max(1);
    if batch > 0 && n_out > 0 {
        // Every sample must split its input the same way (the kernels read the pieces of a
        // block's samples in step).
        let split = input(0).0.len();
        let checked = |j: usize| {
            let (a, b) = input(j);
            assert!(
                a.len() == split && a.len() + b.len() == n_in,
                "dense_columns: sample {j} has pieces of {} and {} for {n_in} inputs split at {split}",
                a.len(),
                b.len()
            );
            (a, b)
        };
        #[cfg(target_arch = "x86_64")]
        if fused_instance() {
            // SAFETY: `fused_instance` has just detected AVX2 and FMA.
            unsafe { avx2::dense(layer, batch, &checked, out) };
        } else {
            dense_portable(layer, batch, &checked, out);
        }
        #[cfg(not(target_arch = "x86_64"))]
        dense_portable(layer, batch, &checked, out);
    }
    if hidden {
        tanh_in_place(out);
    }
}

/// Whether [`dense_columns`] runs its fused (AVX2 + FMA) instance on this CPU: then its
/// outputs are the training forward's bits; elsewhere they agree to rounding (the portable
/// instance does not fuse, matrixmultiply may).
pub(crate) fn fused_instance() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Mlp;
    use nalgebra::DMatrix;
    use rand::SeedableRng;

    #[test]
    fn gives_the_same_bits_as_the_training_forward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for sizes in [[25usize, 32, 24], [58, 48, 1], [3, 9, 17]] {
            let mlp = Mlp::new_orthogonal(&sizes, 1.0, &mut rng).unwrap();
            for batch in [1usize, 2, 7, 40] {
                let x = DMatrix::<f32>::from_fn(batch, sizes[0], |i, j| {
                    ((i * 7 + j * 3) as f32 * 0.37).sin() * 2.0
                });
                let mut cache = crate::nn::ForwardCache::default();
                let expected = mlp.forward(&x, &mut cache).clone();
                let xt = x.transpose();
                let split = sizes[0] / 3;
                let mut h = vec![0.0; sizes[1] * batch];
                dense_columns(
                    mlp.dense(0),
                    batch,
                    |j| {
                        let col = &xt.as_slice()[j * sizes[0]..(j + 1) * sizes[0]];
                        col.split_at(split)
                    },
                    true,
                    &mut h,
                );
                let mut y = vec![0.0; sizes[2] * batch];
                dense_columns(
                    mlp.dense(1),
                    batch,
                    |j| (&h[j * sizes[1]..(j + 1) * sizes[1]], &[]),
                    false,
                    &mut y,
                );
                for i in 0..batch {
                    for o in 0..sizes[2] {
                        let (got, want) = (y[i * sizes[2] + o], expected[(i, o)]);
                        if fused_instance() {
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{sizes:?} batch {batch} sample {i} output {o}"
                            );
                        } else {
                            assert!((got - want).abs() < 1e-5, "{got} against {want}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_portable_instance_agrees_to_rounding() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mlp = Mlp::new_orthogonal(&[25, 24], 1.0, &mut rng).unwrap();
        let batch = 9;
        let x: Vec<f32> = (0..25 * batch).map(|i| (i as f32 * 0.61).cos()).collect();
        let input = |j: usize| x[j * 25..(j + 1) * 25].split_at(10);
        let (mut fast, mut portable) = (vec![0.0; 24 * batch], vec![0.0; 24 * batch]);
        dense_columns(mlp.dense(0), batch, input, false, &mut fast);
        dense_portable(mlp.dense(0), batch, &input, &mut portable);
        for (a, b) in fast.iter().zip(&portable) {
            assert!((a - b).abs() < 1e-5, "{a} against {b}");
        }
        assert!(fast.iter().any(|v| v.abs() > 0.1));
    }
}

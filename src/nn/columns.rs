//! Dense layers over a batch stored one sample per column (`in x batch`), without packing:
//! the set network's real-time path ([`super::SetNet::forward_inference`]).
//!
//! Every output is `b + (sum_k w_k x_k)`, the sum a chain of multiply-adds over the inputs in
//! order from zero (fused when the CPU has FMA), the bias added last: exactly the arithmetic
//! of the matrixmultiply kernels behind [`super::Mlp::forward`], so training and the
//! real-time path give the same bits on x86-64 with AVX2 and FMA (tested; elsewhere the
//! portable instance agrees to rounding). Because the chain runs in input order, it can be
//! cut: [`partial_columns`] sums the first inputs, [`dense_columns_from`] goes on from those
//! partial sums over the rest, with the same bits as one chain. The set encoder uses this to
//! take the owner's share of its first layer once per vehicle instead of once per pair.
//! Blocks of up to 32 outputs for two samples at a time stay in registers; the weights
//! (column-major, `out x in`) stream from L1.

use super::activation::{madd, tanh_in_place};
use std::ops::Range;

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

    fn n_in(&self) -> usize {
        self.w.len() / self.n_out().max(1)
    }

    /// The product over this layer's inputs `inputs`, with the bias added when `with_bias`.
    /// Panics if the weights are not whole columns or `inputs` is not within them.
    fn part(&self, inputs: Range<usize>, with_bias: bool) -> Part<'_> {
        let (n_out, n_in) = (self.n_out(), self.n_in());
        assert_eq!(self.w.len() % n_out.max(1), 0, "dense columns: weights");
        assert!(
            inputs.start <= inputs.end && inputs.end <= n_in,
            "dense columns: inputs {inputs:?} of {n_in}"
        );
        Part {
            w: &self.w[inputs.start * n_out..inputs.end * n_out],
            n_out,
            bias: with_bias.then_some(self.bias),
        }
    }
}

/// The product of a layer over a run of its inputs: the run's weight columns (`n_out`
/// values each), and the bias when the run is the last.
#[derive(Debug, Clone, Copy)]
struct Part<'a> {
    w: &'a [f32],
    n_out: usize,
    bias: Option<&'a [f32]>,
}

/// Outputs `row0..row0 + BW` of samples `cols` (`P` of them) into `out` (`n_out x batch`):
/// the chain over `inputs`, from the samples' `starts` when `START`, else from zero.
#[inline(always)]
fn block<const BW: usize, const P: usize, const FMA: bool, const START: bool>(
    part: Part<'_>,
    row0: usize,
    inputs: [&[f32]; P],
    starts: [&[f32]; P],
    cols: [usize; P],
    out: &mut [f32],
) {
    let n_out = part.n_out;
    let mut acc = [[0.0f32; BW]; P];
    if START {
        for p in 0..P {
            acc[p].copy_from_slice(&starts[p][row0..row0 + BW]);
        }
    }
    for k in 0..inputs[0].len() {
        let wk = &part.w[k * n_out + row0..k * n_out + row0 + BW];
        for p in 0..P {
            let x = inputs[p][k];
            for r in 0..BW {
                acc[p][r] = madd::<FMA>(wk[r], x, acc[p][r]);
            }
        }
    }
    for p in 0..P {
        let y = &mut out[cols[p] * n_out + row0..cols[p] * n_out + row0 + BW];
        match part.bias {
            Some(b) => {
                for r in 0..BW {
                    y[r] = acc[p][r] + b[row0 + r];
                }
            }
            None => y.copy_from_slice(&acc[p]),
        }
    }
}

/// All outputs of `P` samples, widest blocks first.
#[inline(always)]
fn samples<const P: usize, const FMA: bool, const START: bool>(
    part: Part<'_>,
    inputs: [&[f32]; P],
    starts: [&[f32]; P],
    cols: [usize; P],
    out: &mut [f32],
) {
    let n_out = part.n_out;
    let mut row = 0;
    while row + 32 <= n_out {
        block::<32, P, FMA, START>(part, row, inputs, starts, cols, out);
        row += 32;
    }
    while row + 8 <= n_out {
        block::<8, P, FMA, START>(part, row, inputs, starts, cols, out);
        row += 8;
    }
    while row < n_out {
        block::<1, P, FMA, START>(part, row, inputs, starts, cols, out);
        row += 1;
    }
}

/// The portable instance (no fused multiply-adds; any CPU).
fn run_portable<'x, 's, const START: bool>(
    part: Part<'_>,
    batch: usize,
    start: &impl Fn(usize) -> &'s [f32],
    input: &impl Fn(usize) -> &'x [f32],
    out: &mut [f32],
) {
    let mut col = 0;
    while col + 2 <= batch {
        let (inputs, starts) = ([input(col), input(col + 1)], [start(col), start(col + 1)]);
        samples::<2, false, START>(part, inputs, starts, [col, col + 1], out);
        col += 2;
    }
    if col < batch {
        samples::<1, false, START>(part, [input(col)], [start(col)], [col], out);
    }
}

/// The AVX2 + FMA instance: the portable code's arithmetic, fused, with the output blocks held in
/// 256-bit registers explicitly (the compiler does not keep `[f32; 8]` blocks of two samples
/// in registers by itself).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Part;
    use std::arch::x86_64::{
        __m256, _mm256_add_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_setzero_ps,
        _mm256_storeu_ps,
    };

    /// Outputs `row0..row0 + 8 V` of the `P` samples `cols`.
    #[inline(always)]
    unsafe fn block<const V: usize, const P: usize, const START: bool>(
        part: Part<'_>,
        row0: usize,
        inputs: [&[f32]; P],
        starts: [&[f32]; P],
        cols: [usize; P],
        out: &mut [f32],
    ) {
        let n_out = part.n_out;
        let mut acc = [[_mm256_setzero_ps(); V]; P];
        if START {
            for p in 0..P {
                let s = &starts[p][row0..row0 + 8 * V];
                for v in 0..V {
                    // SAFETY: `s` holds 8 V values, so 8 from 8 v are in bounds.
                    acc[p][v] = _mm256_loadu_ps(s[8 * v..8 * v + 8].as_ptr());
                }
            }
        }
        for k in 0..inputs[0].len() {
            let wk = &part.w[k * n_out + row0..k * n_out + row0 + 8 * V];
            let mut x = [_mm256_setzero_ps(); P];
            for p in 0..P {
                x[p] = _mm256_set1_ps(inputs[p][k]);
            }
            for v in 0..V {
                // SAFETY: `wk[8 v..8 v + 8]` is in bounds (a checked slice of 8 V values).
                let wv: __m256 = _mm256_loadu_ps(wk[8 * v..8 * v + 8].as_ptr());
                for p in 0..P {
                    acc[p][v] = _mm256_fmadd_ps(wv, x[p], acc[p][v]);
                }
            }
        }
        for p in 0..P {
            let y = &mut out[cols[p] * n_out + row0..cols[p] * n_out + row0 + 8 * V];
            for v in 0..V {
                let value = match part.bias {
                    Some(b) => {
                        let b = &b[row0..row0 + 8 * V];
                        // SAFETY: `b` holds 8 V values, so 8 from 8 v are in bounds.
                        _mm256_add_ps(acc[p][v], _mm256_loadu_ps(b[8 * v..8 * v + 8].as_ptr()))
                    }
                    None => acc[p][v],
                };
                // SAFETY: `y` holds 8 V values, so 8 from 8 v are in bounds.
                _mm256_storeu_ps(y[8 * v..8 * v + 8].as_mut_ptr(), value);
            }
        }
    }

    /// Rows `row..row + 8 V` of every sample, `P` samples at a time (then one at a time).
    #[inline(always)]
    unsafe fn rows<'x, 's, const V: usize, const P: usize, const START: bool>(
        part: Part<'_>,
        row: usize,
        batch: usize,
        start: &impl Fn(usize) -> &'s [f32],
        input: &impl Fn(usize) -> &'x [f32],
        out: &mut [f32],
    ) {
        let mut col = 0;
        while col + P <= batch {
            let inputs = std::array::from_fn(|p| input(col + p));
            let starts = std::array::from_fn(|p| start(col + p));
            let cols = std::array::from_fn(|p| col + p);
            block::<V, P, START>(part, row, inputs, starts, cols, out);
            col += P;
        }
        while col < batch {
            block::<V, 1, START>(part, row, [input(col)], [start(col)], [col], out);
            col += 1;
        }
    }

    /// [`super::run`]'s work with AVX2 and FMA: the outputs in blocks of up to four vectors
    /// (32 rows), each block for two or four samples at once so that at least six
    /// independent multiply-add chains are in flight; rows past the last whole vector (a
    /// one-output layer) as scalar chains of eight samples at once.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn run<'x, 's, const START: bool>(
        part: Part<'_>,
        batch: usize,
        start: &impl Fn(usize) -> &'s [f32],
        input: &impl Fn(usize) -> &'x [f32],
        out: &mut [f32],
    ) {
        let n_out = part.n_out;
        let (mut row, mut vectors) = (0, n_out / 8);
        // SAFETY (all kernel calls below): this function is only entered once AVX2 and FMA
        // were detected, and the kernels index only through checked slices.
        while vectors > 0 {
            let v = vectors.min(4);
            unsafe {
                match v {
                    4 => rows::<4, 2, START>(part, row, batch, start, input, out),
                    3 => rows::<3, 2, START>(part, row, batch, start, input, out),
                    2 => rows::<2, 4, START>(part, row, batch, start, input, out),
                    _ => rows::<1, 4, START>(part, row, batch, start, input, out),
                }
            }
            row += 8 * v;
            vectors -= v;
        }
        for r in row..n_out {
            let mut col = 0;
            while col + 8 <= batch {
                let inputs = std::array::from_fn(|p| input(col + p));
                let starts = std::array::from_fn(|p| start(col + p));
                let cols = std::array::from_fn(|p| col + p);
                super::block::<1, 8, true, START>(part, r, inputs, starts, cols, out);
                col += 8;
            }
            while col < batch {
                super::block::<1, 1, true, START>(part, r, [input(col)], [start(col)], [col], out);
                col += 1;
            }
        }
    }
}

/// Checks the shapes, then runs the fused or the portable instance.
fn run<'x, 's, const START: bool>(
    part: Part<'_>,
    batch: usize,
    start: impl Fn(usize) -> &'s [f32],
    input: impl Fn(usize) -> &'x [f32],
    out: &mut [f32],
) {
    let n_out = part.n_out;
    assert_eq!(out.len(), n_out * batch, "dense columns: output shape");
    if batch == 0 || n_out == 0 {
        return;
    }
    let n_in = part.w.len() / n_out;
    // The kernels index through these, so a wrong length panics here, not as a bad read.
    let input = |j: usize| {
        let x = input(j);
        assert_eq!(
            x.len(),
            n_in,
            "dense columns: sample {j} has {} inputs for {n_in}",
            x.len()
        );
        x
    };
    let start = |j: usize| {
        let s = if START { start(j) } else { &[][..] };
        assert!(
            !START || s.len() == n_out,
            "dense columns: sample {j}'s partial sums"
        );
        s
    };
    #[cfg(target_arch = "x86_64")]
    if fused_instance() {
        // SAFETY: `fused_instance` has just detected AVX2 and FMA.
        unsafe { avx2::run::<START>(part, batch, &start, &input, out) };
        return;
    }
    run_portable::<START>(part, batch, &start, &input, out);
}

/// `out[:, j] = W x_j + bias` for the `batch` samples `input(j) = x_j`, then tanh when
/// `hidden`. `out` is `n_out x batch`. Panics if an input's length does not match the
/// weights or `out` is not `n_out x batch`.
pub(crate) fn dense_columns<'x>(
    layer: Dense<'_>,
    batch: usize,
    input: impl Fn(usize) -> &'x [f32],
    hidden: bool,
    out: &mut [f32],
) {
    let part = layer.part(0..layer.n_in(), true);
    run::<false>(part, batch, |_| &[], input, out);
    if hidden {
        tanh_in_place(out);
    }
}

/// The partial sums `out[:, j] = W[:, ..first] x_j` over the layer's first `first` inputs
/// (`input(j)` holds those), no bias: the start of [`dense_columns_from`].
/// Panics on shapes that do not match.
pub(crate) fn partial_columns<'x>(
    layer: Dense<'_>,
    first: usize,
    batch: usize,
    input: impl Fn(usize) -> &'x [f32],
    out: &mut [f32],
) {
    run::<false>(layer.part(0..first, false), batch, |_| &[], input, out);
}

/// `out[:, j] = start(j) + W[:, first..] x_j + bias`, the chain of [`partial_columns`]
/// continued over the inputs from `first` on (`input(j)` holds those), then tanh when
/// `hidden`: the same bits as [`dense_columns`] over the whole input.
/// Panics on shapes that do not match.
pub(crate) fn dense_columns_from<'x, 's>(
    layer: Dense<'_>,
    first: usize,
    batch: usize,
    start: impl Fn(usize) -> &'s [f32],
    input: impl Fn(usize) -> &'x [f32],
    hidden: bool,
    out: &mut [f32],
) {
    let part = layer.part(first..layer.n_in(), true);
    run::<true>(part, batch, start, input, out);
    if hidden {
        tanh_in_place(out);
    }
}

/// Whether the dense kernels run their fused (AVX2 + FMA) instance on this CPU: then their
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

    /// Asserts equal bits where the fused instance runs, agreement to rounding elsewhere.
    fn assert_same(got: f32, want: f32, what: &str) {
        if fused_instance() {
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{what}: {got} against {want}"
            );
        } else {
            assert!((got - want).abs() < 1e-5, "{what}: {got} against {want}");
        }
    }

    #[test]
    fn gives_the_same_bits_as_the_training_forward_whole_or_cut() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for sizes in [[25usize, 32, 24], [58, 48, 1], [3, 9, 17], [25, 64, 32]] {
            let mlp = Mlp::new_orthogonal(&sizes, 1.0, &mut rng).unwrap();
            for batch in [1usize, 2, 7, 40] {
                let x = DMatrix::<f32>::from_fn(batch, sizes[0], |i, j| {
                    ((i * 7 + j * 3) as f32 * 0.37).sin() * 2.0
                });
                let mut cache = crate::nn::ForwardCache::default();
                let expected = mlp.forward(&x, &mut cache).clone();
                let xt = x.transpose();
                let col = |j: usize| &xt.as_slice()[j * sizes[0]..(j + 1) * sizes[0]];
                let (mut whole, mut cut) =
                    (vec![0.0; sizes[1] * batch], vec![0.0; sizes[1] * batch]);
                dense_columns(mlp.dense(0), batch, col, true, &mut whole);
                // The first layer cut after a third of its inputs.
                let first = sizes[0] / 3;
                let mut partial = vec![0.0; sizes[1] * batch];
                partial_columns(
                    mlp.dense(0),
                    first,
                    batch,
                    |j| &col(j)[..first],
                    &mut partial,
                );
                dense_columns_from(
                    mlp.dense(0),
                    first,
                    batch,
                    |j| &partial[j * sizes[1]..(j + 1) * sizes[1]],
                    |j| &col(j)[first..],
                    true,
                    &mut cut,
                );
                for (a, b) in whole.iter().zip(&cut) {
                    assert_eq!(a.to_bits(), b.to_bits(), "{sizes:?} cut against whole");
                }
                let mut y = vec![0.0; sizes[2] * batch];
                dense_columns(
                    mlp.dense(1),
                    batch,
                    |j| &whole[j * sizes[1]..(j + 1) * sizes[1]],
                    false,
                    &mut y,
                );
                for i in 0..batch {
                    for o in 0..sizes[2] {
                        let what = format!("{sizes:?} batch {batch} sample {i} output {o}");
                        assert_same(y[i * sizes[2] + o], expected[(i, o)], &what);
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
        let input = |j: usize| &x[j * 25..(j + 1) * 25];
        let (mut fast, mut portable) = (vec![0.0; 24 * batch], vec![0.0; 24 * batch]);
        dense_columns(mlp.dense(0), batch, input, false, &mut fast);
        let layer = mlp.dense(0);
        let part = Part {
            w: layer.w,
            n_out: 24,
            bias: Some(layer.bias),
        };
        run_portable::<false>(part, batch, &|_| &[][..], &input, &mut portable);
        for (a, b) in fast.iter().zip(&portable) {
            assert!((a - b).abs() < 1e-5, "{a} against {b}");
        }
        assert!(fast.iter().any(|v| v.abs() > 0.1));
    }

    #[test]
    #[should_panic(expected = "inputs for")]
    fn refuses_an_input_of_the_wrong_length() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mlp = Mlp::new_orthogonal(&[6, 8], 1.0, &mut rng).unwrap();
        let x = [0.5f32; 5];
        let mut out = vec![0.0; 8];
        dense_columns(mlp.dense(0), 1, |_| &x[..], false, &mut out);
    }
}

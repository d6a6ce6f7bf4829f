//! Fully connected network: tanh hidden layers, linear output, orthogonal initialisation.
//!
//! One implementation serves PPO training (batched [`Mlp::forward`] / [`Mlp::backward`] on
//! `batch x features` nalgebra matrices, products by matrixmultiply), batched inference
//! for model rollouts ([`Mlp::forward_batch`]) and the real-time path ([`Mlp::forward_one`],
//! one observation, no allocation).
//!
//! Parameters live in one flat `Vec<f32>` (so Adam and gradient clipping see one slice), layer
//! after layer: the weight matrix `W_l` (`out x in`, column-major, i.e. nalgebra's layout, which
//! is also the layout the single-observation kernel wants) followed by the bias `b_l` (`out`).
//! A layer computes `y = x W_l^T + b_l` for a batch `x` (`batch x in`).

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};
use rand::Rng;

use super::activation::tanh_in_place;
use super::columns::Dense;
use super::error::NnError;
use super::gemm::{gemm, Operand};
use super::init::orthogonal;
use super::kernels;

/// Gain of the hidden layers' orthogonal initialisation (`sqrt(2)`, the usual PPO choice).
pub const HIDDEN_GAIN: f32 = std::f32::consts::SQRT_2;

/// Multilayer perceptron with tanh hidden activations and a linear output layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    params: Vec<f32>,
    offsets: Vec<usize>,
}

/// Activations kept by [`Mlp::forward`] for [`Mlp::backward`]; allocate once and reuse
/// (buffers are only reallocated when the batch size changes).
#[derive(Debug, Clone, Default)]
pub struct ForwardCache {
    acts: Vec<DMatrix<f32>>,
    deltas: Vec<DMatrix<f32>>,
}

/// Gradient of a scalar loss with respect to all parameters of an [`Mlp`], same flat layout.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpGrads {
    sizes: Vec<usize>,
    data: Vec<f32>,
}

/// Preallocated buffers for [`Mlp::forward_one`] (two vectors as wide as the widest layer).
#[derive(Debug, Clone)]
pub struct InferenceScratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

/// Reusable buffers for [`Mlp::forward_batch`] (forward only, no activations kept).
#[derive(Debug, Clone, Default)]
pub struct BatchScratch {
    a: DMatrix<f32>,
    b: DMatrix<f32>,
}

/// Resizes `m` to `rows x cols` only if its shape differs, reusing the allocation if possible.
/// Contents are unspecified afterwards when the shape changed (zeros in practice).
pub(crate) fn ensure_shape(m: &mut DMatrix<f32>, rows: usize, cols: usize) {
    if m.shape() != (rows, cols) {
        let old = std::mem::replace(m, DMatrix::zeros(0, 0));
        let mut v: Vec<f32> = old.data.into();
        v.clear();
        v.resize(rows * cols, 0.0);
        *m = DMatrix::from_vec(rows, cols, v);
    }
}

fn layer_offsets(sizes: &[usize]) -> (Vec<usize>, usize) {
    let mut offsets = Vec::with_capacity(sizes.len().saturating_sub(1));
    let mut total = 0;
    for w in sizes.windows(2) {
        offsets.push(total);
        total += w[0] * w[1] + w[1];
    }
    (offsets, total)
}

fn validate_sizes(sizes: &[usize]) -> Result<(), NnError> {
    if sizes.len() < 2 || sizes.contains(&0) {
        return Err(NnError::InvalidSizes {
            sizes: sizes.to_vec(),
        });
    }
    Ok(())
}

impl Mlp {
    /// Creates a network with orthogonal weights (gain `sqrt(2)` for hidden layers,
    /// `output_gain` for the last layer, e.g. 0.01 for a policy mean, 1.0 for a value) and zero
    /// biases, drawn from `rng` (use a seeded `rand_chacha` RNG for reproducibility).
    pub fn new_orthogonal<R: Rng + ?Sized>(
        sizes: &[usize],
        output_gain: f32,
        rng: &mut R,
    ) -> Result<Mlp, NnError> {
        validate_sizes(sizes)?;
        let (offsets, total) = layer_offsets(sizes);
        let mut params = vec![0.0f32; total];
        let n_layers = sizes.len() - 1;
        for l in 0..n_layers {
            let (n_in, n_out) = (sizes[l], sizes[l + 1]);
            let gain = if l + 1 == n_layers {
                output_gain
            } else {
                HIDDEN_GAIN
            };
            let w = orthogonal(n_out, n_in, gain, rng);
            params[offsets[l]..offsets[l] + n_in * n_out].copy_from_slice(w.as_slice());
        }
        Ok(Mlp {
            sizes: sizes.to_vec(),
            params,
            offsets,
        })
    }

    /// Builds a network from layer sizes and a flat parameter vector (layout in module docs);
    /// rejects wrong lengths and non-finite values.
    pub fn from_params(sizes: &[usize], params: Vec<f32>) -> Result<Mlp, NnError> {
        validate_sizes(sizes)?;
        let (offsets, total) = layer_offsets(sizes);
        super::error::check_len("parameter vector", total, params.len())?;
        super::error::check_finite("parameter vector", &params)?;
        Ok(Mlp {
            sizes: sizes.to_vec(),
            params,
            offsets,
        })
    }

    /// The same network with `extra` more inputs after the last, their first-layer weights
    /// zero: the same outputs whatever finite values the new inputs hold.
    pub fn with_zero_inputs_appended(&self, extra: usize) -> Result<Mlp, NnError> {
        let mut sizes = self.sizes.clone();
        sizes[0] += extra;
        let (w, _) = self.layer_ranges(0);
        // Weights are column-major `out x in`: the new inputs are `extra` more columns.
        let mut params = Vec::with_capacity(self.params.len() + extra * self.sizes[1]);
        params.extend_from_slice(&self.params[w.clone()]);
        params.resize(params.len() + extra * self.sizes[1], 0.0);
        params.extend_from_slice(&self.params[w.end..]);
        Mlp::from_params(&sizes, params)
    }

    /// Layer widths, input first, output last (e.g. `[16, 128, 128, 16]`).
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Width of the input layer.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Width of the output layer.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Number of weight layers (sizes.len() - 1).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// All parameters as one flat slice (for optimisers and checkpoints).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutable (for optimisers).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    fn layer_ranges(&self, l: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        let o = self.offsets[l];
        (
            o..o + n_in * n_out,
            o + n_in * n_out..o + n_in * n_out + n_out,
        )
    }

    /// Weight matrix of layer `l` (`out x in`). Panics if `l >= num_layers()`.
    pub fn layer_weights(&self, l: usize) -> DMatrixView<'_, f32> {
        let (w, _) = self.layer_ranges(l);
        DMatrixView::from_slice(&self.params[w], self.sizes[l + 1], self.sizes[l])
    }

    /// Weight matrix of layer `l`, mutable. Panics if `l >= num_layers()`.
    pub fn layer_weights_mut(&mut self, l: usize) -> DMatrixViewMut<'_, f32> {
        let (w, _) = self.layer_ranges(l);
        let (rows, cols) = (self.sizes[l + 1], self.sizes[l]);
        DMatrixViewMut::from_slice(&mut self.params[w], rows, cols)
    }

    /// Bias of layer `l`. Panics if `l >= num_layers()`.
    pub fn layer_bias(&self, l: usize) -> &[f32] {
        let (_, b) = self.layer_ranges(l);
        &self.params[b]
    }

    /// Layer `l` for the by-column kernels ([`super::columns`]). Panics if `l >= num_layers()`.
    pub(crate) fn dense(&self, l: usize) -> Dense<'_> {
        let (w, b) = self.layer_ranges(l);
        Dense {
            w: &self.params[w],
            bias: &self.params[b],
        }
    }

    /// Bias of layer `l`, mutable. Panics if `l >= num_layers()`.
    pub fn layer_bias_mut(&mut self, l: usize) -> &mut [f32] {
        let (_, b) = self.layer_ranges(l);
        &mut self.params[b]
    }

    /// `out = input W_l^T + b_l` (tanh applied for hidden layers), `out` resized if needed.
    fn layer_forward(&self, l: usize, input: &DMatrix<f32>, out: &mut DMatrix<f32>) {
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        let batch = input.nrows();
        ensure_shape(out, batch, n_out);
        let (wr, _) = self.layer_ranges(l);
        let bias = self.layer_bias(l);
        if batch > 0 {
            for (col, &b) in out.as_mut_slice().chunks_exact_mut(batch).zip(bias) {
                col.fill(b);
            }
        }
        // out += input (batch x in) * W^T (in x out); W^T is W's memory with swapped strides.
        gemm(
            1.0,
            Operand::new(input.as_slice(), batch, n_in),
            Operand::new(&self.params[wr], n_out, n_in).t(),
            1.0,
            out.as_mut_slice(),
            batch,
            n_out,
        );
        if l + 1 < self.num_layers() {
            tanh_in_place(out.as_mut_slice());
        }
    }

    fn check_input(&self, input: &DMatrix<f32>) {
        assert_eq!(
            input.ncols(),
            self.input_dim(),
            "Mlp input has {} columns, network expects {}",
            input.ncols(),
            self.input_dim()
        );
    }

    /// Batched forward pass for training: `input` is `batch x in`; activations are kept in
    /// `cache` for [`Mlp::backward`], the output (`batch x out`) is [`ForwardCache::output`].
    /// Panics if `input.ncols() != input_dim()` (a programming error, not a data error).
    pub fn forward<'c>(
        &self,
        input: &DMatrix<f32>,
        cache: &'c mut ForwardCache,
    ) -> &'c DMatrix<f32> {
        self.check_input(input);
        let n_layers = self.num_layers();
        cache
            .acts
            .resize_with(n_layers + 1, || DMatrix::zeros(0, 0));
        ensure_shape(&mut cache.acts[0], input.nrows(), input.ncols());
        cache.acts[0].copy_from(input);
        for l in 0..n_layers {
            let (before, after) = cache.acts.split_at_mut(l + 1);
            self.layer_forward(l, &before[l], &mut after[0]);
        }
        &cache.acts[n_layers]
    }

    /// Backward pass after [`Mlp::forward`] on the same `cache`: given `grad_output` =
    /// dL/d(output) (`batch x out`), ADDS dL/d(params) to `grads` (call [`MlpGrads::zero`]
    /// first for a fresh gradient). Panics on shape mismatch or if no forward was run.
    pub fn backward(
        &self,
        cache: &mut ForwardCache,
        grad_output: &DMatrix<f32>,
        grads: &mut MlpGrads,
    ) {
        let n_layers = self.num_layers();
        assert_eq!(
            cache.acts.len(),
            n_layers + 1,
            "Mlp::backward called before forward"
        );
        let batch = cache.acts[0].nrows();
        assert_eq!(
            grad_output.shape(),
            (batch, self.output_dim()),
            "grad_output shape must be batch x output_dim"
        );
        assert_eq!(
            grads.sizes, self.sizes,
            "gradient buffer belongs to another network"
        );
        cache.deltas.resize_with(n_layers, || DMatrix::zeros(0, 0));
        ensure_shape(&mut cache.deltas[n_layers - 1], batch, self.output_dim());
        cache.deltas[n_layers - 1].copy_from(grad_output);
        for l in (0..n_layers).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (wr, br) = self.layer_ranges(l);
            let (lower, upper) = cache.deltas.split_at_mut(l);
            let delta = &upper[0];
            let a_in = &cache.acts[l];
            // dW (out x in) += delta^T (out x batch) * a_in (batch x in).
            gemm(
                1.0,
                Operand::new(delta.as_slice(), batch, n_out).t(),
                Operand::new(a_in.as_slice(), batch, n_in),
                1.0,
                &mut grads.data[wr.clone()],
                n_out,
                n_in,
            );
            if batch > 0 {
                for (g, col) in grads.data[br]
                    .iter_mut()
                    .zip(delta.as_slice().chunks_exact(batch))
                {
                    *g += sum_f32(col);
                }
            }
            if l > 0 {
                let prev = &mut lower[l - 1];
                ensure_shape(prev, batch, n_in);
                // d(input) (batch x in) = delta (batch x out) * W (out x in).
                gemm(
                    1.0,
                    Operand::new(delta.as_slice(), batch, n_out),
                    Operand::new(&self.params[wr], n_out, n_in),
                    0.0,
                    prev.as_mut_slice(),
                    batch,
                    n_in,
                );
                // Through tanh: d/dz = (1 - a^2) with a = tanh(z) the stored activation.
                for (d, a) in prev.as_mut_slice().iter_mut().zip(cache.acts[l].as_slice()) {
                    *d *= 1.0 - a * a;
                }
            }
        }
    }

    /// After [`Mlp::backward`] on `cache`: dL/d(input) (`batch x in`) into `out` (resized),
    /// for networks fed by another network (the set network's head after its encoder).
    /// Panics if no backward was run on `cache`.
    pub fn input_grad(&self, cache: &ForwardCache, out: &mut DMatrix<f32>) {
        let delta = &cache.deltas[0];
        let (batch, n_in, n_out) = (delta.nrows(), self.sizes[0], self.sizes[1]);
        ensure_shape(out, batch, n_in);
        let (wr, _) = self.layer_ranges(0);
        gemm(
            1.0,
            Operand::new(delta.as_slice(), batch, n_out),
            Operand::new(&self.params[wr], n_out, n_in),
            0.0,
            out.as_mut_slice(),
            batch,
            n_in,
        );
    }

    /// Batched forward for inference only (e.g. 2048 model-rollout states at once): `input`
    /// is `batch x in`, `out` is resized to `batch x out`. Same numbers as [`Mlp::forward`],
    /// without keeping activations.
    pub fn forward_batch(
        &self,
        input: &DMatrix<f32>,
        scratch: &mut BatchScratch,
        out: &mut DMatrix<f32>,
    ) {
        self.check_input(input);
        let n_layers = self.num_layers();
        for l in 0..n_layers {
            let last = l + 1 == n_layers;
            let BatchScratch { a, b } = scratch;
            match (l, l % 2, last) {
                (0, _, true) => self.layer_forward(l, input, out),
                (0, _, false) => self.layer_forward(l, input, a),
                (_, 1, true) => self.layer_forward(l, a, out),
                (_, 1, false) => self.layer_forward(l, a, b),
                (_, _, true) => self.layer_forward(l, b, out),
                (_, _, false) => self.layer_forward(l, b, a),
            }
        }
    }

    /// Scratch buffers sized for this network's [`Mlp::forward_one`].
    pub fn inference_scratch(&self) -> InferenceScratch {
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        InferenceScratch {
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        }
    }

    /// [`Mlp::forward_one`] that reports wrong slice lengths as an error instead of panicking
    /// (for observations assembled from outside data).
    pub fn try_forward_one(
        &self,
        x: &[f32],
        scratch: &mut InferenceScratch,
        out: &mut [f32],
    ) -> Result<(), NnError> {
        super::error::check_len("observation", self.input_dim(), x.len())?;
        super::error::check_len("network output buffer", self.output_dim(), out.len())?;
        self.forward_one(x, scratch, out);
        Ok(())
    }

    /// Forward pass for one observation `x` (len `input_dim()`) into `out` (len
    /// `output_dim()`): no allocation when `scratch` came from [`Mlp::inference_scratch`].
    /// This is the real-time path. Panics if the slice lengths are wrong.
    pub fn forward_one(&self, x: &[f32], scratch: &mut InferenceScratch, out: &mut [f32]) {
        assert_eq!(x.len(), self.input_dim(), "observation length");
        assert_eq!(out.len(), self.output_dim(), "output length");
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        if scratch.a.len() < widest || scratch.b.len() < widest {
            scratch.a.resize(widest, 0.0);
            scratch.b.resize(widest, 0.0);
        }
        kernels::forward_one(kernels::Job {
            params: &self.params,
            sizes: &self.sizes,
            x,
            buf_a: &mut scratch.a,
            buf_b: &mut scratch.b,
            out,
        });
    }
}

/// Sum with eight partial sums (vectorisable, and more accurate than one running sum).
fn sum_f32(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for k in 0..8 {
            acc[k] += c[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

impl ForwardCache {
    /// Empty cache; buffers grow on first use.
    pub fn new() -> ForwardCache {
        ForwardCache::default()
    }

    /// Output of the last [`Mlp::forward`] (`batch x out`). Panics if no forward was run.
    pub fn output(&self) -> &DMatrix<f32> {
        match self.acts.last() {
            Some(m) => m,
            None => panic!("ForwardCache::output called before Mlp::forward"),
        }
    }
}

impl MlpGrads {
    /// Zeroed gradient buffer matching `mlp`.
    pub fn new(mlp: &Mlp) -> MlpGrads {
        MlpGrads {
            sizes: mlp.sizes.clone(),
            data: vec![0.0; mlp.num_params()],
        }
    }

    /// Sets every entry to zero (before accumulating a new gradient).
    pub fn zero(&mut self) {
        self.data.fill(0.0);
    }

    /// Flat gradient, same layout as [`Mlp::params`].
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Flat gradient, mutable (for averaging across workers or clipping).
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Multiplies every entry by `factor` (e.g. 1/number of accumulated minibatches).
    pub fn scale(&mut self, factor: f32) {
        self.data.iter_mut().for_each(|g| *g *= factor);
    }

    /// Euclidean norm of the whole gradient (accumulated in f64).
    pub fn norm(&self) -> f32 {
        super::norm::global_norm(&[&self.data])
    }

    /// Gradient of layer `l`'s weights (`out x in`). Panics if `l` is out of range.
    pub fn layer_weights(&self, l: usize) -> DMatrixView<'_, f32> {
        let (offsets, _) = layer_offsets(&self.sizes);
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        DMatrixView::from_slice(
            &self.data[offsets[l]..offsets[l] + n_in * n_out],
            n_out,
            n_in,
        )
    }

    /// Gradient of layer `l`'s bias. Panics if `l` is out of range.
    pub fn layer_bias(&self, l: usize) -> &[f32] {
        let (offsets, _) = layer_offsets(&self.sizes);
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        let start = offsets[l] + n_in * n_out;
        &self.data[start..start + n_out]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Uniform};

    fn random_input(batch: usize, dim: usize, seed: u64) -> DMatrix<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let u = Uniform::new(-2.0f32, 2.0).unwrap();
        DMatrix::from_fn(batch, dim, |_, _| u.sample(&mut rng))
    }

    fn perturbed(sizes: &[usize], seed: u64) -> Mlp {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut m = Mlp::new_orthogonal(sizes, 1.0, &mut rng).unwrap();
        // Non-zero biases so the bias path is exercised too.
        let u = Uniform::new(-0.3f32, 0.3).unwrap();
        for l in 0..m.num_layers() {
            for b in m.layer_bias_mut(l) {
                *b = u.sample(&mut rng);
            }
        }
        m
    }

    #[test]
    fn init_is_orthogonal_with_zero_bias() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let m = Mlp::new_orthogonal(&[16, 128, 128, 16], 0.01, &mut rng).unwrap();
        assert_eq!(
            m.num_params(),
            16 * 128 + 128 + 128 * 128 + 128 + 128 * 16 + 16
        );
        let gains = [2.0f32, 2.0, 1e-4];
        for l in 0..3 {
            let w = m.layer_weights(l).clone_owned();
            let g = if w.nrows() <= w.ncols() {
                &w * w.transpose()
            } else {
                w.transpose() * &w
            };
            for i in 0..g.nrows() {
                for j in 0..g.ncols() {
                    let e = if i == j { gains[l] } else { 0.0 };
                    assert!(
                        (g[(i, j)] - e).abs() < 2e-5 * gains[l].max(1.0),
                        "layer {l} ({i},{j})"
                    );
                }
            }
            assert!(m.layer_bias(l).iter().all(|&b| b == 0.0));
        }
        assert!(Mlp::new_orthogonal(&[16], 1.0, &mut rng).is_err());
        assert!(Mlp::new_orthogonal(&[16, 0, 4], 1.0, &mut rng).is_err());
    }

    #[test]
    fn forward_one_equals_batched_forward() {
        for sizes in [[16usize, 128, 128, 16], [16, 128, 128, 1], [7, 33, 5, 3]] {
            let m = perturbed(&sizes, 11);
            let x = random_input(37, sizes[0], 5);
            let mut cache = ForwardCache::new();
            let y = m.forward(&x, &mut cache).clone();
            let mut scratch = m.inference_scratch();
            let mut out = vec![0.0f32; m.output_dim()];
            let mut out_isa = vec![0.0f32; m.output_dim()];
            let (mut a, mut b) = (vec![0.0; 128], vec![0.0; 128]);
            let mut max_abs = 0.0f32;
            let close = |u: f32, v: f32| (u - v).abs() < 1e-5 * (1.0 + v.abs());
            for i in 0..x.nrows() {
                let row: Vec<f32> = x.row(i).iter().copied().collect();
                m.forward_one(&row, &mut scratch, &mut out);
                for j in 0..m.output_dim() {
                    max_abs = max_abs.max(y[(i, j)].abs());
                    assert!(
                        close(out[j], y[(i, j)]),
                        "{sizes:?} row {i} out {j}: {} vs {}",
                        out[j],
                        y[(i, j)]
                    );
                }
                // Every compiled instance this CPU can run agrees too.
                for isa in kernels::available_isas() {
                    let job = kernels::Job {
                        params: m.params(),
                        sizes: m.sizes(),
                        x: &row,
                        buf_a: &mut a,
                        buf_b: &mut b,
                        out: &mut out_isa,
                    };
                    kernels::forward_with(isa, job);
                    for j in 0..m.output_dim() {
                        assert!(
                            close(out_isa[j], y[(i, j)]),
                            "{isa:?} {sizes:?} row {i} out {j}"
                        );
                    }
                }
            }
            assert!(
                max_abs > 0.1,
                "outputs too small to be a meaningful comparison"
            );
            // Batched inference without cache gives the same numbers.
            let mut bs = BatchScratch::default();
            let mut yb = DMatrix::zeros(0, 0);
            m.forward_batch(&x, &mut bs, &mut yb);
            assert_eq!(yb, y);
        }
    }

    #[test]
    fn backward_accumulates_and_buffers_survive_batch_changes() {
        let m = perturbed(&[6, 9, 8, 4], 2);
        let mut cache = ForwardCache::new();
        let mut g1 = MlpGrads::new(&m);
        let x = random_input(10, 6, 1);
        m.forward(&x, &mut cache);
        let go = random_input(10, 4, 2);
        m.backward(&mut cache, &go, &mut g1);
        let mut g2 = g1.clone();
        // Different batch size in between, then the same data again: must accumulate exactly.
        let x_small = random_input(3, 6, 4);
        m.forward(&x_small, &mut cache);
        m.forward(&x, &mut cache);
        m.backward(&mut cache, &go, &mut g2);
        for (a, b) in g1.as_slice().iter().zip(g2.as_slice()) {
            assert!((2.0 * a - b).abs() <= 1e-6 * (1.0 + a.abs()));
        }
        assert!(g1.norm() > 0.0);
    }

    #[test]
    fn from_params_validates() {
        let m = perturbed(&[3, 4, 2], 1);
        let ok = Mlp::from_params(&[3, 4, 2], m.params().to_vec()).unwrap();
        assert_eq!(ok, m);
        let mut scratch = m.inference_scratch();
        let mut out = [0.0f32; 2];
        assert!(m.try_forward_one(&[0.0; 3], &mut scratch, &mut out).is_ok());
        assert!(matches!(
            m.try_forward_one(&[0.0; 4], &mut scratch, &mut out),
            Err(NnError::ShapeMismatch { .. })
        ));
        assert!(matches!(
            Mlp::from_params(&[3, 4, 2], vec![0.0; 5]),
            Err(NnError::ShapeMismatch { .. })
        ));
        let mut bad = m.params().to_vec();
        bad[3] = f32::NAN;
        assert!(matches!(
            Mlp::from_params(&[3, 4, 2], bad),
            Err(NnError::NonFinite { index: 3, .. })
        ));
    }
}

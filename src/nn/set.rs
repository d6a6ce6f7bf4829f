//! A Deep Sets network over a variable number of elements, each with a variable number of
//! pairs: the learned coordinator's network for open traffic (`control::policy::set`).
//!
//! Element `i` (a vehicle) has its own features `x_i`; each of its pairs `p` (another vehicle
//! that matters to it) has relative features `r_p`. A shared encoder MLP maps
//! `[x_i, r_p]` to an embedding `e_p`; the embeddings of `i`'s pairs are pooled by mean and
//! by max (zeros when `i` has no pair); a head MLP maps `[x_i, mean_p e_p, max_p e_p]` to the
//! element's outputs. Nothing depends on the order of the elements or of the pairs, so the
//! output of an element is the same whatever order a scene is listed in (up to rounding).
//!
//! All elements and pairs of a batch (one scene, or many scenes of a training minibatch) go
//! through the encoder and the head as two matrix products each ([`Mlp`]), so the same code
//! serves training ([`SetNet::forward`] / [`SetNet::backward`]) and the real-time path
//! ([`SetNet::forward_inference`], no allocation once its buffers have grown).

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::columns::{dense_columns, dense_columns_from, partial_columns};
use super::error::NnError;
use super::mlp::{ensure_shape, ForwardCache, Mlp, MlpGrads};

/// A batch of sets: `n` elements and `m` pairs, row-major.
#[derive(Debug, Clone, Copy)]
pub struct SetBatch<'a> {
    /// Own features, `n x own_dim` row-major.
    pub own: &'a [f32],
    /// Pair features, `m x pair_dim` row-major.
    pub pairs: &'a [f32],
    /// Element (row of `own`) each pair belongs to, `m` entries.
    pub owner: &'a [u32],
}

/// Sizes of a [`SetNet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetSizes {
    /// Own features per element.
    pub own_dim: usize,
    /// Relative features per pair.
    pub pair_dim: usize,
    /// Hidden width of the encoder.
    pub encoder_hidden: usize,
    /// Embedding width (encoder output; the head sees twice this, mean and max).
    pub embed: usize,
    /// Hidden width of the head's two hidden layers.
    pub head_hidden: usize,
    /// Outputs per element.
    pub out_dim: usize,
}

/// The network: shared pair encoder and per-element head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SetNetRaw")]
pub struct SetNet {
    encoder: Mlp,
    head: Mlp,
    #[serde(skip_serializing)]
    sizes: SetSizes,
}

/// The serialised form, checked on the way in.
#[derive(Deserialize)]
struct SetNetRaw {
    encoder: Mlp,
    head: Mlp,
}

impl TryFrom<SetNetRaw> for SetNet {
    type Error = NnError;

    fn try_from(raw: SetNetRaw) -> Result<Self, NnError> {
        SetNet::from_parts(raw.encoder, raw.head)
    }
}

/// Gradient of a scalar loss with respect to a [`SetNet`]'s parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SetGrads {
    /// Encoder part.
    pub encoder: MlpGrads,
    /// Head part.
    pub head: MlpGrads,
}

/// What [`SetNet::forward`] keeps for [`SetNet::backward`]; reuse it between batches.
#[derive(Debug, Clone, Default)]
pub struct SetCache {
    enc_in: DMatrix<f32>,
    enc: ForwardCache,
    head_in: DMatrix<f32>,
    head: ForwardCache,
    pool: Pooling,
    d_head_in: DMatrix<f32>,
    d_enc: DMatrix<f32>,
}

/// Buffers of [`SetNet::forward_inference`] (each `width x samples`, column-major).
#[derive(Debug, Clone, Default)]
pub struct SetScratch {
    own_partial: Vec<f32>,
    hidden: Vec<f32>,
    embed: Vec<f32>,
    head_in: Vec<f32>,
    head_a: Vec<f32>,
    head_b: Vec<f32>,
    head_out: Vec<f32>,
    runs: RunPool,
}

/// Buffers of [`SetNet::pool_by_column`]: pairs per element, one run's sum and max.
#[derive(Debug, Clone, Default)]
struct RunPool {
    count: Vec<u32>,
    sum: Vec<f32>,
    best: Vec<f32>,
}

/// Pair counts and the arg-max pair of every pooled embedding entry.
#[derive(Debug, Clone, Default)]
struct Pooling {
    count: Vec<u32>,
    /// `n x embed`, row-major: the pair holding the max, `u32::MAX` for none.
    argmax: Vec<u32>,
}

impl SetNet {
    /// A fresh network, orthogonal initialisation; `out_gain` scales the head's last layer
    /// (small for a policy mean, 1 for a value).
    pub fn new<R: Rng + ?Sized>(
        sizes: SetSizes,
        out_gain: f32,
        rng: &mut R,
    ) -> Result<Self, NnError> {
        let encoder = Mlp::new_orthogonal(
            &[
                sizes.own_dim + sizes.pair_dim,
                sizes.encoder_hidden,
                sizes.embed,
            ],
            1.0,
            rng,
        )?;
        let head = Mlp::new_orthogonal(
            &[
                sizes.own_dim + 2 * sizes.embed,
                sizes.head_hidden,
                sizes.head_hidden,
                sizes.out_dim,
            ],
            out_gain,
            rng,
        )?;
        Self::from_parts(encoder, head)
    }

    /// A network from its encoder and head; checks that their widths fit together.
    pub fn from_parts(encoder: Mlp, head: Mlp) -> Result<Self, NnError> {
        let embed = encoder.output_dim();
        let invalid = |reason: String| NnError::Invalid {
            what: "set network".into(),
            reason,
        };
        if encoder.num_layers() != 2 || head.num_layers() != 3 {
            return Err(invalid(format!(
                "need a 2-layer encoder and a 3-layer head, got {:?} and {:?}",
                encoder.sizes(),
                head.sizes()
            )));
        }
        let own_dim = head
            .input_dim()
            .checked_sub(2 * embed)
            .filter(|&d| d > 0 && d < encoder.input_dim())
            .ok_or_else(|| {
                invalid(format!(
                    "head input {} must be own features + 2 x embedding {} (encoder {:?})",
                    head.input_dim(),
                    embed,
                    encoder.sizes()
                ))
            })?;
        let sizes = SetSizes {
            own_dim,
            pair_dim: encoder.input_dim() - own_dim,
            encoder_hidden: encoder.sizes()[1],
            embed,
            head_hidden: head.sizes()[1],
            out_dim: head.output_dim(),
        };
        if head.sizes()[2] != sizes.head_hidden {
            return Err(invalid(format!(
                "head hidden layers differ: {:?}",
                head.sizes()
            )));
        }
        Ok(Self {
            encoder,
            head,
            sizes,
        })
    }

    /// The same network with `extra` more pair features after the last, each with a zero
    /// weight in the encoder's first layer: the same outputs for every batch whose extra
    /// inputs are anything finite (each adds exactly zero to a sum), so a trained network can
    /// go on learning with a wider observation.
    pub fn with_zero_pair_inputs(&self, extra: usize) -> Result<SetNet, NnError> {
        SetNet::from_parts(
            self.encoder.with_zero_inputs_appended(extra)?,
            self.head.clone(),
        )
    }

    /// The network's sizes.
    pub fn sizes(&self) -> SetSizes {
        self.sizes
    }

    /// The pair encoder.
    pub fn encoder(&self) -> &Mlp {
        &self.encoder
    }

    /// The head.
    pub fn head(&self) -> &Mlp {
        &self.head
    }

    /// Both parts, mutable (for the optimiser: encoder, then head).
    pub fn parts_mut(&mut self) -> (&mut Mlp, &mut Mlp) {
        (&mut self.encoder, &mut self.head)
    }

    /// Total parameter count.
    pub fn num_params(&self) -> usize {
        self.encoder.num_params() + self.head.num_params()
    }

    /// Checks a batch's slice lengths and owners against the sizes (`n` elements).
    pub fn check_batch(&self, batch: &SetBatch<'_>) -> Result<usize, NnError> {
        let s = self.sizes;
        let invalid = |reason: String| NnError::Invalid {
            what: "set batch".into(),
            reason,
        };
        if !batch.own.len().is_multiple_of(s.own_dim)
            || batch.pairs.len() != batch.owner.len() * s.pair_dim
        {
            return Err(invalid(format!(
                "own {} values (rows of {}), pairs {} values for {} owners (rows of {})",
                batch.own.len(),
                s.own_dim,
                batch.pairs.len(),
                batch.owner.len(),
                s.pair_dim
            )));
        }
        let n = batch.own.len() / s.own_dim;
        if let Some(&o) = batch.owner.iter().find(|&&o| o as usize >= n) {
            return Err(invalid(format!("pair owner {o} of {n} elements")));
        }
        Ok(n)
    }

    /// Zeroed gradient buffers for this network.
    pub fn grads(&self) -> SetGrads {
        SetGrads {
            encoder: MlpGrads::new(&self.encoder),
            head: MlpGrads::new(&self.head),
        }
    }

    /// Training forward pass: outputs (`n x out_dim`), activations kept in `cache`.
    /// Panics on a malformed batch (check it with [`SetNet::check_batch`] first when it comes
    /// from outside).
    pub fn forward<'c>(&self, batch: SetBatch<'_>, cache: &'c mut SetCache) -> &'c DMatrix<f32> {
        let n = self.expect_batch(&batch);
        self.fill_encoder_input(&batch, &mut cache.enc_in);
        let enc_out = self.encoder.forward(&cache.enc_in, &mut cache.enc);
        self.pool(&batch, n, enc_out, &mut cache.head_in, &mut cache.pool);
        self.head.forward(&cache.head_in, &mut cache.head)
    }

    /// Backward pass after [`SetNet::forward`] on the same cache and batch: ADDS dL/dparams
    /// for `d_out` = dL/d(outputs) (`n x out_dim`) to `grads`.
    pub fn backward(
        &self,
        batch: SetBatch<'_>,
        cache: &mut SetCache,
        d_out: &DMatrix<f32>,
        grads: &mut SetGrads,
    ) {
        let n = self.expect_batch(&batch);
        let (own, embed) = (self.sizes.own_dim, self.sizes.embed);
        self.head.backward(&mut cache.head, d_out, &mut grads.head);
        self.head.input_grad(&cache.head, &mut cache.d_head_in);
        let m = batch.owner.len();
        ensure_shape(&mut cache.d_enc, m, embed);
        let d_in = &cache.d_head_in;
        let pool = &cache.pool;
        for h in 0..embed {
            for (p, &o) in batch.owner.iter().enumerate() {
                let o = o as usize;
                let mean_part = d_in[(o, own + h)] / pool.count[o].max(1) as f32;
                let max_part = if pool.argmax[o * embed + h] == p as u32 {
                    d_in[(o, own + embed + h)]
                } else {
                    0.0
                };
                cache.d_enc[(p, h)] = mean_part + max_part;
            }
        }
        debug_assert_eq!(d_in.nrows(), n);
        if m > 0 {
            self.encoder
                .backward(&mut cache.enc, &cache.d_enc, &mut grads.encoder);
        }
    }

    /// Inference: outputs (`n x out_dim`) into `out`; the same bits as [`SetNet::forward`]
    /// on x86-64 with AVX2 and FMA, the same to rounding elsewhere.
    /// It works one sample per column ([`super::columns`]): the encoder's first layer takes
    /// the owner's share once per element and goes on over each pair's row from there, the
    /// pooling runs over whole embeddings, and no product packs its operands.
    pub fn forward_inference(
        &self,
        batch: SetBatch<'_>,
        scratch: &mut SetScratch,
        out: &mut DMatrix<f32>,
    ) {
        let n = self.expect_batch(&batch);
        let s = self.sizes;
        let m = batch.owner.len();
        let SetScratch {
            own_partial,
            hidden,
            embed,
            head_in,
            head_a,
            head_b,
            head_out,
            runs,
        } = scratch;
        let h = s.encoder_hidden;
        // The owner's share of the first layer once per element, then each pair's chain
        // goes on from its owner's partial sums (the same bits as one chain per pair).
        own_partial.resize(h * n, 0.0);
        partial_columns(
            self.encoder.dense(0),
            s.own_dim,
            n,
            |i| &batch.own[i * s.own_dim..(i + 1) * s.own_dim],
            own_partial,
        );
        let own_partial = &*own_partial;
        hidden.resize(h * m, 0.0);
        dense_columns_from(
            self.encoder.dense(0),
            s.own_dim,
            m,
            |p| {
                let o = batch.owner[p] as usize;
                &own_partial[o * h..(o + 1) * h]
            },
            |p| &batch.pairs[p * s.pair_dim..(p + 1) * s.pair_dim],
            true,
            hidden,
        );
        embed.resize(s.embed * m, 0.0);
        dense_columns(
            self.encoder.dense(1),
            m,
            |p| &hidden[p * h..(p + 1) * h],
            false,
            embed,
        );
        self.pool_by_column(&batch, n, embed, head_in, runs);
        let (w_in, w) = (s.own_dim + 2 * s.embed, s.head_hidden);
        head_a.resize(w * n, 0.0);
        let head_in = &*head_in;
        dense_columns(
            self.head.dense(0),
            n,
            |i| &head_in[i * w_in..(i + 1) * w_in],
            true,
            head_a,
        );
        head_b.resize(w * n, 0.0);
        dense_columns(
            self.head.dense(1),
            n,
            |i| &head_a[i * w..(i + 1) * w],
            true,
            head_b,
        );
        head_out.resize(s.out_dim * n, 0.0);
        dense_columns(
            self.head.dense(2),
            n,
            |i| &head_b[i * w..(i + 1) * w],
            false,
            head_out,
        );
        ensure_shape(out, n, s.out_dim);
        for (i, y) in head_out.chunks_exact(s.out_dim).enumerate() {
            for (j, &v) in y.iter().enumerate() {
                out[(i, j)] = v;
            }
        }
    }

    fn expect_batch(&self, batch: &SetBatch<'_>) -> usize {
        match self.check_batch(batch) {
            Ok(n) => n,
            Err(e) => panic!("malformed set batch: {e}"),
        }
    }

    /// `[x_owner, r_p]` per pair, column-major `m x (own + pair)`.
    fn fill_encoder_input(&self, batch: &SetBatch<'_>, enc_in: &mut DMatrix<f32>) {
        let (own, pair) = (self.sizes.own_dim, self.sizes.pair_dim);
        let m = batch.owner.len();
        ensure_shape(enc_in, m, own + pair);
        let data = enc_in.as_mut_slice();
        for (p, &o) in batch.owner.iter().enumerate() {
            let x = &batch.own[o as usize * own..(o as usize + 1) * own];
            for (c, &v) in x.iter().enumerate() {
                data[c * m + p] = v;
            }
            let r = &batch.pairs[p * pair..(p + 1) * pair];
            for (c, &v) in r.iter().enumerate() {
                data[(own + c) * m + p] = v;
            }
        }
    }

    /// `[x_i, mean, max]` per element as its column of `head_in` (`(own + 2 embed) x n`,
    /// column-major), from the embeddings one per column (`embed x m`). The same arithmetic
    /// as [`SetNet::pool`] in the same order (each run of an owner's pairs summed and maxed
    /// from its first pair, then merged), so the same numbers.
    fn pool_by_column(
        &self,
        batch: &SetBatch<'_>,
        n: usize,
        enc: &[f32],
        head_in: &mut Vec<f32>,
        runs: &mut RunPool,
    ) {
        let (own, embed) = (self.sizes.own_dim, self.sizes.embed);
        let width = own + 2 * embed;
        head_in.resize(width * n, 0.0);
        let data = head_in.as_mut_slice();
        for (col, x) in data
            .chunks_exact_mut(width)
            .zip(batch.own.chunks_exact(own))
        {
            col[..own].copy_from_slice(x);
            col[own..own + embed].fill(0.0);
            col[own + embed..].fill(f32::NEG_INFINITY);
        }
        let RunPool { count, sum, best } = runs;
        count.clear();
        count.resize(n, 0);
        sum.resize(embed, 0.0);
        best.resize(embed, 0.0);
        let mut start = 0;
        let m = batch.owner.len();
        while start < m {
            let o = batch.owner[start] as usize;
            let len = batch.owner[start..]
                .iter()
                .take_while(|&&x| x as usize == o)
                .count();
            sum.fill(0.0);
            best.fill(f32::NEG_INFINITY);
            for e in enc[start * embed..(start + len) * embed].chunks_exact(embed) {
                for ((s, b), &v) in sum.iter_mut().zip(best.iter_mut()).zip(e) {
                    *s += v;
                    *b = if v > *b { v } else { *b };
                }
            }
            count[o] += len as u32;
            let col = &mut data[o * width..(o + 1) * width];
            let (mean, max) = col[own..].split_at_mut(embed);
            for ((mu, mx), (&s, &b)) in mean.iter_mut().zip(max).zip(sum.iter().zip(best.iter())) {
                *mu += s;
                if b > *mx {
                    *mx = b;
                }
            }
            start += len;
        }
        for (col, &c) in data.chunks_exact_mut(width).zip(count.iter()) {
            let (mean, max) = col[own..].split_at_mut(embed);
            for v in mean {
                *v /= c.max(1) as f32;
            }
            // An element without pairs pools to zeros.
            for v in max {
                if *v == f32::NEG_INFINITY {
                    *v = 0.0;
                }
            }
        }
    }

    /// `[x_i, mean, max]` per element, column-major `n x (own + 2 embed)`, and the pair
    /// holding each max (for the backward pass). Training's pooling; inference's is
    /// [`SetNet::pool_by_column`].
    fn pool(
        &self,
        batch: &SetBatch<'_>,
        n: usize,
        enc_out: &DMatrix<f32>,
        head_in: &mut DMatrix<f32>,
        pool: &mut Pooling,
    ) {
        let (own, embed) = (self.sizes.own_dim, self.sizes.embed);
        ensure_shape(head_in, n, own + 2 * embed);
        pool.count.clear();
        pool.count.resize(n, 0);
        for &o in batch.owner {
            pool.count[o as usize] += 1;
        }
        pool.argmax.clear();
        pool.argmax.resize(n * embed, u32::MAX);
        let data = head_in.as_mut_slice();
        for i in 0..n {
            for c in 0..own {
                data[c * n + i] = batch.own[i * own + c];
            }
        }
        let m = batch.owner.len();
        let enc = enc_out.as_slice();
        for h in 0..embed {
            let (mean_col, max_col) = ((own + h) * n, (own + embed + h) * n);
            data[mean_col..mean_col + n].fill(0.0);
            data[max_col..max_col + n].fill(f32::NEG_INFINITY);
        }
        // Pairs come in runs of one owner (a scene's features list each vehicle's pairs
        // together): each run is pooled in registers, then merged into its owner's entries
        // (in pair order, so a max tie keeps the earlier pair, as one pass over pairs would).
        let mut start = 0;
        while start < m {
            let o = batch.owner[start] as usize;
            let len = batch.owner[start..]
                .iter()
                .take_while(|&&x| x as usize == o)
                .count();
            for h in 0..embed {
                let run = &enc[h * m + start..h * m + start + len];
                let (mean_col, max_col) = ((own + h) * n, (own + embed + h) * n);
                data[mean_col + o] += run.iter().sum::<f32>();
                let best = run
                    .iter()
                    .fold(f32::NEG_INFINITY, |b, &e| if e > b { e } else { b });
                let merged = &mut data[max_col + o];
                let slot = &mut pool.argmax[o * embed + h];
                if *slot == u32::MAX || best > *merged {
                    let arg = run.iter().position(|&e| e == best).unwrap_or(0);
                    *slot = (start + arg) as u32;
                    *merged = best;
                }
            }
            start += len;
        }
        for h in 0..embed {
            let (mean_col, max_col) = ((own + h) * n, (own + embed + h) * n);
            for i in 0..n {
                data[mean_col + i] /= pool.count[i].max(1) as f32;
            }
            // An element without pairs pools to zeros.
            for v in &mut data[max_col..max_col + n] {
                if *v == f32::NEG_INFINITY {
                    *v = 0.0;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Uniform};

    const SIZES: SetSizes = SetSizes {
        own_dim: 3,
        pair_dim: 2,
        encoder_hidden: 6,
        embed: 4,
        head_hidden: 5,
        out_dim: 2,
    };

    /// The shipped set policy's widths before the list input (15 pair features).
    const SHIPPED_SIZES: SetSizes = SetSizes {
        own_dim: 10,
        pair_dim: 15,
        encoder_hidden: 32,
        embed: 24,
        head_hidden: 48,
        out_dim: 1,
    };

    fn data(seed: u64) -> (Vec<f32>, Vec<f32>, Vec<u32>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let u = Uniform::new(-1.5f32, 1.5).unwrap();
        let own: Vec<f32> = (0..4 * 3).map(|_| u.sample(&mut rng)).collect();
        // Element 2 has no pair; element 0 has three, 1 and 3 one each.
        let owner = vec![0u32, 1, 0, 3, 0];
        let pairs: Vec<f32> = (0..owner.len() * 2).map(|_| u.sample(&mut rng)).collect();
        (own, pairs, owner)
    }

    fn loss(net: &SetNet, b: SetBatch<'_>, w: &DMatrix<f32>) -> f64 {
        let mut cache = SetCache::default();
        let y = net.forward(b, &mut cache);
        y.iter().zip(w.iter()).map(|(a, b)| f64::from(a * b)).sum()
    }

    /// Parameter `k` over encoder then head; sets it to `value` when given; returns the old value.
    fn param(net: &mut SetNet, k: usize, n_enc: usize, value: Option<f32>) -> f32 {
        let (e, h) = net.parts_mut();
        let slot = if k < n_enc {
            &mut e.params_mut()[k]
        } else {
            &mut h.params_mut()[k - n_enc]
        };
        let old = *slot;
        if let Some(v) = value {
            *slot = v;
        }
        old
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut net = SetNet::new(SIZES, 1.0, &mut rng).unwrap();
        let (own, pairs, owner) = data(1);
        let b = SetBatch {
            own: &own,
            pairs: &pairs,
            owner: &owner,
        };
        let w = DMatrix::from_fn(4, 2, |i, j| 0.3 + 0.2 * i as f32 - 0.5 * j as f32);
        let mut cache = SetCache::default();
        net.forward(b, &mut cache);
        let mut g = net.grads();
        net.backward(b, &mut cache, &w, &mut g);
        let analytic: Vec<f32> = g
            .encoder
            .as_slice()
            .iter()
            .chain(g.head.as_slice())
            .copied()
            .collect();
        let n_enc = net.encoder.num_params();
        let eps = 1e-2f32;
        let mut worst = 0.0f64;
        for k in 0..net.num_params() {
            let orig = param(&mut net, k, n_enc, None);
            param(&mut net, k, n_enc, Some(orig + eps));
            let up = loss(&net, b, &w);
            param(&mut net, k, n_enc, Some(orig - eps));
            let down = loss(&net, b, &w);
            param(&mut net, k, n_enc, Some(orig));
            let numeric = (up - down) / (2.0 * f64::from(eps));
            let err = (numeric - f64::from(analytic[k])).abs() / (1e-2 + numeric.abs());
            worst = worst.max(err);
        }
        assert!(worst < 3e-2, "worst relative gradient error {worst}");
        assert!(g.encoder.norm() > 0.0 && g.head.norm() > 0.0);
    }

    #[test]
    fn inference_gives_the_training_forwards_bits() {
        // Widths of the shipped network (whole and partial register blocks, a one-output
        // layer), owners in runs and out of them, an element without pairs.
        let sizes = SHIPPED_SIZES;
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let net = SetNet::new(sizes, 1.0, &mut rng).unwrap();
        let u = Uniform::new(-1.5f32, 1.5).unwrap();
        let owner: Vec<u32> = vec![0, 0, 0, 1, 3, 3, 0, 4, 4, 4, 4, 4, 4, 4, 4, 1, 5];
        let own: Vec<f32> = (0..6 * 10).map(|_| u.sample(&mut rng)).collect();
        let pairs: Vec<f32> = (0..owner.len() * 15).map(|_| u.sample(&mut rng)).collect();
        let b = SetBatch {
            own: &own,
            pairs: &pairs,
            owner: &owner,
        };
        let mut cache = SetCache::default();
        let y = net.forward(b, &mut cache).clone();
        let (mut scratch, mut y2) = (SetScratch::default(), DMatrix::zeros(0, 0));
        for _ in 0..2 {
            net.forward_inference(b, &mut scratch, &mut y2);
            assert_eq!(y2.shape(), y.shape());
            for (a, b) in y.iter().zip(y2.iter()) {
                if super::super::columns::fused_instance() {
                    assert_eq!(a.to_bits(), b.to_bits(), "{a} against {b}");
                } else {
                    assert!((a - b).abs() < 1e-5, "{a} against {b}");
                }
            }
        }
    }

    #[test]
    fn a_zero_weighted_new_pair_input_keeps_every_output() {
        // The shipped widths: 15 pair features widened to 16.
        let sizes = SHIPPED_SIZES;
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let net = SetNet::new(sizes, 1.0, &mut rng).unwrap();
        let wide = net.with_zero_pair_inputs(1).unwrap();
        assert_eq!(wide.sizes().pair_dim, 16);
        assert_eq!(wide.num_params(), net.num_params() + 32);
        let u = Uniform::new(-1.5f32, 1.5).unwrap();
        let owner: Vec<u32> = vec![0, 0, 1, 3, 3, 3, 4];
        let own: Vec<f32> = (0..5 * 10).map(|_| u.sample(&mut rng)).collect();
        let pairs: Vec<f32> = (0..owner.len() * 15).map(|_| u.sample(&mut rng)).collect();
        // The new input anything (here +-1 and 0), appended to each pair's row.
        let wide_pairs: Vec<f32> = pairs
            .chunks_exact(15)
            .enumerate()
            .flat_map(|(p, row)| row.iter().copied().chain([[1.0, -1.0, 0.0][p % 3]]))
            .collect();
        let (mut scratch, mut y, mut y_wide) = (
            SetScratch::default(),
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 0),
        );
        let batch = |pairs| SetBatch {
            own: &own,
            pairs,
            owner: &owner,
        };
        net.forward_inference(batch(&pairs), &mut scratch, &mut y);
        wide.forward_inference(batch(&wide_pairs), &mut scratch, &mut y_wide);
        let mut cache = SetCache::default();
        let y_train = wide.forward(batch(&wide_pairs), &mut cache).clone();
        for ((a, b), c) in y.iter().zip(y_wide.iter()).zip(y_train.iter()) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} against {b}");
            assert!((a - c).abs() < 1e-5, "{a} against {c}");
        }
    }

    #[test]
    fn element_and_pair_order_do_not_matter_and_inference_matches() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let net = SetNet::new(SIZES, 1.0, &mut rng).unwrap();
        let (own, pairs, owner) = data(2);
        let b = SetBatch {
            own: &own,
            pairs: &pairs,
            owner: &owner,
        };
        let mut cache = SetCache::default();
        let y = net.forward(b, &mut cache).clone();
        // Reverse the elements and the pairs.
        let perm = [3usize, 2, 1, 0];
        let own2: Vec<f32> = perm
            .iter()
            .flat_map(|&i| own[i * 3..i * 3 + 3].to_vec())
            .collect();
        let order: Vec<usize> = (0..owner.len()).rev().collect();
        let owner2: Vec<u32> = order.iter().map(|&p| 3 - owner[p]).collect();
        let pairs2: Vec<f32> = order
            .iter()
            .flat_map(|&p| pairs[p * 2..p * 2 + 2].to_vec())
            .collect();
        let mut scratch = SetScratch::default();
        let mut y2 = DMatrix::zeros(0, 0);
        net.forward_inference(
            SetBatch {
                own: &own2,
                pairs: &pairs2,
                owner: &owner2,
            },
            &mut scratch,
            &mut y2,
        );
        for (i, &pi) in perm.iter().enumerate() {
            for j in 0..2 {
                assert!(
                    (y[(pi, j)] - y2[(i, j)]).abs() < 1e-5,
                    "element {pi} out {j}"
                );
            }
        }
        // Pairs matter: dropping element 0's pairs changes its output, not element 2's.
        let owner3 = vec![1u32, 3];
        let pairs3: Vec<f32> = [1usize, 3]
            .iter()
            .flat_map(|&p| pairs[p * 2..p * 2 + 2].to_vec())
            .collect();
        let mut y3 = DMatrix::zeros(0, 0);
        let b3 = SetBatch {
            own: &own,
            pairs: &pairs3,
            owner: &owner3,
        };
        net.forward_inference(b3, &mut scratch, &mut y3);
        assert!((y3[(0, 0)] - y[(0, 0)]).abs() > 1e-4);
        assert!((y3[(2, 0)] - y[(2, 0)]).abs() < 1e-6);
    }

    #[test]
    fn serialises_and_refuses_mismatched_parts() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let net = SetNet::new(SIZES, 0.5, &mut rng).unwrap();
        let text = serde_json::to_string(&net).unwrap();
        let back: SetNet = serde_json::from_str(&text).unwrap();
        assert_eq!(back, net);
        let enc = Mlp::new_orthogonal(&[5, 6, 4], 1.0, &mut rng).unwrap();
        let head = Mlp::new_orthogonal(&[14, 5, 5, 2], 1.0, &mut rng).unwrap();
        assert!(SetNet::from_parts(enc, head).is_err());
        let bad = SetBatch {
            own: &[0.0; 6],
            pairs: &[0.0; 2],
            owner: &[2],
        };
        assert!(net.check_batch(&bad).is_err());
    }
}

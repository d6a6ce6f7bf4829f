//! The PPO update: `U` epochs of shuffled minibatches over a batch of samples, clipped
//! surrogate for the policy, squared error on the value targets, one Adam step per network
//! per minibatch after global gradient-norm clipping. Each minibatch is split by rows over
//! the threads; their gradients are averaged (weighted by rows) into one step, which is the
//! same as the paper's 16 workers averaging their minibatch gradients.

use crate::control::policy::{ACTION_DIM, OBS_DIM};
use crate::nn::gaussian::{ppo_batch_loss_grad, value_loss_grad};
use crate::nn::{clip_global_norm, Adam, ForwardCache, Mlp, MlpGrads, PpoLossConfig};
use crate::parallel::{run_parts, share_len};
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Training samples, row-major (one row per sample).
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// Normalised observations, `OBS_DIM` per sample.
    pub obs_norm: Vec<f32>,
    /// Actions, `ACTION_DIM` per sample.
    pub actions: Vec<f32>,
    /// Log-probabilities under the policy that sampled them.
    pub log_probs: Vec<f32>,
    /// Advantage estimates.
    pub advantages: Vec<f32>,
    /// Value targets.
    pub targets: Vec<f32>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.log_probs.len()
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.log_probs.is_empty()
    }

    /// Empties all arrays (keeps their allocations).
    pub fn clear(&mut self) {
        self.obs_norm.clear();
        self.actions.clear();
        self.log_probs.clear();
        self.advantages.clear();
        self.targets.clear();
    }

    /// Standardises the advantages to mean 0, standard deviation 1 (no-op for < 2 samples).
    pub fn normalize_advantages(&mut self) {
        let n = self.advantages.len();
        if n < 2 {
            return;
        }
        let mean = self.advantages.iter().map(|&a| f64::from(a)).sum::<f64>() / n as f64;
        let var = self
            .advantages
            .iter()
            .map(|&a| (f64::from(a) - mean).powi(2))
            .sum::<f64>()
            / n as f64;
        let inv = 1.0 / (var.sqrt() + 1e-8);
        for a in &mut self.advantages {
            *a = ((f64::from(*a) - mean) * inv) as f32;
        }
    }
}

/// Settings of one update.
#[derive(Debug, Clone, Copy)]
pub struct UpdateConfig {
    /// Epochs `U`.
    pub epochs: u32,
    /// Global minibatch size.
    pub minibatch: usize,
    /// Policy loss settings.
    pub loss: PpoLossConfig,
    /// Learning rate of this update.
    pub lr: f32,
    /// Gradient-norm clip per network.
    pub max_grad_norm: f32,
}

/// Means over the update's minibatch steps.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct UpdateStats {
    /// Clipped-surrogate loss.
    pub policy_loss: f32,
    /// Value loss `0.5 (V - target)^2`.
    pub value_loss: f32,
    /// Policy entropy.
    pub entropy: f32,
    /// Approximate KL(old || new).
    pub approx_kl: f32,
    /// Fraction of samples on the clipped branch.
    pub clip_fraction: f32,
    /// Policy gradient norm before clipping.
    pub policy_grad_norm: f32,
    /// Value gradient norm before clipping.
    pub value_grad_norm: f32,
    /// Minibatch steps skipped because a gradient was not finite.
    pub skipped_steps: u32,
}

/// Per-thread buffers of the update.
#[derive(Debug, Clone)]
pub struct UpdateWorkspace {
    obs: DMatrix<f32>,
    actions: DMatrix<f32>,
    log_probs: Vec<f32>,
    advantages: Vec<f32>,
    targets: Vec<f32>,
    cache_p: ForwardCache,
    cache_v: ForwardCache,
    grad_out_p: DMatrix<f32>,
    grad_out_v: DMatrix<f32>,
    grads_p: MlpGrads,
    grads_v: MlpGrads,
    stats: crate::nn::PpoBatchStats,
    value_loss: f32,
    rows: usize,
}

impl UpdateWorkspace {
    /// Buffers for these two networks.
    pub fn new(policy: &Mlp, value: &Mlp) -> Self {
        Self {
            obs: DMatrix::zeros(0, OBS_DIM),
            actions: DMatrix::zeros(0, ACTION_DIM),
            log_probs: Vec::new(),
            advantages: Vec::new(),
            targets: Vec::new(),
            cache_p: ForwardCache::new(),
            cache_v: ForwardCache::new(),
            grad_out_p: DMatrix::zeros(0, 0),
            grad_out_v: DMatrix::zeros(0, 0),
            grads_p: MlpGrads::new(policy),
            grads_v: MlpGrads::new(value),
            stats: Default::default(),
            value_loss: 0.0,
            rows: 0,
        }
    }

    /// Gathers `idx` rows of `s` and computes both networks' mean-loss gradients on them.
    fn compute(
        &mut self,
        policy: &Mlp,
        value: &Mlp,
        s: &Samples,
        idx: &[usize],
        loss: &PpoLossConfig,
    ) {
        let n = idx.len();
        self.rows = n;
        self.grads_p.zero();
        self.grads_v.zero();
        if n == 0 {
            return;
        }
        if self.obs.nrows() != n {
            self.obs = DMatrix::zeros(n, OBS_DIM);
            self.actions = DMatrix::zeros(n, ACTION_DIM);
        }
        self.log_probs.clear();
        self.advantages.clear();
        self.targets.clear();
        for (r, &i) in idx.iter().enumerate() {
            for j in 0..OBS_DIM {
                self.obs[(r, j)] = s.obs_norm[i * OBS_DIM + j];
            }
            for j in 0..ACTION_DIM {
                self.actions[(r, j)] = s.actions[i * ACTION_DIM + j];
            }
            self.log_probs.push(s.log_probs[i]);
            self.advantages.push(s.advantages[i]);
            self.targets.push(s.targets[i]);
        }
        let out = policy.forward(&self.obs, &mut self.cache_p);
        self.stats = ppo_batch_loss_grad(
            out,
            &self.actions,
            &self.log_probs,
            &self.advantages,
            loss,
            &mut self.grad_out_p,
        );
        policy.backward(&mut self.cache_p, &self.grad_out_p, &mut self.grads_p);
        let v = value.forward(&self.obs, &mut self.cache_v);
        self.value_loss = value_loss_grad(v, &self.targets, &mut self.grad_out_v);
        value.backward(&mut self.cache_v, &self.grad_out_v, &mut self.grads_v);
    }
}

/// The two networks and their optimisers.
#[derive(Debug)]
pub struct Learner<'a> {
    /// Policy network.
    pub policy: &'a mut Mlp,
    /// Value network.
    pub value: &'a mut Mlp,
    /// Policy optimiser.
    pub adam_p: &'a mut Adam,
    /// Value optimiser.
    pub adam_v: &'a mut Adam,
}

/// Runs one PPO update on `samples`; `workspaces` has one entry per thread.
///
/// As CleanRL's update: for every epoch, shuffle the batch; for every minibatch, the loss
/// gradients of both networks, global-norm clipping, one Adam step each.
pub fn update(
    learner: &mut Learner<'_>,
    samples: &Samples,
    cfg: &UpdateConfig,
    rng: &mut ChaCha8Rng,
    workspaces: &mut [UpdateWorkspace],
) -> UpdateStats {
    let n = samples.len();
    if n == 0 || workspaces.is_empty() {
        return UpdateStats::default();
    }
    let minibatch = cfg.minibatch.clamp(1, n);
    let mut order: Vec<usize> = (0..n).collect();
    let mut sums = StatSums::default();
    for _epoch in 0..cfg.epochs {
        order.shuffle(rng);
        for batch in order.chunks(minibatch) {
            let losses = minibatch_gradients(learner, samples, batch, &cfg.loss, workspaces);
            let grads = &mut workspaces[0];
            let gp = clip_global_norm(&mut [grads.grads_p.as_mut_slice()], cfg.max_grad_norm);
            let gv = clip_global_norm(&mut [grads.grads_v.as_mut_slice()], cfg.max_grad_norm);
            if !(gp.is_finite() && gv.is_finite()) {
                sums.stats.skipped_steps += 1;
                continue;
            }
            learner
                .adam_p
                .step_mlp(learner.policy, &grads.grads_p, cfg.lr);
            learner
                .adam_v
                .step_mlp(learner.value, &grads.grads_v, cfg.lr);
            sums.add(&losses, gp, gv);
        }
    }
    sums.mean()
}

/// Losses of one minibatch (means over its rows).
#[derive(Debug, Clone, Copy, Default)]
struct MinibatchLosses {
    surrogate_loss: f32,
    value_loss: f32,
    entropy: f32,
    approx_kl: f32,
    clip_fraction: f32,
}

/// Computes both networks' mean-loss gradients on the minibatch `batch` (sample indices):
/// the rows are split over the workspaces' threads, and the shares' gradients and losses
/// are averaged, weighted by rows, in share order into the first workspace's gradients.
fn minibatch_gradients(
    learner: &Learner<'_>,
    samples: &Samples,
    batch: &[usize],
    loss: &PpoLossConfig,
    workspaces: &mut [UpdateWorkspace],
) -> MinibatchLosses {
    let per = share_len(batch.len(), workspaces.len());
    let (policy, value): (&Mlp, &Mlp) = (learner.policy, learner.value);
    let parts = workspaces.iter_mut().zip(batch.chunks(per));
    let used = run_parts(parts, |_, (ws, idx)| {
        ws.compute(policy, value, samples, idx, loss)
    })
    .len();
    let (head, rest) = workspaces.split_at_mut(1);
    let head = &mut head[0];
    let total = batch.len() as f32;
    let w0 = head.rows as f32 / total;
    head.grads_p.scale(w0);
    head.grads_v.scale(w0);
    let mut l = MinibatchLosses {
        surrogate_loss: head.stats.surrogate_loss * w0,
        value_loss: head.value_loss * w0,
        entropy: head.stats.entropy * w0,
        approx_kl: head.stats.approx_kl * w0,
        clip_fraction: head.stats.clip_fraction * w0,
    };
    for ws in rest.iter().take(used.saturating_sub(1)) {
        let w = ws.rows as f32 / total;
        for (a, b) in head
            .grads_p
            .as_mut_slice()
            .iter_mut()
            .zip(ws.grads_p.as_slice())
        {
            *a += w * b;
        }
        for (a, b) in head
            .grads_v
            .as_mut_slice()
            .iter_mut()
            .zip(ws.grads_v.as_slice())
        {
            *a += w * b;
        }
        l.surrogate_loss += w * ws.stats.surrogate_loss;
        l.entropy += w * ws.stats.entropy;
        l.approx_kl += w * ws.stats.approx_kl;
        l.clip_fraction += w * ws.stats.clip_fraction;
        l.value_loss += w * ws.value_loss;
    }
    l
}

/// Sums of the per-step statistics of an update, and their means.
#[derive(Debug, Default)]
struct StatSums {
    stats: UpdateStats,
    steps: u32,
}

impl StatSums {
    fn add(&mut self, l: &MinibatchLosses, policy_grad_norm: f32, value_grad_norm: f32) {
        let s = &mut self.stats;
        s.policy_loss += l.surrogate_loss;
        s.value_loss += l.value_loss;
        s.entropy += l.entropy;
        s.approx_kl += l.approx_kl;
        s.clip_fraction += l.clip_fraction;
        s.policy_grad_norm += policy_grad_norm;
        s.value_grad_norm += value_grad_norm;
        self.steps += 1;
    }

    fn mean(self) -> UpdateStats {
        let mut s = self.stats;
        if self.steps > 0 {
            let k = self.steps as f32;
            s.policy_loss /= k;
            s.value_loss /= k;
            s.entropy /= k;
            s.approx_kl /= k;
            s.clip_fraction /= k;
            s.policy_grad_norm /= k;
            s.value_grad_norm /= k;
        }
        s
    }
}

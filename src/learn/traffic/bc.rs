//! The regression step of behaviour cloning: the policy's mean (over the mean scale) towards
//! the teacher's command, squared error, Adam, global gradient-norm clipping.

use super::dataset::{Dataset, Rows};
use crate::control::policy::set::SetPolicy;
use crate::nn::{clip_global_norm, Adam, AdamConfig, SetBatch, SetCache, SetGrads, SetNet};
use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Largest global gradient norm of one update.
pub const MAX_GRAD_NORM: f32 = 1.0;

/// Optimiser state of the set network (encoder, head).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetAdam {
    /// Encoder's moments.
    pub encoder: Adam,
    /// Head's moments.
    pub head: Adam,
}

impl SetAdam {
    /// Fresh moments for `policy`'s network.
    pub fn new(policy: &SetPolicy) -> Self {
        Self::for_net(&policy.net)
    }

    /// Fresh moments for a set network (the policy's, or a critic's).
    pub fn for_net(net: &SetNet) -> Self {
        Self {
            encoder: Adam::for_mlp(net.encoder(), AdamConfig::default()),
            head: Adam::for_mlp(net.head(), AdamConfig::default()),
        }
    }

    /// One step on `policy` with `grads` (clipped in place first); returns the norm before
    /// clipping. A non-finite gradient is skipped.
    pub fn step(&mut self, policy: &mut SetPolicy, grads: &mut SetGrads, lr: f32) -> f32 {
        self.step_net(&mut policy.net, grads, lr, MAX_GRAD_NORM)
    }

    /// One step on `net` with `grads` clipped in place to global norm `max_norm` first;
    /// returns the norm before clipping. A non-finite gradient is skipped.
    pub fn step_net(
        &mut self,
        net: &mut SetNet,
        grads: &mut SetGrads,
        lr: f32,
        max_norm: f32,
    ) -> f32 {
        let norm = clip_global_norm(
            &mut [grads.encoder.as_mut_slice(), grads.head.as_mut_slice()],
            max_norm,
        );
        if norm.is_finite() {
            self.apply(net, grads, lr);
        }
        norm
    }

    /// One Adam step on `net` with `grads` as they are (no clipping).
    pub fn apply(&mut self, net: &mut SetNet, grads: &SetGrads, lr: f32) {
        let (enc, head) = net.parts_mut();
        self.encoder.step_mlp(enc, &grads.encoder, lr);
        self.head.step_mlp(head, &grads.head, lr);
    }
}

/// Buffers of the regression.
#[derive(Debug, Clone, Default)]
pub struct BcWorkspace {
    batch: Rows,
    cache: SetCache,
    d_out: DMatrix<f32>,
}

/// The regression's loss on the mean command (in mean-scale units, where the command sent
/// is the output clamped to [-1, 1]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BcLoss {
    /// Squared error of the output against the target.
    #[default]
    Mse,
    /// Squared error, but none when the target is a limit (-1 or 1) and the output is at or
    /// beyond it: both send the same command. Plain squared error pulls every output beyond
    /// a limit back to it, and so moves a network trained by PPO (whose outputs go past the
    /// limits) even on scenes where it already sends the target.
    Saturating,
}

impl BcLoss {
    /// The error whose square is the loss of `output` against `target`.
    pub fn error(self, output: f32, target: f32) -> f32 {
        let e = output - target;
        match self {
            BcLoss::Saturating if (target >= 1.0 && e > 0.0) || (target <= -1.0 && e < 0.0) => 0.0,
            _ => e,
        }
    }
}

/// How much one regression call trains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegressSettings {
    /// Minibatch updates.
    pub updates: usize,
    /// Vehicle rows per minibatch.
    pub minibatch: usize,
    /// Learning rate.
    pub lr: f32,
    /// The loss.
    pub loss: BcLoss,
}

/// `settings.updates` minibatch steps of `settings.minibatch` rows; returns the mean loss
/// (in mean-scale units) over them.
pub fn regress<R: Rng + ?Sized>(
    policy: &mut SetPolicy,
    adam: &mut SetAdam,
    data: &Dataset,
    settings: RegressSettings,
    rng: &mut R,
    ws: &mut BcWorkspace,
) -> f64 {
    let mut loss_sum = 0.0;
    let mut grads = policy.net.grads();
    for _ in 0..settings.updates {
        data.sample(settings.minibatch, rng, &mut ws.batch);
        let n = ws.batch.target.len();
        if n == 0 {
            return 0.0;
        }
        let batch = SetBatch {
            own: &ws.batch.own,
            pairs: &ws.batch.pairs,
            owner: &ws.batch.owner,
        };
        let y = policy.net.forward(batch, &mut ws.cache);
        ws.d_out = DMatrix::zeros(n, 1);
        let mut loss = 0.0f64;
        for (i, &t) in ws.batch.target.iter().enumerate() {
            let e = settings.loss.error(y[(i, 0)], t);
            loss += f64::from(e * e);
            ws.d_out[(i, 0)] = 2.0 * e / n as f32;
        }
        loss_sum += loss / n as f64;
        grads.encoder.zero();
        grads.head.zero();
        policy
            .net
            .backward(batch, &mut ws.cache, &ws.d_out, &mut grads);
        adam.step(policy, &mut grads, settings.lr);
    }
    loss_sum / settings.updates.max(1) as f64
}

//! The PPO update of the set policy and its critic: epochs of shuffled minibatches of scene
//! steps. Policy: every vehicle row of the minibatch has its own probability ratio
//! `exp(log pi(a_i | o_i) - old)`, clipped, times its step's team advantage (MAPPO's
//! per-agent clipped surrogate with a shared advantage), averaged over the rows; the mean
//! is `MEAN_SCALE_MPS2 * net(o_i)`, the log-std is shared. Critic: squared error on the
//! value targets, per scene. One Adam step per network per minibatch after global
//! gradient-norm clipping (the policy's norm counts the log-std). Under vehicle credit each
//! row carries its own advantage and the per-vehicle critic is fitted per row instead.

use super::credit::{VehicleCritic, VehicleCriticBatch, VehicleCriticWorkspace};
use super::critic::{Critic, CriticBatch, CriticWorkspace};
use super::samples::{PolicyBatch, Samples};
use crate::control::policy::set::{SetPolicy, LOG_STD_RANGE, MEAN_SCALE_MPS2};
use crate::learn::traffic::bc::SetAdam;
use crate::nn::gaussian::ppo_sample_loss_grad;
use crate::nn::{
    clip_global_norm, Adam, AdamConfig, PpoLossConfig, SetBatch, SetCache, SetGrads, SetNet,
};
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Settings of one update.
#[derive(Debug, Clone, Copy)]
pub struct UpdateSettings {
    /// Passes over the samples.
    pub epochs: u32,
    /// Scene steps per minibatch.
    pub minibatch_steps: usize,
    /// Clip range of the ratio.
    pub clip_eps: f32,
    /// Policy learning rate (0: the policy is not updated, only the critic).
    pub lr_policy: f32,
    /// Critic learning rate.
    pub lr_critic: f32,
    /// Global gradient-norm clip per network.
    pub max_grad_norm: f32,
    /// Learning rate of the shared log-std (0: the exploration noise stays fixed).
    pub lr_log_std: f32,
    /// The update stops once a minibatch's approximate KL exceeds 1.5 x this (0: never).
    pub target_kl: f32,
    /// Weight of the shield-imitation loss (`--ppo-shield-coef`; 0: off).
    pub shield_coef: f32,
    /// Factor on every policy step of the list input's first-layer weights
    /// (`--ppo-list-lr-scale`; 1: the same step as every other weight).
    pub list_lr_scale: f32,
}

/// Where the list input's first-layer weights lie in the encoder's parameters: the column of
/// the last pair feature (weights are column-major, `hidden x inputs`).
pub fn list_column(net: &SetNet) -> std::ops::Range<usize> {
    let s = net.sizes();
    let column = s.own_dim + s.pair_dim - 1;
    column * s.encoder_hidden..(column + 1) * s.encoder_hidden
}

/// Scales the step just taken on the list input's weights by `k`: each weight goes to
/// `before + k (after - before)`, where `before` are its values before the step.
pub fn scale_list_step(net: &mut SetNet, before: &[f32], k: f32) {
    let range = list_column(net);
    let (encoder, _) = net.parts_mut();
    for (w, &b) in encoder.params_mut()[range].iter_mut().zip(before) {
        *w = b + k * (*w - b);
    }
}

/// The optimisers' state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimisers {
    /// Policy network.
    pub policy: SetAdam,
    /// The shared log-std.
    pub log_std: Adam,
    /// Critic network.
    pub critic: SetAdam,
}

impl Optimisers {
    /// Fresh moments.
    pub fn new(policy: &SetPolicy, critic: &Critic) -> Self {
        Self {
            policy: SetAdam::for_net(&policy.net),
            log_std: Adam::new(1, AdamConfig::default()),
            critic: SetAdam::for_net(&critic.net),
        }
    }
}

/// Means over the minibatch steps of an update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Clipped-surrogate loss (per row).
    pub policy_loss: f32,
    /// Critic loss (scaled units).
    pub value_loss: f32,
    /// Approximate KL(old || new) per row.
    pub approx_kl: f32,
    /// Share of rows on the clipped branch.
    pub clip_fraction: f32,
    /// Policy gradient norm before clipping.
    pub policy_grad_norm: f32,
    /// Critic gradient norm before clipping.
    pub value_grad_norm: f32,
    /// Minibatch steps taken.
    pub steps: u32,
    /// The update stopped early on the KL limit.
    #[serde(default)]
    pub stopped_on_kl: bool,
    /// Shield-imitation loss (per row, weighted; 0 when off).
    #[serde(default)]
    pub shield_loss: f32,
}

/// Buffers of the update.
#[derive(Debug, Clone, Default)]
pub struct UpdateWorkspace {
    policy: PolicyBatch,
    critic: CriticBatch,
    cache: SetCache,
    critic_ws: CriticWorkspace,
    vehicle: VehicleCriticBatch,
    vehicle_ws: VehicleCriticWorkspace,
    d_out: DMatrix<f32>,
}

/// The per-vehicle critic and its optimiser (vehicle credit).
pub struct VehicleCriticMut<'a> {
    /// The critic.
    pub critic: &'a mut VehicleCritic,
    /// Its Adam state.
    pub opt: &'a mut SetAdam,
}

/// Policy loss and gradient of one minibatch (ADDED to `grads`; `d_log_std` set).
struct PolicyLoss {
    loss: f32,
    shield_loss: f32,
    kl: f32,
    clipped: f32,
    d_log_std: f32,
}

fn policy_loss_grad(
    policy: &SetPolicy,
    b: &PolicyBatch,
    clip_eps: f32,
    shield_coef: f32,
    ws_cache: &mut SetCache,
    d_out: &mut DMatrix<f32>,
    grads: &mut SetGrads,
) -> PolicyLoss {
    let n = b.log_prob.len();
    let batch = SetBatch {
        own: &b.own,
        pairs: &b.pairs,
        owner: &b.owner,
    };
    let y = policy.net.forward(batch, ws_cache);
    *d_out = DMatrix::zeros(n, 1);
    let cfg = PpoLossConfig {
        clip_eps,
        entropy_coef: 0.0,
    };
    let inv = 1.0 / n.max(1) as f32;
    let mut out = PolicyLoss {
        loss: 0.0,
        shield_loss: 0.0,
        kl: 0.0,
        clipped: 0.0,
        d_log_std: 0.0,
    };
    let mut g = [0.0f32; 2];
    for i in 0..n {
        let outputs = [MEAN_SCALE_MPS2 * y[(i, 0)], policy.log_std];
        let s = ppo_sample_loss_grad(
            &outputs,
            &[b.action_mps2[i]],
            b.log_prob[i],
            b.advantage[i],
            &cfg,
            &mut g,
        );
        d_out[(i, 0)] = g[0] * MEAN_SCALE_MPS2 * inv;
        out.d_log_std += g[1] * inv;
        out.loss += s.loss * inv;
        out.kl += ((s.ratio - 1.0) - s.ratio.ln()) * inv;
        out.clipped += f32::from(u8::from(s.clipped)) * inv;
        // Shield imitation: pull the mean toward the supervisor's replacement, in the
        // network's own units (the mean is MEAN_SCALE_MPS2 times its output).
        let target = b.shield_mps2.get(i).copied().unwrap_or(f32::NAN);
        if shield_coef > 0.0 && target.is_finite() {
            let diff = y[(i, 0)] - target / MEAN_SCALE_MPS2;
            out.shield_loss += shield_coef * diff * diff * inv;
            d_out[(i, 0)] += 2.0 * shield_coef * diff * inv;
        }
    }
    if n > 0 {
        policy.net.backward(batch, ws_cache, d_out, grads);
    }
    out
}

/// Runs one update on `samples` (advantages as given: standardise them first). When the
/// rows carry their own advantages and `vehicle` is given, the per-vehicle critic is trained
/// on the rows' targets in place of the centralised one.
#[allow(clippy::too_many_arguments)]
pub fn update<R: Rng + ?Sized>(
    policy: &mut SetPolicy,
    critic: &mut Critic,
    opt: &mut Optimisers,
    mut vehicle: Option<VehicleCriticMut<'_>>,
    samples: &Samples,
    s: &UpdateSettings,
    rng: &mut R,
    ws: &mut UpdateWorkspace,
) -> UpdateStats {
    let n = samples.steps();
    let mut stats = UpdateStats::default();
    if n == 0 {
        return stats;
    }
    let mut order: Vec<usize> = (0..n).collect();
    let mut pg = policy.net.grads();
    let mut cg = critic.net.grads();
    let per_row = samples.has_row_advantages() && vehicle.is_some();
    let mut vg = vehicle.as_ref().map(|v| v.critic.net.grads());
    'epochs: for _ in 0..s.epochs {
        order.shuffle(rng);
        for steps in order.chunks(s.minibatch_steps.max(1)) {
            samples.gather(steps, &mut ws.policy, &mut ws.critic, &mut ws.vehicle);
            match (&mut vehicle, &mut vg) {
                (Some(v), Some(g)) if per_row => {
                    g.encoder.zero();
                    g.head.zero();
                    stats.value_loss += v.critic.loss_grad(&ws.vehicle, &mut ws.vehicle_ws, g);
                    stats.value_grad_norm +=
                        v.opt
                            .step_net(&mut v.critic.net, g, s.lr_critic, s.max_grad_norm);
                }
                _ => {
                    cg.encoder.zero();
                    cg.head.zero();
                    stats.value_loss += critic.loss_grad(&ws.critic, &mut ws.critic_ws, &mut cg);
                    stats.value_grad_norm +=
                        opt.critic
                            .step_net(&mut critic.net, &mut cg, s.lr_critic, s.max_grad_norm);
                }
            }
            if s.lr_policy > 0.0 && !ws.policy.log_prob.is_empty() {
                pg.encoder.zero();
                pg.head.zero();
                let l = policy_loss_grad(
                    policy,
                    &ws.policy,
                    s.clip_eps,
                    s.shield_coef,
                    &mut ws.cache,
                    &mut ws.d_out,
                    &mut pg,
                );
                let mut d_ls = [l.d_log_std];
                let norm = clip_global_norm(
                    &mut [pg.encoder.as_mut_slice(), pg.head.as_mut_slice(), &mut d_ls],
                    s.max_grad_norm,
                );
                if norm.is_finite() {
                    let before = (s.list_lr_scale != 1.0 && policy.list_input)
                        .then(|| policy.net.encoder().params()[list_column(&policy.net)].to_vec());
                    opt.policy.apply(&mut policy.net, &pg, s.lr_policy);
                    if let Some(before) = before {
                        scale_list_step(&mut policy.net, &before, s.list_lr_scale);
                    }
                    let mut ls = [policy.log_std];
                    if s.lr_log_std > 0.0 {
                        opt.log_std.step(&mut ls, &d_ls, s.lr_log_std);
                    }
                    policy.log_std = ls[0].clamp(LOG_STD_RANGE[0], LOG_STD_RANGE[1]);
                }
                stats.policy_loss += l.loss;
                stats.shield_loss += l.shield_loss;
                stats.approx_kl += l.kl;
                stats.clip_fraction += l.clipped;
                stats.policy_grad_norm += norm;
                if s.target_kl > 0.0 && l.kl > 1.5 * s.target_kl {
                    stats.steps += 1;
                    stats.stopped_on_kl = true;
                    break 'epochs;
                }
            }
            stats.steps += 1;
        }
    }
    let k = stats.steps.max(1) as f32;
    stats.policy_loss /= k;
    stats.shield_loss /= k;
    stats.value_loss /= k;
    stats.approx_kl /= k;
    stats.clip_fraction /= k;
    stats.policy_grad_norm /= k;
    stats.value_grad_norm /= k;
    stats
}

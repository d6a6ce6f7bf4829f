//! Diagonal Gaussian policy head and the per-sample PPO / value-loss gradients.
//!
//! The policy network's `2n` outputs are `n` means followed by `n` raw log standard deviations
//! (the paper's "16 outputs parameterise the Gaussian" over 8 accelerations). The log-std is
//! clamped to [`LOG_STD_MIN`, `LOG_STD_MAX`] = [-5, 2] (std in [0.0067, 7.4]) before use; outside
//! that range it is constant, so its gradient is zero there. Actions are NOT clipped here: the
//! environment clips them, and log-probabilities are those of the unclipped samples.

use nalgebra::DMatrix;

use super::mlp::ensure_shape;

/// Lowest log standard deviation used (raw outputs below are clamped; zero gradient there).
pub const LOG_STD_MIN: f32 = -5.0;
/// Highest log standard deviation used (raw outputs above are clamped; zero gradient there).
pub const LOG_STD_MAX: f32 = 2.0;
/// `0.5 * ln(2 pi)`.
const HALF_LN_2PI: f32 = 0.918_938_5;
/// The log-ratio `logp - old_logp` is clamped to +-this before `exp` (overflow guard; zero
/// gradient where it binds, which only happens for absurdly stale samples).
const MAX_LOG_RATIO: f32 = 20.0;

/// Number of action dimensions encoded by `outputs` (half its length).
fn action_dim(outputs: &[f32]) -> usize {
    debug_assert!(
        outputs.len().is_multiple_of(2),
        "Gaussian head needs an even number of outputs"
    );
    outputs.len() / 2
}

/// Clamped log-std and whether the raw value was inside the range (gradient passes).
#[inline]
fn clamp_log_std(raw: f32) -> (f32, bool) {
    let c = raw.clamp(LOG_STD_MIN, LOG_STD_MAX);
    (c, (LOG_STD_MIN..=LOG_STD_MAX).contains(&raw))
}

/// Log-density of `actions` (len n) under the Gaussian given by `outputs` (len 2n).
pub fn log_prob(outputs: &[f32], actions: &[f32]) -> f32 {
    let n = action_dim(outputs);
    assert_eq!(
        actions.len(),
        n,
        "actions length must be half the outputs length"
    );
    let mut lp = 0.0f32;
    for j in 0..n {
        let (ls, _) = clamp_log_std(outputs[n + j]);
        let z = (actions[j] - outputs[j]) * (-ls).exp();
        lp += -0.5 * z * z - ls - HALF_LN_2PI;
    }
    lp
}

/// Differential entropy of the Gaussian given by `outputs`: `sum(log_std) + n (0.5 + 0.5 ln 2pi)`.
pub fn entropy(outputs: &[f32]) -> f32 {
    let n = action_dim(outputs);
    (0..n)
        .map(|j| clamp_log_std(outputs[n + j]).0 + 0.5 + HALF_LN_2PI)
        .sum()
}

/// Draws `actions = mean + std * standard_normal` and returns their log-probability.
/// `standard_normal` (len n) comes from the caller's RNG, so sampling stays reproducible.
pub fn sample(outputs: &[f32], standard_normal: &[f32], actions: &mut [f32]) -> f32 {
    let n = action_dim(outputs);
    assert_eq!(standard_normal.len(), n, "noise length");
    assert_eq!(actions.len(), n, "actions length");
    let mut lp = 0.0f32;
    for j in 0..n {
        let (ls, _) = clamp_log_std(outputs[n + j]);
        let e = standard_normal[j];
        actions[j] = outputs[j] + ls.exp() * e;
        lp += -0.5 * e * e - ls - HALF_LN_2PI;
    }
    lp
}

/// The deterministic action used at evaluation time: the means (first half of `outputs`).
pub fn mean_action(outputs: &[f32], actions: &mut [f32]) {
    let n = action_dim(outputs);
    actions.copy_from_slice(&outputs[..n]);
}

/// Batched sampling for model rollouts: `outputs` is `batch x 2n`, `standard_normal` and
/// `actions` are `batch x n` (actions resized if needed), `log_probs` gets one value per row.
pub fn sample_batch(
    outputs: &DMatrix<f32>,
    standard_normal: &DMatrix<f32>,
    actions: &mut DMatrix<f32>,
    log_probs: &mut [f32],
) {
    let (batch, n2) = outputs.shape();
    let n = n2 / 2;
    assert_eq!(standard_normal.shape(), (batch, n), "noise shape");
    assert_eq!(log_probs.len(), batch, "log_probs length");
    ensure_shape(actions, batch, n);
    log_probs.fill(-(n as f32) * HALF_LN_2PI);
    // Column-wise loops: every inner loop runs over contiguous memory.
    for j in 0..n {
        let mean = outputs.column(j);
        let raw = outputs.column(n + j);
        let noise = standard_normal.column(j);
        let mut act = actions.column_mut(j);
        for i in 0..batch {
            let (ls, _) = clamp_log_std(raw[i]);
            let e = noise[i];
            act[i] = mean[i] + ls.exp() * e;
            log_probs[i] += -0.5 * e * e - ls;
        }
    }
}

/// Hyperparameters of the PPO policy loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoLossConfig {
    /// Clip range epsilon of the probability ratio (paper: 0.2).
    pub clip_eps: f32,
    /// Weight of the entropy bonus (0 disables it).
    pub entropy_coef: f32,
}

/// Per-sample result of [`ppo_sample_loss_grad`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoSampleLoss {
    /// `-min(r A, clip(r) A) - entropy_coef * H` for this sample.
    pub loss: f32,
    /// Probability ratio `r = exp(logp - old_logp)`.
    pub ratio: f32,
    /// Log-probability of the action under the current outputs.
    pub log_prob: f32,
    /// Entropy of the current Gaussian.
    pub entropy: f32,
    /// True when the clipped branch is active (the surrogate's gradient is zero).
    pub clipped: bool,
}

/// Clipped-surrogate loss of one sample and its gradient with respect to the 2n outputs.
///
/// `loss = -min(r A, clip(r, 1-eps, 1+eps) A) - c_ent H` with `r = exp(logp(a) - old_log_prob)`.
/// The gradient (written into `grad_outputs`, len 2n, overwritten) is zero for the surrogate
/// when the clipped branch is the minimum (`A > 0, r > 1+eps` or `A < 0, r < 1-eps`); ties go to
/// the unclipped branch. Log-std entries outside [-5, 2] get zero gradient (see module docs).
pub fn ppo_sample_loss_grad(
    outputs: &[f32],
    action: &[f32],
    old_log_prob: f32,
    advantage: f32,
    cfg: &PpoLossConfig,
    grad_outputs: &mut [f32],
) -> PpoSampleLoss {
    let n = action_dim(outputs);
    assert_eq!(action.len(), n, "action length");
    assert_eq!(grad_outputs.len(), 2 * n, "grad length");
    let lp = log_prob(outputs, action);
    let h = entropy(outputs);
    let raw_log_ratio = lp - old_log_prob;
    let log_ratio = raw_log_ratio.clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO);
    let ratio = log_ratio.exp();
    let clipped_ratio = ratio.clamp(1.0 - cfg.clip_eps, 1.0 + cfg.clip_eps);
    let unclipped_obj = ratio * advantage;
    let clipped_obj = clipped_ratio * advantage;
    let clipped = clipped_obj < unclipped_obj;
    let surrogate = unclipped_obj.min(clipped_obj);
    // d loss / d logp for the surrogate part.
    let dl_dlogp = if clipped || log_ratio != raw_log_ratio {
        0.0
    } else {
        -advantage * ratio
    };
    for j in 0..n {
        let (ls, inside) = clamp_log_std(outputs[n + j]);
        let inv_var = (-2.0 * ls).exp();
        let diff = action[j] - outputs[j];
        // d logp / d mean = (a - mu) / sigma^2 ; d logp / d log_std = (a-mu)^2/sigma^2 - 1.
        grad_outputs[j] = dl_dlogp * diff * inv_var;
        grad_outputs[n + j] = if inside {
            dl_dlogp * (diff * diff * inv_var - 1.0) - cfg.entropy_coef
        } else {
            0.0
        };
    }
    PpoSampleLoss {
        loss: -surrogate - cfg.entropy_coef * h,
        ratio,
        log_prob: lp,
        entropy: h,
        clipped,
    }
}

/// Minibatch statistics of [`ppo_batch_loss_grad`] (all means over the batch).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PpoBatchStats {
    /// Mean total loss (surrogate + entropy term) — the quantity whose gradient is returned.
    pub loss: f32,
    /// Mean clipped-surrogate loss alone.
    pub surrogate_loss: f32,
    /// Mean entropy.
    pub entropy: f32,
    /// Mean `(r - 1) - ln r`, a non-negative estimate of KL(old || new).
    pub approx_kl: f32,
    /// Fraction of samples on the clipped branch.
    pub clip_fraction: f32,
}

/// PPO policy loss over a minibatch: `outputs` is `batch x 2n`, `actions` is `batch x n`.
/// Writes d(mean loss)/d(outputs) into `grad_outputs` (resized to `batch x 2n`), ready for
/// [`super::Mlp::backward`].
pub fn ppo_batch_loss_grad(
    outputs: &DMatrix<f32>,
    actions: &DMatrix<f32>,
    old_log_probs: &[f32],
    advantages: &[f32],
    cfg: &PpoLossConfig,
    grad_outputs: &mut DMatrix<f32>,
) -> PpoBatchStats {
    let (batch, n2) = outputs.shape();
    let n = n2 / 2;
    assert_eq!(actions.shape(), (batch, n), "actions shape");
    assert_eq!(old_log_probs.len(), batch, "old_log_probs length");
    assert_eq!(advantages.len(), batch, "advantages length");
    ensure_shape(grad_outputs, batch, n2);
    if batch == 0 {
        return PpoBatchStats::default();
    }
    let inv_batch = 1.0 / batch as f32;
    let mut out_row = vec![0.0f32; n2];
    let mut act_row = vec![0.0f32; n];
    let mut grad_row = vec![0.0f32; n2];
    let (mut loss, mut surr, mut ent, mut kl, mut clipped) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..batch {
        for (j, v) in out_row.iter_mut().enumerate() {
            *v = outputs[(i, j)];
        }
        for (j, v) in act_row.iter_mut().enumerate() {
            *v = actions[(i, j)];
        }
        let s = ppo_sample_loss_grad(
            &out_row,
            &act_row,
            old_log_probs[i],
            advantages[i],
            cfg,
            &mut grad_row,
        );
        for (j, g) in grad_row.iter().enumerate() {
            grad_outputs[(i, j)] = g * inv_batch;
        }
        loss += f64::from(s.loss);
        surr += f64::from(s.loss + cfg.entropy_coef * s.entropy);
        ent += f64::from(s.entropy);
        kl += f64::from(
            (s.ratio - 1.0) - (s.log_prob - old_log_probs[i]).clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO),
        );
        clipped += usize::from(s.clipped);
    }
    let b = batch as f64;
    PpoBatchStats {
        loss: (loss / b) as f32,
        surrogate_loss: (surr / b) as f32,
        entropy: (ent / b) as f32,
        approx_kl: (kl / b) as f32,
        clip_fraction: clipped as f32 / batch as f32,
    }
}

/// Value loss `mean(0.5 (v - target)^2)` over a minibatch; `values` is `batch x 1`.
/// Writes d(loss)/d(values) = (v - target) / batch into `grad_values` (resized).
pub fn value_loss_grad(
    values: &DMatrix<f32>,
    targets: &[f32],
    grad_values: &mut DMatrix<f32>,
) -> f32 {
    let batch = values.nrows();
    assert_eq!(values.ncols(), 1, "value net has one output");
    assert_eq!(targets.len(), batch, "targets length");
    ensure_shape(grad_values, batch, 1);
    if batch == 0 {
        return 0.0;
    }
    let inv_batch = 1.0 / batch as f32;
    let mut loss = 0.0f64;
    for ((g, v), t) in grad_values.iter_mut().zip(values.iter()).zip(targets) {
        let d = v - t;
        loss += 0.5 * f64::from(d) * f64::from(d);
        *g = d * inv_batch;
    }
    (loss / batch as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_prob_and_entropy_match_closed_form() {
        let outputs = [0.5f32, -1.0, 0.3, -0.7];
        let actions = [0.1f32, -0.2];
        let mut expected = 0.0f64;
        for j in 0..2 {
            let (mu, ls, a) = (
                f64::from(outputs[j]),
                f64::from(outputs[2 + j]),
                f64::from(actions[j]),
            );
            let s = ls.exp();
            expected +=
                -(a - mu).powi(2) / (2.0 * s * s) - (s * (2.0 * std::f64::consts::PI).sqrt()).ln();
        }
        assert!((f64::from(log_prob(&outputs, &actions)) - expected).abs() < 1e-5);
        let h: f64 = (0..2)
            .map(|j| {
                0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln()
                    + f64::from(outputs[2 + j])
            })
            .sum();
        assert!((f64::from(entropy(&outputs)) - h).abs() < 1e-5);
    }

    #[test]
    fn sample_is_consistent_with_log_prob() {
        let outputs = [0.5f32, -1.0, 1.5, -0.7, 3.0, -9.0];
        let noise = [0.3f32, -1.2, 2.0];
        let mut a = [0.0f32; 3];
        let lp = sample(&outputs, &noise, &mut a);
        assert!((lp - log_prob(&outputs, &a)).abs() < 1e-4);
        // log-std 3.0 is clamped to 2.0, -9.0 to -5.0.
        assert!((a[1] - (-1.0 + 2f32.exp() * -1.2)).abs() < 1e-5);
        assert!((a[2] - (1.5 + (-5f32).exp() * 2.0)).abs() < 1e-6);
        let mut m = [0.0f32; 3];
        mean_action(&outputs, &mut m);
        assert_eq!(m, [0.5, -1.0, 1.5]);
        // Batched sampling gives the same numbers.
        let o = DMatrix::from_row_slice(1, 6, &outputs);
        let z = DMatrix::from_row_slice(1, 3, &noise);
        let mut acts = DMatrix::zeros(0, 0);
        let mut lps = [0.0f32];
        sample_batch(&o, &z, &mut acts, &mut lps);
        for j in 0..3 {
            assert!((acts[(0, j)] - a[j]).abs() < 1e-6);
        }
        assert!((lps[0] - lp).abs() < 1e-5);
    }

    #[test]
    fn clipping_zeroes_surrogate_gradient_and_log_std_bounds() {
        let cfg = PpoLossConfig {
            clip_eps: 0.2,
            entropy_coef: 0.0,
        };
        let outputs = [0.2f32, 0.1, -7.0, 0.0];
        let action = [0.5f32, 0.0];
        let lp = log_prob(&outputs, &action);
        let mut g = [0.0f32; 4];
        // ratio e^0.5 > 1.2 with positive advantage: clipped, zero gradient.
        let s = ppo_sample_loss_grad(&outputs, &action, lp - 0.5, 1.0, &cfg, &mut g);
        assert!(s.clipped);
        assert_eq!(g, [0.0; 4]);
        assert!((s.loss + 1.2).abs() < 1e-6);
        // Same ratio with negative advantage: unclipped branch, gradient flows, except through
        // the clamped log-std (-7 < -5).
        let s = ppo_sample_loss_grad(&outputs, &action, lp - 0.5, -1.0, &cfg, &mut g);
        assert!(!s.clipped);
        assert!(g[0] != 0.0 && g[1] != 0.0 && g[3] != 0.0);
        assert_eq!(g[2], 0.0);
    }

    #[test]
    fn value_loss_values() {
        let v = DMatrix::from_column_slice(2, 1, &[1.0f32, -1.0]);
        let mut g = DMatrix::zeros(0, 0);
        let l = value_loss_grad(&v, &[0.0, 1.0], &mut g);
        assert!((l - 0.25 * (1.0 + 4.0)).abs() < 1e-6);
        assert_eq!(g.as_slice(), &[0.5, -1.0]);
    }
}

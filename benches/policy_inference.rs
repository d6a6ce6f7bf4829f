//! Benchmark of the neural-network code: single-observation policy inference (the real-time
//! path), batched forward+backward on PPO minibatches, and batched model-rollout inference.
//! Plain `std::time::Instant`; run with `cargo bench --bench policy_inference`.

use std::hint::black_box;
use std::time::Instant;

use crossway::nn::gaussian::{mean_action, ppo_batch_loss_grad, value_loss_grad};
use crossway::nn::{
    Adam, AdamConfig, BatchScratch, ForwardCache, Mlp, MlpGrads, Normalizer, PpoLossConfig,
};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The crate's one percentile rule (nearest rank).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    crossway::stats::nearest_rank(sorted, p)
}

fn report(name: &str, unit: &str, mut samples: Vec<f64>) {
    crossway::stats::sort(&mut samples);
    println!(
        "{name:<58} median {:>10.3} {unit}   p99 {:>10.3} {unit}   min {:>10.3} {unit}   (n = {})",
        percentile(&samples, 0.5),
        percentile(&samples, 0.99),
        samples[0],
        samples.len()
    );
}

fn random_matrix(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> DMatrix<f32> {
    DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-1.5f32..1.5))
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut policy =
        Mlp::new_orthogonal(&[16, 128, 128, 16], 1.0, &mut rng).unwrap_or_else(|e| panic!("{e}"));
    let value =
        Mlp::new_orthogonal(&[16, 128, 128, 1], 1.0, &mut rng).unwrap_or_else(|e| panic!("{e}"));
    let mut norm = Normalizer::new(16);
    norm.update_batch(&random_matrix(1000, 16, &mut rng));
    norm.freeze();
    let obs: Vec<Vec<f32>> = (0..256)
        .map(|_| (0..16).map(|_| rng.random_range(-3.0f32..3.0)).collect())
        .collect();

    // --- single observation, policy net ---
    let mut scratch = policy.inference_scratch();
    let mut out = [0.0f32; 16];
    for k in 0..200_000 {
        policy.forward_one(&obs[k % 256], &mut scratch, &mut out);
    }
    const GROUP: usize = 64;
    let mut per_call = Vec::with_capacity(20_000);
    for s in 0..20_000 {
        let t = Instant::now();
        for k in 0..GROUP {
            policy.forward_one(black_box(&obs[(s + k) % 256]), &mut scratch, &mut out);
            black_box(&out);
        }
        per_call.push(t.elapsed().as_nanos() as f64 / GROUP as f64);
    }
    report(
        "policy forward_one 16-128-128-16 (groups of 64 calls)",
        "ns",
        per_call,
    );
    let mut single = Vec::with_capacity(100_000);
    for s in 0..100_000 {
        let t = Instant::now();
        policy.forward_one(black_box(&obs[s % 256]), &mut scratch, &mut out);
        black_box(&out);
        single.push(t.elapsed().as_nanos() as f64);
    }
    report(
        "policy forward_one, each call timed (incl. Instant)",
        "ns",
        single,
    );

    // Full real-time decision: normalise + forward + mean action.
    let mut z = [0.0f32; 16];
    let mut act = [0.0f32; 8];
    let mut full = Vec::with_capacity(20_000);
    for s in 0..20_000 {
        let t = Instant::now();
        for k in 0..GROUP {
            norm.normalize_one(black_box(&obs[(s + k) % 256]), &mut z);
            policy.forward_one(&z, &mut scratch, &mut out);
            mean_action(&out, &mut act);
            black_box(&act);
        }
        full.push(t.elapsed().as_nanos() as f64 / GROUP as f64);
    }
    report("normalise + policy forward_one + mean action", "ns", full);

    let mut vscratch = value.inference_scratch();
    let mut vout = [0.0f32; 1];
    let mut vcalls = Vec::with_capacity(20_000);
    for s in 0..20_000 {
        let t = Instant::now();
        for k in 0..GROUP {
            value.forward_one(black_box(&obs[(s + k) % 256]), &mut vscratch, &mut vout);
            black_box(&vout);
        }
        vcalls.push(t.elapsed().as_nanos() as f64 / GROUP as f64);
    }
    report("value forward_one 16-128-128-1", "ns", vcalls);

    // --- PPO minibatch of 1024: forward + loss gradient + backward ---
    let batch = 1024;
    let x = random_matrix(batch, 16, &mut rng);
    let actions = random_matrix(batch, 8, &mut rng);
    let old_lp: Vec<f32> = (0..batch)
        .map(|_| rng.random_range(-12.0f32..-8.0))
        .collect();
    let adv: Vec<f32> = (0..batch).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let targets: Vec<f32> = (0..batch).map(|_| rng.random_range(-5.0f32..5.0)).collect();
    let cfg = PpoLossConfig {
        clip_eps: 0.2,
        entropy_coef: 0.0,
    };
    let mut cache = ForwardCache::new();
    let mut g_out = DMatrix::zeros(0, 0);
    let mut pgrads = MlpGrads::new(&policy);
    let mut vgrads = MlpGrads::new(&value);
    let reps = 200;
    let mut t_policy = Vec::new();
    let mut t_policy_fwd = Vec::new();
    for r in 0..reps + 10 {
        let t = Instant::now();
        let y = policy.forward(&x, &mut cache);
        let t_fwd = t.elapsed();
        let stats = ppo_batch_loss_grad(y, &actions, &old_lp, &adv, &cfg, &mut g_out);
        pgrads.zero();
        policy.backward(&mut cache, &g_out, &mut pgrads);
        let el = t.elapsed();
        black_box(stats);
        if r >= 10 {
            t_policy.push(el.as_secs_f64() * 1e3);
            t_policy_fwd.push(t_fwd.as_secs_f64() * 1e3);
        }
    }
    report("policy forward (1024, with cache)", "ms", t_policy_fwd);
    report(
        "policy forward + PPO loss grad + backward (1024)",
        "ms",
        t_policy.clone(),
    );
    let mut t_value = Vec::new();
    for r in 0..reps + 10 {
        let t = Instant::now();
        let v = value.forward(&x, &mut cache);
        let l = value_loss_grad(v, &targets, &mut g_out);
        vgrads.zero();
        value.backward(&mut cache, &g_out, &mut vgrads);
        let el = t.elapsed();
        black_box(l);
        if r >= 10 {
            t_value.push(el.as_secs_f64() * 1e3);
        }
    }
    report(
        "value forward + value loss grad + backward (1024)",
        "ms",
        t_value,
    );
    let mut adam = Adam::for_mlp(&policy, AdamConfig::default());
    let mut t_adam = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        adam.step_mlp(&mut policy, &pgrads, 1e-9);
        t_adam.push(t.elapsed().as_secs_f64() * 1e6);
    }
    report("Adam step, policy net (36,624 params)", "us", t_adam);
    // Flop rate of the pure matrix products for reference.
    let macs = (16 * 128 + 128 * 128 + 128 * 16) as f64 * batch as f64;
    let mut sorted = t_policy.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "  (policy fwd+bwd = 3 x {:.1} M multiply-adds -> {:.1} GFLOP/s at the median)",
        macs / 1e6,
        3.0 * 2.0 * macs / (percentile(&sorted, 0.5) * 1e-3) / 1e9
    );

    // --- batched inference for model rollouts ---
    let xb = random_matrix(2048, 16, &mut rng);
    let mut bs = BatchScratch::default();
    let mut yb = DMatrix::zeros(0, 0);
    let mut t_batch = Vec::new();
    for r in 0..reps + 10 {
        let t = Instant::now();
        policy.forward_batch(&xb, &mut bs, &mut yb);
        let el = t.elapsed();
        black_box(&yb);
        if r >= 10 {
            t_batch.push(el.as_secs_f64() * 1e3);
        }
    }
    let per_state: Vec<f64> = t_batch.iter().map(|ms| ms * 1e6 / 2048.0).collect();
    report("policy forward_batch (2048 states)", "ms", t_batch);
    report("  ... per state", "ns", per_state);
}

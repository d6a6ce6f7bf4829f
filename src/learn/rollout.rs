//! Real-environment rollouts: each worker is one noisy simulator stepped with the stochastic
//! policy for `B` steps per iteration; episodes run on across iterations. Workers are split
//! over threads; each worker's segment is filled independently (single-observation forwards,
//! no allocation per step once the segment buffers have grown).

use super::gae::StepEnd;
use super::noise;
use super::seeds::stream_rng;
use crate::control::policy::{encode_vehicles, ACTION_DIM, OBS_DIM};
use crate::nn::{gaussian, InferenceScratch, Mlp, Normalizer};
use crate::parallel::{run_parts, share_len};
use crate::scenario::params::SLOT_COUNT;
use crate::scenario::{Outcome, Simulator, VehicleState, WorldParams};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeStat {
    /// Sum of rewards.
    pub reward: f64,
    /// Steps.
    pub length: u32,
    /// How it ended.
    pub outcome: Outcome,
}

/// One worker's samples of one iteration (row-major per-step arrays).
#[derive(Debug, Clone, Default)]
pub struct Segment {
    /// Normalised observations, `OBS_DIM` per step.
    pub obs_norm: Vec<f32>,
    /// Raw observations, `OBS_DIM` per step (for the normaliser update).
    pub obs_raw: Vec<f32>,
    /// Unclipped sampled actions, `ACTION_DIM` per step.
    pub actions: Vec<f32>,
    /// Log-probabilities of the actions under the sampling policy.
    pub log_probs: Vec<f32>,
    /// `V(s_t)`.
    pub values: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// How each step ended.
    pub ends: Vec<StepEnd>,
    /// `V` of the state after the last step.
    pub last_value: f32,
    /// Simulator states before each step, `SLOT_COUNT` per step (kept for MA-PPO only).
    pub states: Vec<VehicleState>,
    /// Episodes finished during the segment.
    pub episodes: Vec<EpisodeStat>,
}

impl Segment {
    fn clear(&mut self) {
        self.obs_norm.clear();
        self.obs_raw.clear();
        self.actions.clear();
        self.log_probs.clear();
        self.values.clear();
        self.rewards.clear();
        self.ends.clear();
        self.states.clear();
        self.episodes.clear();
    }

    /// Steps in the segment.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when the segment holds no step.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
}

/// One environment and its running episode.
#[derive(Debug, Clone)]
pub struct EnvWorker {
    sim: Simulator,
    obs: [f32; OBS_DIM],
    ep_reward: f64,
    seed_limit: u64,
    started: bool,
    noise: [f32; ACTION_DIM],
    noise_correlation: f32,
    fresh_noise: bool,
}

/// The networks and normaliser a rollout samples with (read-only).
#[derive(Debug, Clone, Copy)]
pub struct Actor<'a> {
    /// Policy network.
    pub policy: &'a Mlp,
    /// Value network.
    pub value: &'a Mlp,
    /// Observation normaliser (not updated during rollouts).
    pub normalizer: &'a Normalizer,
}

/// Per-thread inference buffers.
struct Scratch {
    p: InferenceScratch,
    v: InferenceScratch,
    obs_n: [f32; OBS_DIM],
    out: [f32; 2 * ACTION_DIM],
    value: [f32; 1],
    action: [f32; ACTION_DIM],
    cmd: [f64; ACTION_DIM],
}

impl Scratch {
    fn new(actor: &Actor<'_>) -> Self {
        Self {
            p: actor.policy.inference_scratch(),
            v: actor.value.inference_scratch(),
            obs_n: [0.0; OBS_DIM],
            out: [0.0; 2 * ACTION_DIM],
            value: [0.0],
            action: [0.0; ACTION_DIM],
            cmd: [0.0; ACTION_DIM],
        }
    }

    fn value_of(&mut self, actor: &Actor<'_>, obs: &[f32; OBS_DIM]) -> f32 {
        actor.normalizer.normalize_one(obs, &mut self.obs_n);
        actor
            .value
            .forward_one(&self.obs_n, &mut self.v, &mut self.value);
        self.value[0]
    }
}

impl EnvWorker {
    /// A worker on the noisy world; training episode seeds are drawn from `[0, seed_limit)`;
    /// exploration noise is correlated from step to step by `noise_correlation` (0: white).
    pub fn new(world: WorldParams, seed_limit: u64, noise_correlation: f32) -> Self {
        Self {
            sim: Simulator::new(world),
            obs: [0.0; OBS_DIM],
            ep_reward: 0.0,
            seed_limit: seed_limit.max(1),
            started: false,
            noise: [0.0; ACTION_DIM],
            noise_correlation,
            fresh_noise: true,
        }
    }

    fn new_episode(&mut self, rng: &mut ChaCha8Rng) {
        let seed = rng.random_range(0..self.seed_limit);
        self.sim.reset_seed(seed);
        encode_vehicles(self.sim.vehicles(), &mut self.obs);
        self.ep_reward = 0.0;
        self.started = true;
        self.fresh_noise = true;
    }

    /// Runs `steps` steps with the stochastic policy into `seg` (cleared first).
    fn collect(
        &mut self,
        actor: &Actor<'_>,
        steps: usize,
        keep_states: bool,
        rng: &mut ChaCha8Rng,
        scratch: &mut Scratch,
        seg: &mut Segment,
    ) {
        seg.clear();
        if !self.started {
            self.new_episode(rng);
        }
        for _ in 0..steps {
            actor
                .normalizer
                .normalize_one(&self.obs, &mut scratch.obs_n);
            actor
                .policy
                .forward_one(&scratch.obs_n, &mut scratch.p, &mut scratch.out);
            actor
                .value
                .forward_one(&scratch.obs_n, &mut scratch.v, &mut scratch.value);
            if self.fresh_noise {
                noise::draw_fresh(&mut self.noise, rng);
                self.fresh_noise = false;
            } else {
                noise::advance(&mut self.noise, self.noise_correlation, rng);
            }
            let logp = gaussian::sample(&scratch.out, &self.noise, &mut scratch.action);
            for (c, a) in scratch.cmd.iter_mut().zip(&scratch.action) {
                *c = f64::from(*a);
            }
            if keep_states {
                let vs = self.sim.vehicles();
                debug_assert_eq!(vs.len(), SLOT_COUNT);
                seg.states
                    .extend_from_slice(&vs[..SLOT_COUNT.min(vs.len())]);
            }
            seg.obs_norm.extend_from_slice(&scratch.obs_n);
            seg.obs_raw.extend_from_slice(&self.obs);
            seg.actions.extend_from_slice(&scratch.action);
            seg.log_probs.push(logp);
            seg.values.push(scratch.value[0]);
            let report = self.sim.step(&scratch.cmd);
            seg.rewards.push(report.reward as f32);
            self.ep_reward += report.reward;
            encode_vehicles(self.sim.vehicles(), &mut self.obs);
            let end = match report.outcome {
                None => StepEnd::Continue,
                Some(Outcome::Timeout) => StepEnd::Truncated(scratch.value_of(actor, &self.obs)),
                Some(_) => StepEnd::Terminal,
            };
            seg.ends.push(end);
            if let Some(outcome) = report.outcome {
                seg.episodes.push(EpisodeStat {
                    reward: self.ep_reward,
                    length: self.sim.steps(),
                    outcome,
                });
                self.new_episode(rng);
            }
        }
        seg.last_value = scratch.value_of(actor, &self.obs);
    }
}

/// Collects one segment per worker, splitting workers over `threads` threads. Worker `w` of
/// iteration `it` draws its action noise and episode seeds from the stream `(seed, it, w)`.
pub fn collect_all(
    workers: &mut [EnvWorker],
    segments: &mut [Segment],
    actor: &Actor<'_>,
    steps: usize,
    keep_states: bool,
    seed: u64,
    iteration: u32,
    threads: usize,
) {
    assert_eq!(workers.len(), segments.len());
    let per = share_len(workers.len(), threads);
    let parts = workers.chunks_mut(per).zip(segments.chunks_mut(per));
    run_parts(parts, |c, (ws, ss)| {
        let mut scratch = Scratch::new(actor);
        for (k, (w, s)) in ws.iter_mut().zip(ss.iter_mut()).enumerate() {
            let mut rng = stream_rng(seed, 1, u64::from(iteration), (c * per + k) as u64);
            w.collect(actor, steps, keep_states, &mut rng, &mut scratch, s);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::policy::{POLICY_SIZES, VALUE_SIZES};
    use rand::SeedableRng;

    #[test]
    fn workers_draw_the_same_samples_whatever_the_thread_count() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let policy = Mlp::new_orthogonal(&POLICY_SIZES, 0.01, &mut rng).expect("sizes");
        let value = Mlp::new_orthogonal(&VALUE_SIZES, 1.0, &mut rng).expect("sizes");
        let normalizer = Normalizer::new(OBS_DIM);
        let actor = Actor {
            policy: &policy,
            value: &value,
            normalizer: &normalizer,
        };
        let run = |threads| {
            let mut workers: Vec<_> = (0..5)
                .map(|_| EnvWorker::new(WorldParams::default(), 1000, 0.5))
                .collect();
            let mut segments = vec![Segment::default(); 5];
            collect_all(&mut workers, &mut segments, &actor, 40, true, 7, 0, threads);
            segments
                .iter()
                .map(|s| (s.actions.clone(), s.rewards.clone(), s.states.len()))
                .collect::<Vec<_>>()
        };
        let one = run(1);
        assert!(one
            .iter()
            .all(|(a, _, n)| a.len() == 40 * ACTION_DIM && *n == 40 * SLOT_COUNT));
        assert_eq!(run(2), one);
        assert_eq!(run(3), one);
    }
}

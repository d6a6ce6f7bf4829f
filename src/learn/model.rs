//! MA-PPO's virtual samples (Algorithm 1, lines 17-23): buffer states extended to depth `D`
//! with the current policy on the prior model (the same simulator without noise, same reward
//! and events), batched so that every depth step is one policy and one value forward over a
//! whole chunk of states (matrix products).
//!
//! For start state `s_i` the rollout gives `(s_0 = s_i, a_0, r_0, s_1, ..., s_D)`; the sample
//! trained on is `(s_i, a_0, log pi(a_0|s_i))` with advantage
//! `A_i = sum_{l<D} (gamma lambda)^l delta_l`, `delta_l = r_l + gamma V(s_{l+1}) - V(s_l)`
//! (`V = 0` after a terminal step, where the sum stops), and value target `A_i + V(s_i)`.
//! The model has no step limit within the depth: a real timeout is not terminal either.

use super::noise;
use super::ppo::Samples;
use super::rollout::Actor;
use super::seeds::stream_rng;
use crate::control::policy::{encode_vehicles, ACTION_DIM, OBS_DIM};
use crate::nn::{gaussian, BatchScratch};
use crate::parallel::{run_parts, share_len};
use crate::scenario::params::SLOT_COUNT;
use crate::scenario::{Simulator, VehicleState, WorldParams};
use nalgebra::DMatrix;
use rand_chacha::ChaCha8Rng;

/// States extended together by one thread (one forward per depth step over this many rows).
pub const MODEL_CHUNK: usize = 1024;

/// One thread's simulators and matrices for model rollouts (allocated once, reused).
#[derive(Debug)]
pub struct ModelWorkspace {
    sims: Vec<Simulator>,
    obs: DMatrix<f32>,
    out: DMatrix<f32>,
    values: DMatrix<f32>,
    noise: DMatrix<f32>,
    actions: DMatrix<f32>,
    log_probs: Vec<f32>,
    scratch: BatchScratch,
    raw: [f32; OBS_DIM],
    cmd: [f64; ACTION_DIM],
    part: Samples,
    virtual_steps: u64,
    noise_correlation: f32,
}

impl ModelWorkspace {
    /// Workspace for rollouts on `prior` (the noise-free world) to depth `depth`, with
    /// exploration noise correlated from step to step by `noise_correlation` (0: white).
    pub fn new(prior: WorldParams, depth: u32, noise_correlation: f32) -> Self {
        let world = WorldParams {
            max_steps: depth.saturating_add(1),
            ..prior.prior_model()
        };
        Self {
            sims: (0..MODEL_CHUNK).map(|_| Simulator::new(world)).collect(),
            obs: DMatrix::zeros(0, OBS_DIM),
            out: DMatrix::zeros(0, 0),
            values: DMatrix::zeros(0, 0),
            noise: DMatrix::zeros(0, ACTION_DIM),
            actions: DMatrix::zeros(0, 0),
            log_probs: Vec::new(),
            scratch: BatchScratch::default(),
            raw: [0.0; OBS_DIM],
            cmd: [0.0; ACTION_DIM],
            part: Samples::default(),
            virtual_steps: 0,
            noise_correlation,
        }
    }

    fn encode_row(&mut self, k: usize) {
        encode_vehicles(self.sims[k].vehicles(), &mut self.raw);
        for j in 0..OBS_DIM {
            self.obs[(k, j)] = self.raw[j];
        }
    }

    /// Extends each state of `starts` (SLOT_COUNT vehicles per state) and appends the
    /// samples to `self.part`.
    fn run(
        &mut self,
        actor: &Actor<'_>,
        starts: &[VehicleState],
        depth: u32,
        gamma: f32,
        lambda: f32,
        rng: &mut ChaCha8Rng,
    ) {
        self.part.clear();
        self.virtual_steps = 0;
        for chunk in starts.chunks(MODEL_CHUNK * SLOT_COUNT) {
            self.run_chunk(actor, chunk, depth, gamma, lambda, rng);
        }
    }

    fn run_chunk(
        &mut self,
        actor: &Actor<'_>,
        chunk: &[VehicleState],
        depth: u32,
        gamma: f32,
        lambda: f32,
        rng: &mut ChaCha8Rng,
    ) {
        let c = chunk.len() / SLOT_COUNT;
        if self.obs.nrows() != c {
            self.obs = DMatrix::zeros(c, OBS_DIM);
            self.noise = DMatrix::zeros(c, ACTION_DIM);
            self.log_probs = vec![0.0; c];
        }
        let mut alive = vec![true; c];
        let mut adv = vec![0.0f32; c];
        let mut coef = vec![1.0f32; c];
        let mut prev_v = vec![0.0f32; c];
        let mut reward = vec![0.0f32; c];
        let mut terminal = vec![false; c];
        let mut v0 = vec![0.0f32; c];
        for k in 0..c {
            self.sims[k].reset_states(0, &chunk[k * SLOT_COUNT..(k + 1) * SLOT_COUNT]);
            self.encode_row(k);
        }
        actor.normalizer.normalize_batch(&mut self.obs);
        let base = self.part.len();
        for t in 0..=depth {
            actor
                .value
                .forward_batch(&self.obs, &mut self.scratch, &mut self.values);
            if t > 0 {
                for k in 0..c {
                    if !alive[k] {
                        continue;
                    }
                    let v_next = if terminal[k] {
                        0.0
                    } else {
                        self.values[(k, 0)]
                    };
                    adv[k] += coef[k] * (reward[k] + gamma * v_next - prev_v[k]);
                    coef[k] *= gamma * lambda;
                    if terminal[k] {
                        alive[k] = false;
                    }
                }
            }
            if t == depth {
                break;
            }
            for k in 0..c {
                prev_v[k] = self.values[(k, 0)];
            }
            actor
                .policy
                .forward_batch(&self.obs, &mut self.scratch, &mut self.out);
            if t == 0 {
                noise::draw_fresh(self.noise.as_mut_slice(), rng);
            } else {
                noise::advance(self.noise.as_mut_slice(), self.noise_correlation, rng);
            }
            gaussian::sample_batch(
                &self.out,
                &self.noise,
                &mut self.actions,
                &mut self.log_probs,
            );
            if t == 0 {
                for k in 0..c {
                    v0[k] = self.values[(k, 0)];
                    for j in 0..OBS_DIM {
                        self.part.obs_norm.push(self.obs[(k, j)]);
                    }
                    for j in 0..ACTION_DIM {
                        self.part.actions.push(self.actions[(k, j)]);
                    }
                    self.part.log_probs.push(self.log_probs[k]);
                }
            }
            for k in 0..c {
                if !alive[k] {
                    continue;
                }
                for j in 0..ACTION_DIM {
                    self.cmd[j] = f64::from(self.actions[(k, j)]);
                }
                let report = self.sims[k].step(&self.cmd);
                self.virtual_steps += 1;
                reward[k] = report.reward as f32;
                terminal[k] = report.outcome.is_some();
                self.encode_row(k);
            }
            actor.normalizer.normalize_batch(&mut self.obs);
        }
        debug_assert_eq!(self.part.len(), base + c);
        for k in 0..c {
            self.part.advantages.push(adv[k]);
            self.part.targets.push(adv[k] + v0[k]);
        }
    }
}

/// Extends every start state (SLOT_COUNT vehicles each) over the workspaces' threads and
/// returns the virtual samples in `out` (cleared first) and the number of virtual steps.
pub fn model_rollouts(
    actor: &Actor<'_>,
    starts: &[VehicleState],
    depth: u32,
    gamma: f32,
    lambda: f32,
    seed: u64,
    iteration: u32,
    workspaces: &mut [ModelWorkspace],
    out: &mut Samples,
) -> u64 {
    out.clear();
    let used = split_over_workspaces(workspaces, starts, |t, ws, st| {
        let mut rng = stream_rng(seed, 3, u64::from(iteration), t as u64);
        ws.run(actor, st, depth, gamma, lambda, &mut rng);
    });
    let mut steps = 0;
    for ws in workspaces.iter().take(used) {
        out.obs_norm.extend_from_slice(&ws.part.obs_norm);
        out.actions.extend_from_slice(&ws.part.actions);
        out.log_probs.extend_from_slice(&ws.part.log_probs);
        out.advantages.extend_from_slice(&ws.part.advantages);
        out.targets.extend_from_slice(&ws.part.targets);
        steps += ws.virtual_steps;
    }
    steps
}

/// Splits `starts` (SLOT_COUNT vehicles per state) into one contiguous share per workspace
/// and runs `f(thread index, workspace, share)` for each over
/// [`run_parts`](crate::parallel::run_parts). Returns how many workspaces got a share: their
/// results, in order, cover the states in order. Shared by MA-PPO's model rollouts and the
/// yield guide's predictions.
pub fn split_over_workspaces<W: Send>(
    workspaces: &mut [W],
    starts: &[VehicleState],
    f: impl Fn(usize, &mut W, &[VehicleState]) + Sync,
) -> usize {
    let per = share_len(starts.len() / SLOT_COUNT, workspaces.len()) * SLOT_COUNT;
    let parts = workspaces.iter_mut().zip(starts.chunks(per));
    run_parts(parts, |t, (ws, st)| f(t, ws, st)).len()
}

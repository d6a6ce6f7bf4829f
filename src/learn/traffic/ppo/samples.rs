//! PPO samples of the set policy, grouped by scene step: per step the scene's features, the
//! team reward, the critic's value, how the step ended and (after [`Samples::finish_episode`]
//! or from a virtual rollout) the team advantage and value target; per vehicle of the step
//! its set observation, the command it took and that command's log-probability. Minibatches
//! are drawn by scene steps, so the critic sees whole scenes and every vehicle of a step gets
//! the step's advantage. Under vehicle credit (`ppo::credit`) every row also carries its
//! vehicle's reward, value, advantage and target, and the rows get their own advantages.

use super::credit::{vehicle_gae, EpisodeEnd, VehicleCriticBatch};
use super::critic::{CriticBatch, SCENE_DIM};
use crate::control::policy::set::{SetFeatures, OWN_DIM, PAIR_DIM};
use crate::learn::gae::{gae, StepEnd};

/// Samples, one group per scene step.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// Own features of every vehicle row, row-major.
    pub own: Vec<f32>,
    /// Pair features, row-major, grouped by owner.
    pub pairs: Vec<f32>,
    /// Owner row of each pair (rows of this whole set).
    pub owner: Vec<u32>,
    /// Command taken per row (m/s^2, before the simulator's clipping).
    pub action_mps2: Vec<f32>,
    /// Its log-probability under the policy that took it.
    pub log_prob: Vec<f32>,
    /// Scene features per step, `steps x SCENE_DIM`.
    pub scene: Vec<f32>,
    /// First row of each step, plus the end (`steps + 1` entries once a step is in).
    pub row_start: Vec<u32>,
    /// First pair of each step, plus the end.
    pub pair_start: Vec<u32>,
    /// Team reward of each step (s).
    pub reward: Vec<f32>,
    /// Critic's value of each step's state (s).
    pub value: Vec<f32>,
    /// How each step ended.
    pub end: Vec<StepEnd>,
    /// Team advantage of each step.
    pub advantage: Vec<f32>,
    /// Value target of each step (s).
    pub target: Vec<f32>,
    /// Vehicle credit, per row: the vehicle's key (real rollouts; empty otherwise).
    pub row_key: Vec<usize>,
    /// Vehicle credit, per row: the vehicle's reward (s).
    pub row_reward: Vec<f32>,
    /// Vehicle credit, per row: the per-vehicle critic's value (s).
    pub row_value: Vec<f32>,
    /// Vehicle credit, per row: the vehicle's advantage (empty under team credit).
    pub row_advantage: Vec<f32>,
    /// Vehicle credit, per row: the vehicle's value target (s).
    pub row_target: Vec<f32>,
    /// Per row: the command the supervisor (real or shadow) put in place of the row's
    /// command (m/s^2), NaN where it kept it or none watched; may be shorter than the rows
    /// (missing entries are NaN).
    pub row_shield_mps2: Vec<f32>,
}

/// A policy minibatch: the rows of some steps with their pairs and the steps' advantages.
#[derive(Debug, Clone, Default)]
pub struct PolicyBatch {
    /// Own features, row-major.
    pub own: Vec<f32>,
    /// Pair features, row-major.
    pub pairs: Vec<f32>,
    /// Owner row of each pair (rows of this batch).
    pub owner: Vec<u32>,
    /// Command taken per row (m/s^2).
    pub action_mps2: Vec<f32>,
    /// Old log-probability per row.
    pub log_prob: Vec<f32>,
    /// Advantage per row (its step's, or its own under vehicle credit).
    pub advantage: Vec<f32>,
    /// The supervisor's replacement per row (m/s^2), NaN for none; empty when no step of
    /// the samples recorded any (shield imitation off).
    pub shield_mps2: Vec<f32>,
}

impl Samples {
    /// Scene steps held.
    pub fn steps(&self) -> usize {
        self.reward.len()
    }

    /// Vehicle rows held.
    pub fn rows(&self) -> usize {
        self.log_prob.len()
    }

    /// Appends one step: `features` holds the scene's rows (one scene), `actions_mps2` and
    /// `log_probs` one entry per vehicle.
    #[allow(clippy::too_many_arguments)]
    pub fn push_step(
        &mut self,
        features: &SetFeatures,
        scene: &[f32; SCENE_DIM],
        actions_mps2: &[f32],
        log_probs: &[f32],
        value: f32,
        reward: f32,
        end: StepEnd,
    ) {
        if self.row_start.is_empty() {
            self.row_start.push(0);
            self.pair_start.push(0);
        }
        let base = self.rows() as u32;
        self.own.extend_from_slice(&features.own);
        self.pairs.extend_from_slice(&features.pairs);
        self.owner.extend(features.owner.iter().map(|&o| base + o));
        self.action_mps2.extend_from_slice(actions_mps2);
        self.log_prob.extend_from_slice(log_probs);
        self.scene.extend_from_slice(scene);
        self.row_start.push(self.rows() as u32);
        self.pair_start.push(self.owner.len() as u32);
        self.reward.push(reward);
        self.value.push(value);
        self.end.push(end);
        debug_assert_eq!(actions_mps2.len(), features.vehicles());
    }

    /// The supervisor's replacements of the last step's rows (one entry per row, NaN where
    /// it kept the command); call after [`Samples::push_step`].
    pub fn push_shield_targets(&mut self, targets_mps2: &[f32]) {
        let rows = self.rows();
        self.row_shield_mps2
            .resize(rows.saturating_sub(targets_mps2.len()), f32::NAN);
        self.row_shield_mps2.extend_from_slice(targets_mps2);
        debug_assert_eq!(self.row_shield_mps2.len(), rows);
    }

    /// Whether the rows carry their own advantages (vehicle credit).
    pub fn has_row_advantages(&self) -> bool {
        self.rows() > 0 && self.row_advantage.len() == self.rows()
    }

    /// Vehicle credit: the keys, rewards and per-vehicle values of the last step's rows.
    pub fn push_vehicle_rows(&mut self, keys: &[usize], rewards: &[f32], values: &[f32]) {
        self.row_key.extend_from_slice(keys);
        self.row_reward.extend_from_slice(rewards);
        self.row_value.extend_from_slice(values);
        debug_assert_eq!(self.row_key.len(), self.rows());
        debug_assert_eq!(self.row_value.len(), self.rows());
    }

    /// Vehicle credit: per-row advantages and targets of one whole episode's samples (this
    /// set from its first step), by GAE along each vehicle's life ([`vehicle_gae`]).
    pub fn finish_vehicles(&mut self, end: EpisodeEnd, gamma: f32, lambda: f32) {
        let n = self.rows();
        self.row_advantage.resize(n, 0.0);
        self.row_target.resize(n, 0.0);
        vehicle_gae(
            &self.row_key,
            &self.row_start,
            &self.row_reward,
            &self.row_value,
            end,
            gamma,
            lambda,
            &mut self.row_advantage,
            &mut self.row_target,
        );
    }

    /// Advantages and value targets of the steps from `first` on (one episode, ended by a
    /// terminal or truncated step), by GAE.
    pub fn finish_episode(&mut self, first: usize, gamma: f32, lambda: f32) {
        let n = self.steps();
        self.advantage.resize(n, 0.0);
        self.target.resize(n, 0.0);
        gae(
            &self.reward[first..],
            &self.value[first..],
            &self.end[first..],
            0.0,
            gamma,
            lambda,
            &mut self.advantage[first..],
            &mut self.target[first..],
        );
    }

    /// Appends `other` (its advantages and targets must be set).
    pub fn append(&mut self, other: &Samples) {
        let (row_base, pair_base) = (self.rows() as u32, self.owner.len() as u32);
        if !other.row_shield_mps2.is_empty() {
            self.row_shield_mps2.resize(self.rows(), f32::NAN);
            self.row_shield_mps2
                .extend_from_slice(&other.row_shield_mps2);
        }
        if self.row_start.is_empty() {
            self.row_start.push(0);
            self.pair_start.push(0);
        }
        self.own.extend_from_slice(&other.own);
        self.pairs.extend_from_slice(&other.pairs);
        self.owner.extend(other.owner.iter().map(|&o| row_base + o));
        self.action_mps2.extend_from_slice(&other.action_mps2);
        self.log_prob.extend_from_slice(&other.log_prob);
        self.scene.extend_from_slice(&other.scene);
        self.row_start
            .extend(other.row_start.iter().skip(1).map(|&r| row_base + r));
        self.pair_start
            .extend(other.pair_start.iter().skip(1).map(|&p| pair_base + p));
        self.reward.extend_from_slice(&other.reward);
        self.value.extend_from_slice(&other.value);
        self.end.extend_from_slice(&other.end);
        self.advantage.extend_from_slice(&other.advantage);
        self.target.extend_from_slice(&other.target);
        self.row_key.extend_from_slice(&other.row_key);
        self.row_reward.extend_from_slice(&other.row_reward);
        self.row_value.extend_from_slice(&other.row_value);
        self.row_advantage.extend_from_slice(&other.row_advantage);
        self.row_target.extend_from_slice(&other.row_target);
    }

    /// Standardises the advantages (mean 0, std 1; no-op below 2): over the steps, or over
    /// the rows when they carry their own (vehicle credit).
    pub fn normalize_advantages(&mut self) {
        if self.has_row_advantages() {
            standardise(&mut self.row_advantage);
        } else {
            standardise(&mut self.advantage);
        }
    }

    /// The policy and critic minibatches of `steps` (step indices): the centralised
    /// critic's, or under vehicle credit the per-vehicle critic's (`vehicle`).
    pub fn gather(
        &self,
        steps: &[usize],
        policy: &mut PolicyBatch,
        critic: &mut CriticBatch,
        vehicle: &mut VehicleCriticBatch,
    ) {
        let per_row = self.has_row_advantages();
        vehicle.clear();
        policy.own.clear();
        policy.pairs.clear();
        policy.owner.clear();
        policy.action_mps2.clear();
        policy.log_prob.clear();
        policy.advantage.clear();
        policy.shield_mps2.clear();
        critic.clear();
        for (k, &t) in steps.iter().enumerate() {
            let (r0, r1) = (self.row_start[t] as usize, self.row_start[t + 1] as usize);
            let own = &self.own[r0 * OWN_DIM..r1 * OWN_DIM];
            let scene = &self.scene[t * SCENE_DIM..(t + 1) * SCENE_DIM];
            let local = policy.log_prob.len() as u32;
            policy.own.extend_from_slice(own);
            self.append_pairs(t, local, &mut policy.pairs, &mut policy.owner);
            policy
                .action_mps2
                .extend_from_slice(&self.action_mps2[r0..r1]);
            policy.log_prob.extend_from_slice(&self.log_prob[r0..r1]);
            if !self.row_shield_mps2.is_empty() {
                policy.shield_mps2.extend(
                    (r0..r1).map(|r| self.row_shield_mps2.get(r).copied().unwrap_or(f32::NAN)),
                );
            }
            if per_row {
                policy
                    .advantage
                    .extend_from_slice(&self.row_advantage[r0..r1]);
                let base = vehicle.target.len() as u32;
                super::credit::critic_rows(own, scene, &mut vehicle.own);
                self.append_pairs(t, base, &mut vehicle.pairs, &mut vehicle.owner);
                vehicle.target.extend_from_slice(&self.row_target[r0..r1]);
                continue;
            }
            policy
                .advantage
                .extend(std::iter::repeat_n(self.advantage[t], r1 - r0));
            critic.scene.extend_from_slice(scene);
            critic.vehicles.extend_from_slice(own);
            critic.owner.extend(std::iter::repeat_n(k as u32, r1 - r0));
            critic.target.push(self.target[t]);
        }
    }

    /// Appends step `t`'s pairs to `pairs` and their owners to `owner`, renumbered so the
    /// step's first row is row `first_row` of the batch being built.
    fn append_pairs(&self, t: usize, first_row: u32, pairs: &mut Vec<f32>, owner: &mut Vec<u32>) {
        let r0 = self.row_start[t];
        let (p0, p1) = (self.pair_start[t] as usize, self.pair_start[t + 1] as usize);
        pairs.extend_from_slice(&self.pairs[p0 * PAIR_DIM..p1 * PAIR_DIM]);
        owner.extend(self.owner[p0..p1].iter().map(|&o| o - r0 + first_row));
    }
}

/// Standardises `xs` in place (mean 0, std 1; no-op below 2 entries).
fn standardise(xs: &mut [f32]) {
    let n = xs.len();
    if n < 2 {
        return;
    }
    let mean = xs.iter().map(|&a| f64::from(a)).sum::<f64>() / n as f64;
    let var = xs
        .iter()
        .map(|&a| (f64::from(a) - mean).powi(2))
        .sum::<f64>()
        / n as f64;
    let inv = 1.0 / (var.sqrt() + 1e-8);
    for a in xs {
        *a = ((f64::from(*a) - mean) * inv) as f32;
    }
}

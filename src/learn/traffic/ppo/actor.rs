//! The stochastic set policy and the critic deciding one scene, shared by real and virtual
//! rollouts: features, value(s), mean commands, sampled commands and their log-probabilities.

use super::credit::{VehicleCritic, VehicleCriticScratch};
use super::critic::{scene_features, Critic, CriticScratch, SCENE_DIM};
use crate::control::policy::set::{SetFeatures, SetPolicy};
use crate::control::supervisor::SupervisorConfig;
use crate::control::SceneVehicle;
use crate::nn::{gaussian, SetScratch};
use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;

/// The networks a rollout runs.
#[derive(Debug, Clone, Copy)]
pub struct Actor<'a> {
    /// The policy (its shared log-std is the exploration noise).
    pub policy: &'a SetPolicy,
    /// The centralised critic (team credit).
    pub critic: &'a Critic,
    /// The per-vehicle critic (vehicle credit: it replaces the centralised one).
    pub vehicle_critic: Option<&'a VehicleCritic>,
}

/// One decided scene (buffers reused between scenes).
#[derive(Debug, Clone, Default)]
pub struct Decision {
    /// The set observation (priority times carried between calls).
    pub features: SetFeatures,
    /// Scene features.
    pub scene: [f32; SCENE_DIM],
    /// Centralised critic's value (s; 0 under vehicle credit).
    pub value: f32,
    /// Per-vehicle critic's values (s, scene order; empty under team credit).
    pub vehicle_values: Vec<f32>,
    /// Sampled commands (m/s^2).
    pub action_mps2: Vec<f32>,
    /// Their log-probabilities.
    pub log_prob: Vec<f32>,
    /// The commands as the simulator takes them.
    pub command_mps2: Vec<f64>,
    means: Vec<f32>,
    scratch: SetScratch,
    raw: Option<DMatrix<f32>>,
    critic: CriticScratch,
    vehicle_critic: VehicleCriticScratch,
}

impl Decision {
    /// Decides `scene` at `cycle` with `queues` waiting at `flow_vph`: features, value and
    /// one sampled command per vehicle (noise from `rng`).
    pub fn decide<R: Rng + ?Sized>(
        &mut self,
        actor: &Actor<'_>,
        scene: &[SceneVehicle],
        cycle: u64,
        queues: [usize; 4],
        flow_vph: f64,
        rng: &mut R,
    ) {
        if actor.policy.list_input && !self.features.keeps_list() {
            // A rollout that did not set the list's supervisor: the default world's.
            let _ = self.features.keep_list(SupervisorConfig::default());
        }
        self.features.build(scene, cycle);
        self.scene = scene_features(queues, scene.len(), flow_vph);
        match actor.vehicle_critic {
            Some(vc) => {
                self.value = 0.0;
                vc.values(
                    &self.features,
                    &self.scene,
                    &mut self.vehicle_critic,
                    &mut self.vehicle_values,
                );
            }
            None => {
                self.vehicle_values.clear();
                self.value = actor
                    .critic
                    .value(&self.scene, &self.features, &mut self.critic);
            }
        }
        self.action_mps2.clear();
        self.log_prob.clear();
        self.command_mps2.clear();
        if scene.is_empty() {
            self.features.follow(scene, &self.command_mps2);
            return;
        }
        let raw = self.raw.get_or_insert_with(|| DMatrix::zeros(0, 0));
        actor
            .policy
            .mean_commands(&self.features, &mut self.scratch, raw, &mut self.means);
        let log_std = actor.policy.log_std;
        let std = log_std.exp();
        for &m in &self.means {
            let z: f32 = rng.sample(StandardNormal);
            let a = m + std * z;
            self.action_mps2.push(a);
            self.log_prob.push(gaussian::log_prob(&[m, log_std], &[a]));
            self.command_mps2.push(f64::from(a));
        }
        self.features.follow(scene, &self.command_mps2);
    }
}

//! Real samples: one episode (a stretch of open traffic at one flow from an empty road, or
//! one of the paper's waves) on the noisy simulators with the stochastic set policy, bare or
//! behind the safety supervisor (`--ppo-supervised`: the simulator gets the supervised
//! commands, the samples keep the proposed ones, each replaced command may cost reward).
//! With shield imitation each row also records the supervisor's replacement of its command
//! (a shadow supervisor's on a bare rollout).
//! Every step is a sample (the scene's rows, the commands, the team delay reward, the
//! critic's value); every `start_stride`-th non-empty state is kept as a start of MA-PPO's
//! virtual rollouts. Under vehicle credit each row also gets its vehicle's reward and value,
//! and GAE runs along each vehicle's life (`ppo::credit`).
//!
//! Ends: a wave's success or collision is terminal; a wave's timeout, the end of an
//! open-traffic stretch and a deadlock are truncations, bootstrapped with the value of the
//! last state decided (one step early: a 0.1 s approximation at the end of a long episode).

use super::actor::{Actor, Decision};
use super::credit::{vehicle_rewards, EpisodeEnd};
use super::reward::delay_reward;
use super::samples::Samples;
use super::virtual_rollout::VirtualStart;
use crate::control::supervisor::{Supervisor, SupervisorConfig};
use crate::control::{simulator_scene, SceneVehicle};
use crate::eval::traffic::scene_of;
use crate::learn::gae::StepEnd;
use crate::learn::traffic::collect::Source;
use crate::learn::traffic::TrafficTrainError;
use crate::scenario::params::DT_S;
use crate::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crate::scenario::{EpisodeSpec, Outcome, Simulator, WorldParams};
use rand::Rng;

/// One episode to run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RealEpisode {
    /// Workload.
    pub source: Source,
    /// Seed (a training seed: arrivals and noise, or the wave).
    pub seed: u64,
    /// Open traffic: unrecorded driving before the recorded stretch (s), so that it starts
    /// in the traffic the flow builds rather than on an empty road (0 for a wave).
    pub warmup_s: f64,
}

/// What an episode gave.
#[derive(Debug, Clone, Default)]
pub struct RealOut {
    /// Its samples (advantages and targets set).
    pub samples: Samples,
    /// States kept for virtual rollouts.
    pub starts: Vec<VirtualStart>,
    /// Vehicle-steps simulated (real samples).
    pub vehicle_steps: u64,
    /// Vehicles removed in collisions.
    pub collided: u64,
    /// Vehicles that passed.
    pub passed: u64,
    /// Sum of the rewards (s).
    pub reward_sum: f64,
}

/// Settings of real rollouts.
#[derive(Debug, Clone, Copy)]
pub struct RealSettings {
    /// The world (noise).
    pub world: WorldParams,
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub lambda: f32,
    /// Keep every N-th state as a virtual start (0: none).
    pub start_stride: u64,
    /// Run behind this supervisor (the simulator gets the supervised commands).
    pub supervisor: Option<SupervisorConfig>,
    /// Reward cost of each replaced command (s), behind the supervisor.
    pub intervention_cost_s: f64,
    /// Penalty per vehicle removed in a collision (s).
    pub collision_penalty_s: f64,
    /// Record the supervisor's replacements per row (shield imitation): the real
    /// supervisor's when there is one, else a shadow supervisor's that watches the bare
    /// rollout (its priority list follows the rollout) without acting.
    pub shield_targets: bool,
}

struct Recorder {
    decision: Decision,
    out: RealOut,
    stride: u64,
    wave: bool,
    flow_vph: f64,
    vehicle_credit: bool,
    rewards: Vec<f32>,
    keys: Vec<usize>,
    supervisor: Option<Supervisor>,
    intervention_cost_s: f64,
    collision_penalty_s: f64,
    /// Commands replaced by the supervisor in the step being decided.
    replaced: u32,
    /// The shadow supervisor (shield targets on a bare rollout).
    shadow: Option<Supervisor>,
    /// Shield targets of the step being decided (empty: none recorded).
    shield: Vec<f32>,
    /// Whether shield targets are recorded.
    shield_targets: bool,
    /// The commands before the supervisor, for the shield targets.
    proposed: Vec<f64>,
    /// The shadow supervisor's commands (reused buffer).
    corrected: Vec<f64>,
}

impl Recorder {
    fn decide<R: Rng + ?Sized>(
        &mut self,
        actor: &Actor<'_>,
        scene: &[SceneVehicle],
        step: u64,
        queues: [usize; 4],
        rng: &mut R,
    ) {
        let d = &mut self.decision;
        d.decide(actor, scene, step, queues, self.flow_vph, rng);
        if self.shield_targets {
            self.proposed.clone_from(&d.command_mps2);
        }
        self.replaced = match self.supervisor.as_mut() {
            Some(sup) => sup.supervise(scene, &mut d.command_mps2).replaced,
            None => 0,
        };
        if self.shield_targets {
            // The real supervisor's commands, or the shadow's on a copy of the proposals.
            let corrected = match self.shadow.as_mut() {
                Some(shadow) => {
                    self.corrected.clone_from(&self.proposed);
                    shadow.supervise(scene, &mut self.corrected);
                    &self.corrected
                }
                None => &d.command_mps2,
            };
            self.shield.clear();
            self.shield
                .extend(self.proposed.iter().zip(corrected).map(|(&p, &c)| {
                    if (p - c).abs() > 1e-9 {
                        c as f32
                    } else {
                        f32::NAN
                    }
                }));
        }
        if self.stride > 0 && !scene.is_empty() && step.is_multiple_of(self.stride) {
            self.out.starts.push(VirtualStart {
                scene: scene.to_vec(),
                queues,
                flow_vph: self.flow_vph,
                cycle: step,
                features: d.features.clone(),
                wave: self.wave,
            });
        }
    }

    /// Records the step just taken on `scene` (`queues` at its start, the keys removed in a
    /// collision in it).
    fn record(
        &mut self,
        scene: &[SceneVehicle],
        queues: [usize; 4],
        collided_keys: &[usize],
        end: StepEnd,
    ) {
        let (on_road, queued) = (scene.len(), queues.iter().sum());
        let collided = collided_keys.len();
        let reward = delay_reward(on_road, queued, collided, self.collision_penalty_s)
            - self.intervention_cost_s * f64::from(self.replaced);
        let d = &self.decision;
        self.out.samples.push_step(
            &d.features,
            &d.scene,
            &d.action_mps2,
            &d.log_prob,
            d.value,
            reward as f32,
            end,
        );
        if self.shield_targets {
            self.out.samples.push_shield_targets(&self.shield);
        }
        if self.vehicle_credit {
            let hit = |k: usize| collided_keys.contains(&scene[k].key);
            vehicle_rewards(
                scene,
                queues,
                hit,
                self.collision_penalty_s,
                &mut self.rewards,
            );
            self.keys.clear();
            self.keys.extend(scene.iter().map(|v| v.key));
            let values = &self.decision.vehicle_values;
            self.out
                .samples
                .push_vehicle_rows(&self.keys, &self.rewards, values);
        }
        self.out.reward_sum += reward;
        self.out.vehicle_steps += on_road as u64;
        self.out.collided += collided as u64;
    }
}

/// Runs `ep` with `actor`, noise from `rng`.
pub fn run_real<R: Rng + ?Sized>(
    ep: &RealEpisode,
    actor: &Actor<'_>,
    s: &RealSettings,
    rng: &mut R,
) -> Result<RealOut, TrafficTrainError> {
    let flow_vph = match ep.source {
        Source::Traffic { flow_vph, .. } => flow_vph,
        Source::Wave => 0.0,
    };
    let mut r = Recorder {
        decision: Decision::default(),
        out: RealOut::default(),
        stride: s.start_stride,
        wave: ep.source == Source::Wave,
        flow_vph,
        vehicle_credit: actor.vehicle_critic.is_some(),
        rewards: Vec::new(),
        keys: Vec::new(),
        supervisor: s.supervisor.map(Supervisor::new).transpose()?,
        intervention_cost_s: s.intervention_cost_s,
        collision_penalty_s: s.collision_penalty_s,
        replaced: 0,
        shadow: match (s.shield_targets, s.supervisor) {
            (true, None) => Some(Supervisor::new(SupervisorConfig::for_world(&s.world))?),
            _ => None,
        },
        shield: Vec::new(),
        shield_targets: s.shield_targets,
        proposed: Vec::new(),
        corrected: Vec::new(),
    };
    if actor.policy.list_input {
        // The list of a supervisor of this world, real or not.
        r.decision
            .features
            .keep_list(SupervisorConfig::for_world(&s.world))?;
    }
    let mut episode_end = EpisodeEnd::Truncated;
    let mut scene = Vec::new();
    match ep.source {
        Source::Traffic {
            flow_vph,
            duration_s,
        } => {
            let mut config = TrafficConfig::new(Demand::new(flow_vph)?, ep.seed);
            config.world = s.world;
            config.warmup_s = 0.0;
            config.window_s = duration_s + 10.0;
            config.drain_s = 0.0;
            let warmup_s = ep.warmup_s.max(0.0);
            let warmup_steps = (warmup_s / DT_S).round() as u64;
            config.window_s += warmup_s;
            let steps = (duration_s / DT_S).round().max(1.0) as u64;
            let mut sim = TrafficSim::new(config);
            // The warm-up: the same driving, no sample and no virtual start kept.
            let stride = std::mem::replace(&mut r.stride, 0);
            for step in 0..warmup_steps {
                scene_of(sim.vehicles(), &mut scene);
                r.decide(actor, &scene, step, sim.queue_lengths(), rng);
                sim.step(&r.decision.command_mps2);
                if sim.finished() {
                    break;
                }
            }
            r.stride = stride;
            for step in warmup_steps..warmup_steps + steps {
                scene_of(sim.vehicles(), &mut scene);
                let queues = sim.queue_lengths();
                r.decide(actor, &scene, step, queues, rng);
                let events = sim.step(&r.decision.command_mps2);
                let end = if sim.finished() || step + 1 == warmup_steps + steps {
                    StepEnd::Truncated(r.decision.value)
                } else {
                    StepEnd::Continue
                };
                r.out.passed += events.passed.len() as u64;
                r.record(&scene, queues, &events.collided, end);
                if sim.finished() {
                    break;
                }
            }
        }
        Source::Wave => {
            let mut sim = Simulator::new(s.world);
            sim.reset(&EpisodeSpec::generate(ep.seed));
            let mut full = Vec::new();
            let mut step = 0;
            while sim.outcome().is_none() {
                simulator_scene(sim.vehicles(), &mut scene);
                r.decide(actor, &scene, step, [0; 4], rng);
                // The simulator takes one command per slot; the scene's keys are slots.
                full.clear();
                full.resize(sim.vehicles().len(), 0.0);
                for (v, &a) in scene.iter().zip(&r.decision.command_mps2) {
                    full[v.key] = a;
                }
                let report = sim.step(&full);
                let end = match report.outcome {
                    None => StepEnd::Continue,
                    Some(Outcome::Timeout) => StepEnd::Truncated(r.decision.value),
                    Some(_) => {
                        episode_end = EpisodeEnd::Terminal;
                        StepEnd::Terminal
                    }
                };
                r.out.passed += u64::from(report.passed_mask.count_ones());
                let mut collided: Vec<usize> =
                    sim.collisions().iter().flat_map(|&(a, b)| [a, b]).collect();
                collided.sort_unstable();
                collided.dedup();
                r.record(&scene, [0; 4], &collided, end);
                step += 1;
            }
        }
    }
    r.out.samples.finish_episode(0, s.gamma, s.lambda);
    if r.vehicle_credit {
        r.out
            .samples
            .finish_vehicles(episode_end, s.gamma, s.lambda);
    }
    Ok(r.out)
}

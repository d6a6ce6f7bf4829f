//! The PPO / MA-PPO loop of the set policy: from an initial policy (the behaviour-cloned
//! one), each iteration collects real episodes with the stochastic policy, runs the PPO
//! update (only the critic during the warm-up), and for MA-PPO extends real states on the
//! prior model and runs a second update on those virtual samples (paper Algorithm 1). A
//! validation run (validation seeds, the BC trainer's score) follows every
//! `--ppo-eval-every` iterations, and iteration 0 validates the initial policy; the best
//! validated policy is shipped. One JSON line per iteration, a checkpoint per iteration
//! (`--resume`), and at the end the policy file with test-set figures.

use super::actor::Actor;
use super::config::PpoConfig;
use super::credit::{Credit, VehicleCritic};
use super::critic::Critic;
use super::real_rollout::{run_real, RealEpisode, RealSettings};
use super::replay::FailedWaves;
use super::samples::Samples;
use super::update::{
    update, Optimisers, UpdateSettings, UpdateStats, UpdateWorkspace, VehicleCriticMut,
};
use super::virtual_rollout::{extend, VirtualSettings, VirtualStart, VirtualWorkspace};
use crate::control::policy::set::{SetEvaluation, SetPolicy, SetPolicyFile, LOG_STD_RANGE};
use crate::control::policy::Provenance;
use crate::control::supervisor::SupervisorConfig;
use crate::learn::seeds::stream_rng;
use crate::learn::traffic::bc::SetAdam;
use crate::learn::traffic::collect::Source;
use crate::learn::traffic::flow_bands::{
    band_figures, BandFigures, FlowBand, BAND_WINDOW_S, LOW_FLOWS, NEAR_CAPACITY,
};
use crate::learn::traffic::run::{self, RunClock};
use crate::learn::traffic::trainer::{test_figures, validate, Validation, TRAIN_SEED_LIMIT};
use crate::learn::traffic::{TrafficTrainConfig, TrafficTrainError};
use crate::learn::Algo;
use crate::scenario::WorldParams;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Purpose tags of the random streams (episode draws, rollout noise, shuffles, virtual).
const PLAN_STREAM: u64 = 0x770;
const NOISE_STREAM: u64 = 0x771;
const SHUFFLE_STREAM: u64 = 0x772;
const VIRTUAL_STREAM: u64 = 0x773;
const SUPERVISED_STREAM: u64 = 0x774;
/// Tag of a PPO checkpoint (`stage` field).
pub const PPO_STAGE: &str = "ppo";

/// The policy the stage starts from.
#[derive(Debug, Clone)]
pub struct InitialPolicy {
    /// Where it came from (a file path).
    pub origin: String,
    /// The policy.
    pub policy: SetPolicy,
    /// Its file's provenance, when it has one.
    pub provenance: Option<Provenance>,
    /// Its file's recorded settings.
    pub hyperparameters: serde_json::Value,
}

/// How to run.
#[derive(Debug, Clone)]
pub struct PpoOptions {
    /// Run seed.
    pub seed: u64,
    /// PPO or MA-PPO.
    pub algo: Algo,
    /// Workload settings (shared with behaviour cloning).
    pub traffic: TrafficTrainConfig,
    /// Stage settings.
    pub ppo: PpoConfig,
    /// The world (noise).
    pub world: WorldParams,
    /// Threads for collection and evaluation.
    pub threads: usize,
    /// Policy file to write (log `NAME.log.jsonl`, checkpoint `NAME.ckpt.json` beside it).
    pub out: PathBuf,
    /// Command line.
    pub command: Vec<String>,
    /// Code revision.
    pub git_rev: String,
    /// Uncommitted changes.
    pub git_dirty: bool,
}

impl PpoOptions {
    /// The log's path.
    pub fn log_path(&self) -> PathBuf {
        run::log_path(&self.out)
    }

    /// The checkpoint's path.
    pub fn checkpoint_path(&self) -> PathBuf {
        run::checkpoint_path(&self.out)
    }
}

/// One line of the log.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration (0: the initial policy, validated only).
    pub iteration: u32,
    /// Scene steps collected this iteration.
    pub real_steps: u64,
    /// Real vehicle-steps so far (real samples).
    pub real_samples: u64,
    /// Virtual vehicle-steps so far.
    pub virtual_samples: u64,
    /// Virtual samples (start states) this iteration.
    pub virtual_starts: u64,
    /// Vehicles that passed in this iteration's episodes.
    pub passed: u64,
    /// Vehicles removed in collisions in this iteration's episodes.
    pub collided: u64,
    /// Waves of this iteration that were replays of failed ones (`--ppo-replay-failed-waves`).
    #[serde(default)]
    pub replayed_waves: u64,
    /// Waves on the failed list after this iteration.
    #[serde(default)]
    pub failed_waves: u64,
    /// Mean reward per scene step (s).
    pub reward_per_step: f64,
    /// Shared log-std after the update.
    pub log_std: f32,
    /// Whether the policy was updated (false in the critic warm-up).
    pub policy_updated: bool,
    /// The update on real samples.
    pub update: UpdateStats,
    /// The update on virtual samples (MA-PPO).
    pub virtual_update: Option<UpdateStats>,
    /// Validation figures (when validated).
    pub validation: Option<Validation>,
    /// Seconds: collection, real update, virtual rollouts and update, validation.
    pub seconds: [f64; 4],
    /// Wall time so far (s).
    pub wall_s: f64,
}

/// What a checkpoint holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Checkpoint {
    stage: String,
    algo: Algo,
    seed: u64,
    traffic: TrafficTrainConfig,
    ppo: PpoConfig,
    iterations_done: u32,
    validated_initial: bool,
    policy: SetPolicy,
    critic: Critic,
    opt: Optimisers,
    /// The per-vehicle critic and its Adam state (vehicle credit).
    #[serde(default)]
    vehicle_critic: Option<(VehicleCritic, SetAdam)>,
    best: run::Best,
    /// The waves that collided at their last run (`--ppo-replay-failed-waves`).
    #[serde(default)]
    failed_waves: FailedWaves,
    /// The initial policy's low-flow figures (`--ppo-val-low-flow-weight-s`).
    #[serde(default)]
    low_flow_reference: Option<BandFigures>,
    /// The initial policy's near-capacity figures (`--ppo-val-high-flow-weight-s`).
    #[serde(default)]
    high_flow_reference: Option<BandFigures>,
    wall_s: f64,
    real_samples: u64,
    virtual_samples: u64,
    command: Vec<String>,
    earlier_commands: Vec<Vec<String>>,
    init_origin: String,
    init_provenance: Option<Provenance>,
    init_hyperparameters: serde_json::Value,
}

/// The near-capacity episodes' flows (`--ppo-high-flow-share`), in steps of 300 veh/h:
/// 5100-6000.
const HIGH_FLOW_STEPS: std::ops::RangeInclusive<u32> = 17..=20;

/// Whether the checkpoint file at `path` is a PPO stage's.
pub fn is_ppo_checkpoint(path: &Path) -> Result<bool, TrafficTrainError> {
    #[derive(Deserialize)]
    struct Head {
        stage: Option<String>,
    }
    let head: Head = run::read_checkpoint(path)?;
    Ok(head.stage.as_deref() == Some(PPO_STAGE))
}

/// The PPO stage's trainer.
pub struct PpoTrainer {
    opts: PpoOptions,
    ck: Checkpoint,
    ws: UpdateWorkspace,
    clock: RunClock,
}

impl PpoTrainer {
    /// A fresh stage from `init`.
    pub fn new(opts: PpoOptions, init: InitialPolicy) -> Result<Self, TrafficTrainError> {
        check(&opts.ppo)?;
        init.policy.validate()?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0xc417);
        let critic = Critic::new(&mut rng)?;
        let vehicle_critic = match opts.ppo.ppo_credit {
            Credit::Team => None,
            Credit::Vehicle => {
                let vc = VehicleCritic::new(&mut rng)?;
                let opt = SetAdam::for_net(&vc.net);
                Some((vc, opt))
            }
        };
        let mut policy = init.policy;
        if opts.ppo.ppo_list_input {
            policy.list_input = true;
        }
        if let Some(ls) = opts.ppo.ppo_log_std {
            policy.log_std = ls.clamp(LOG_STD_RANGE[0], LOG_STD_RANGE[1]);
        }
        let ck = Checkpoint {
            stage: PPO_STAGE.into(),
            algo: opts.algo,
            seed: opts.seed,
            traffic: opts.traffic.clone(),
            ppo: opts.ppo.clone(),
            iterations_done: 0,
            validated_initial: false,
            opt: Optimisers::new(&policy, &critic),
            policy,
            critic,
            vehicle_critic,
            best: None,
            failed_waves: FailedWaves::default(),
            low_flow_reference: None,
            high_flow_reference: None,
            wall_s: 0.0,
            real_samples: 0,
            virtual_samples: 0,
            command: opts.command.clone(),
            earlier_commands: Vec::new(),
            init_origin: init.origin,
            init_provenance: init.provenance,
            init_hyperparameters: init.hyperparameters,
        };
        let _ = std::fs::remove_file(opts.log_path());
        Ok(Self::with(opts, ck))
    }

    /// Continues from a checkpoint; `iterations` (when given) replaces its iteration count.
    pub fn resume(
        mut opts: PpoOptions,
        path: &Path,
        iterations: Option<u32>,
    ) -> Result<Self, TrafficTrainError> {
        let mut ck: Checkpoint = run::read_checkpoint(path)?;
        ck.policy.validate()?;
        ck.critic.validate()?;
        if let Some((vc, _)) = &ck.vehicle_critic {
            vc.validate()?;
        }
        if (ck.ppo.ppo_credit == Credit::Vehicle) != ck.vehicle_critic.is_some() {
            return Err(TrafficTrainError::Config(
                "checkpoint: --ppo-credit and the per-vehicle critic disagree".into(),
            ));
        }
        if let Some(n) = iterations {
            ck.ppo.ppo_iterations = n;
        }
        let earlier = std::mem::replace(&mut ck.command, opts.command.clone());
        ck.earlier_commands.push(earlier);
        opts.seed = ck.seed;
        opts.algo = ck.algo;
        opts.traffic = ck.traffic.clone();
        opts.ppo = ck.ppo.clone();
        Ok(Self::with(opts, ck))
    }

    fn with(opts: PpoOptions, ck: Checkpoint) -> Self {
        let clock = RunClock::new(ck.wall_s);
        Self {
            opts,
            ck,
            ws: UpdateWorkspace::default(),
            clock,
        }
    }

    /// Iterations done.
    pub fn iterations_done(&self) -> u32 {
        self.ck.iterations_done
    }

    /// Iterations of the run.
    pub fn iterations(&self) -> u32 {
        self.ck.ppo.ppo_iterations
    }

    /// The options in use.
    pub fn options(&self) -> &PpoOptions {
        &self.opts
    }

    /// The current policy.
    pub fn policy(&self) -> &SetPolicy {
        &self.ck.policy
    }

    /// The episodes of iteration `it` (from 1): drawn from the run seed and `it`, and with
    /// `--ppo-replay-failed-waves` from the waves that failed so far.
    pub fn plans(&self, it: u32) -> Vec<RealEpisode> {
        let (c, p) = (&self.ck.traffic, &self.ck.ppo);
        let mut rng = stream_rng(self.ck.seed, PLAN_STREAM, u64::from(it), 0);
        let flows = (c.train_flow_max_vph / 300.0).floor().max(1.0) as u32;
        (0..p.ppo_episodes)
            .map(|_| {
                let mut warmup_s = 0.0;
                let source = if rng.random_bool(c.wave_share.clamp(0.0, 1.0)) {
                    Source::Wave
                } else if p.ppo_high_flow_share > 0.0
                    && rng.random_bool(p.ppo_high_flow_share.clamp(0.0, 1.0))
                {
                    warmup_s = p.ppo_high_flow_warmup_s;
                    Source::Traffic {
                        flow_vph: 300.0 * f64::from(rng.random_range(HIGH_FLOW_STEPS)),
                        duration_s: p.ppo_episode_s,
                    }
                } else {
                    Source::Traffic {
                        flow_vph: 300.0 * f64::from(rng.random_range(1..=flows)),
                        duration_s: p.ppo_episode_s,
                    }
                };
                let mut seed = rng.random_range(0..TRAIN_SEED_LIMIT);
                let replay = p.ppo_replay_failed_waves;
                if source == Source::Wave
                    && replay > 0.0
                    && !self.ck.failed_waves.is_empty()
                    && rng.random_bool(replay.clamp(0.0, 1.0))
                {
                    seed = self.ck.failed_waves.draw(&mut rng).unwrap_or(seed);
                }
                RealEpisode {
                    source,
                    seed,
                    warmup_s,
                }
            })
            .collect()
    }

    /// Collection and update(s) of iteration `ck.iterations_done + 1`, no validation, no
    /// log, no checkpoint.
    pub fn train_step(&mut self) -> Result<IterationRecord, TrafficTrainError> {
        let it = self.ck.iterations_done + 1;
        let (seed, p) = (self.ck.seed, self.ck.ppo.clone());
        let t0 = Instant::now();
        let plans = self.plans(it);
        let threads = self.opts.threads.max(1);
        let settings = RealSettings {
            world: self.opts.world,
            gamma: p.ppo_gamma,
            lambda: p.ppo_lambda,
            start_stride: if self.ck.algo == Algo::MaPpo {
                p.ppo_virtual_stride.max(1)
            } else {
                0
            },
            supervisor: p
                .ppo_supervised
                .then(|| SupervisorConfig::for_world(&self.opts.world)),
            intervention_cost_s: p.ppo_intervention_cost_s,
            collision_penalty_s: p.ppo_collision_penalty_s,
            shield_targets: p.ppo_shield_coef > 0.0,
        };
        // `--ppo-supervised-traffic`: open traffic behind the supervisor, waves bare.
        let supervised_traffic = RealSettings {
            supervisor: Some(SupervisorConfig::for_world(&self.opts.world)),
            ..settings
        };
        let settings_of = |k: usize, ep: &RealEpisode| {
            let draw: f64 = stream_rng(seed, SUPERVISED_STREAM, u64::from(it), k as u64).random();
            episode_settings(&p, ep.source, draw, &settings, &supervised_traffic)
        };
        let actor = Actor {
            policy: &self.ck.policy,
            critic: &self.ck.critic,
            vehicle_critic: self.ck.vehicle_critic.as_ref().map(|(vc, _)| vc),
        };
        let replayed_waves = plans
            .iter()
            .filter(|e| e.source == Source::Wave && self.ck.failed_waves.contains(e.seed))
            .count() as u64;
        let indexed: Vec<(usize, RealEpisode)> = plans.iter().copied().enumerate().collect();
        let share = crate::parallel::share_len(indexed.len(), threads);
        let parts = crate::parallel::run_parts(indexed.chunks(share), |_, part| {
            part.iter()
                .map(|(k, ep)| {
                    let mut rng = stream_rng(seed, NOISE_STREAM, u64::from(it), *k as u64);
                    run_real(ep, &actor, settings_of(*k, ep), &mut rng)
                })
                .collect::<Result<Vec<_>, _>>()
        });
        let mut samples = Samples::default();
        let mut starts: Vec<VirtualStart> = Vec::new();
        let (mut vehicle_steps, mut passed, mut collided, mut reward) = (0u64, 0, 0, 0.0);
        let mut episode = plans.iter();
        for part in parts {
            for out in part? {
                if let Some(e) = episode.next().filter(|e| e.source == Source::Wave) {
                    self.ck.failed_waves.record(e.seed, out.collided > 0);
                }
                samples.append(&out.samples);
                starts.extend(out.starts);
                vehicle_steps += out.vehicle_steps;
                passed += out.passed;
                collided += out.collided;
                reward += out.reward_sum;
            }
        }
        self.ck.real_samples += vehicle_steps;
        let real_steps = samples.steps() as u64;
        let collect_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let policy_updated = it > p.ppo_critic_warmup;
        let us = UpdateSettings {
            epochs: p.ppo_epochs,
            minibatch_steps: p.ppo_minibatch_steps,
            clip_eps: p.ppo_clip,
            lr_policy: if policy_updated { p.ppo_lr } else { 0.0 },
            lr_critic: p.ppo_critic_lr,
            max_grad_norm: p.ppo_max_grad_norm,
            lr_log_std: if policy_updated {
                p.ppo_log_std_lr
            } else {
                0.0
            },
            target_kl: p.ppo_target_kl,
            shield_coef: p.ppo_shield_coef,
            list_lr_scale: p.ppo_list_lr_scale,
        };
        samples.normalize_advantages();
        let mut rng = stream_rng(seed, SHUFFLE_STREAM, u64::from(it), 0);
        let real_update = self.update(&samples, &us, &mut rng);
        let update_s = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let mut virtual_update = None;
        let mut virtual_starts = 0;
        if self.ck.algo == Algo::MaPpo && policy_updated && !starts.is_empty() {
            let (vs, steps) = self.virtual_samples(&starts, it, threads);
            self.ck.virtual_samples += steps;
            virtual_starts = vs.steps() as u64;
            let mut vs = vs;
            vs.normalize_advantages();
            virtual_update = Some(self.update(&vs, &us, &mut rng));
        }
        let virtual_s = t2.elapsed().as_secs_f64();
        self.ck.iterations_done = it;
        Ok(IterationRecord {
            iteration: it,
            real_steps,
            real_samples: self.ck.real_samples,
            virtual_samples: self.ck.virtual_samples,
            virtual_starts,
            passed,
            collided,
            replayed_waves,
            failed_waves: self.ck.failed_waves.len() as u64,
            reward_per_step: reward / real_steps.max(1) as f64,
            log_std: self.ck.policy.log_std,
            policy_updated,
            update: real_update,
            virtual_update,
            validation: None,
            seconds: [collect_s, update_s, virtual_s, 0.0],
            wall_s: self.clock.wall_s(),
        })
    }

    /// One update of the networks on `samples`.
    fn update<R: Rng>(
        &mut self,
        samples: &Samples,
        us: &UpdateSettings,
        rng: &mut R,
    ) -> UpdateStats {
        let ck = &mut self.ck;
        let vehicle = ck
            .vehicle_critic
            .as_mut()
            .map(|(critic, opt)| VehicleCriticMut { critic, opt });
        update(
            &mut ck.policy,
            &mut ck.critic,
            &mut ck.opt,
            vehicle,
            samples,
            us,
            rng,
            &mut self.ws,
        )
    }

    /// Virtual samples from `starts` with the current policy, over `threads`; returns them
    /// and the virtual vehicle-steps.
    fn virtual_samples(&self, starts: &[VirtualStart], it: u32, threads: usize) -> (Samples, u64) {
        let p = &self.ck.ppo;
        let actor = Actor {
            policy: &self.ck.policy,
            critic: &self.ck.critic,
            vehicle_critic: self.ck.vehicle_critic.as_ref().map(|(vc, _)| vc),
        };
        let share = crate::parallel::share_len(starts.len(), threads);
        let seed = self.ck.seed;
        let vs = VirtualSettings {
            depth: p.ppo_depth,
            gamma: p.ppo_gamma,
            lambda: p.ppo_lambda,
            collision_penalty_s: p.ppo_collision_penalty_s,
        };
        let parts = crate::parallel::run_parts(starts.chunks(share), |k, part| {
            let mut rng = stream_rng(seed, VIRTUAL_STREAM, u64::from(it), k as u64);
            let mut ws = VirtualWorkspace::default();
            let mut out = Samples::default();
            let mut steps = 0;
            for s in part {
                steps += extend(s, &actor, &vs, &mut rng, &mut ws, &mut out);
            }
            (out, steps)
        });
        let mut all = Samples::default();
        let mut steps = 0;
        for (s, n) in parts {
            all.append(&s);
            steps += n;
        }
        (all, steps)
    }

    fn validate_current(&mut self, record: &mut IterationRecord) -> Result<(), TrafficTrainError> {
        let t = Instant::now();
        let mut v = validate(
            &self.ck.policy,
            &self.opts.world,
            &self.ck.traffic,
            self.opts.threads,
        )?;
        let (low_w, high_w) = (
            self.ck.ppo.ppo_val_low_flow_weight_s,
            self.ck.ppo.ppo_val_high_flow_weight_s,
        );
        if low_w > 0.0 {
            let reference = &mut self.ck.low_flow_reference;
            let (figures, ratio, cost) = band_score(
                &LOW_FLOWS,
                BAND_WINDOW_S,
                low_w,
                &self.ck.policy,
                &self.opts,
                reference,
            )?;
            v.score += cost;
            v.low_flows = Some(figures);
            v.low_flow_ratio = Some(ratio);
        }
        if high_w > 0.0 {
            let reference = &mut self.ck.high_flow_reference;
            let (figures, ratio, cost) = band_score(
                &NEAR_CAPACITY,
                self.ck.ppo.ppo_val_high_flow_window_s,
                high_w,
                &self.ck.policy,
                &self.opts,
                reference,
            )?;
            v.score += cost;
            v.high_flows = Some(figures);
            v.high_flow_ratio = Some(ratio);
        }
        v.score += floors_cost(&self.ck.ppo, v.waves.success_rate, v.low_flow_ratio);
        run::keep_if_best(
            &mut self.ck.best,
            v.score,
            record.iteration,
            &self.ck.policy,
        );
        record.validation = Some(v);
        record.seconds[3] = t.elapsed().as_secs_f64();
        record.wall_s = self.clock.wall_s();
        Ok(())
    }

    /// Iteration 0: validates the initial policy (once per run).
    pub fn validate_initial(&mut self) -> Result<Option<IterationRecord>, TrafficTrainError> {
        if self.ck.validated_initial {
            return Ok(None);
        }
        let mut r = IterationRecord {
            iteration: 0,
            real_steps: 0,
            real_samples: 0,
            virtual_samples: 0,
            virtual_starts: 0,
            passed: 0,
            collided: 0,
            replayed_waves: 0,
            failed_waves: 0,
            reward_per_step: 0.0,
            log_std: self.ck.policy.log_std,
            policy_updated: false,
            update: UpdateStats::default(),
            virtual_update: None,
            validation: None,
            seconds: [0.0; 4],
            wall_s: 0.0,
        };
        self.validate_current(&mut r)?;
        self.ck.validated_initial = true;
        self.ck.wall_s = self.clock.wall_s();
        self.append_log(&r)?;
        self.save_checkpoint()?;
        Ok(Some(r))
    }

    /// One whole iteration: train step, validation when due, log, checkpoint.
    pub fn iteration(&mut self) -> Result<IterationRecord, TrafficTrainError> {
        let mut r = self.train_step()?;
        let every = self.ck.ppo.ppo_eval_every.max(1);
        if r.iteration.is_multiple_of(every) || r.iteration == self.ck.ppo.ppo_iterations {
            self.validate_current(&mut r)?;
        }
        self.ck.wall_s = self.clock.wall_s();
        r.wall_s = self.ck.wall_s;
        self.append_log(&r)?;
        self.save_checkpoint()?;
        Ok(r)
    }

    /// Runs iteration 0 and the remaining iterations, calling `progress` after each.
    pub fn run(
        &mut self,
        mut progress: impl FnMut(&IterationRecord),
    ) -> Result<(), TrafficTrainError> {
        if let Some(r) = self.validate_initial()? {
            progress(&r);
        }
        while self.ck.iterations_done < self.ck.ppo.ppo_iterations {
            let r = self.iteration()?;
            progress(&r);
        }
        Ok(())
    }

    /// The policy to ship: the best validated one (iteration 0 is the initial policy).
    pub fn shipped(&self) -> (u32, &SetPolicy) {
        run::shipped(&self.ck.best, self.ck.iterations_done, &self.ck.policy)
    }

    /// Test-set figures of the shipped policy.
    pub fn test_figures(&self) -> Result<SetEvaluation, TrafficTrainError> {
        let (_, policy) = self.shipped();
        test_figures(
            policy,
            &self.opts.world,
            self.ck.traffic.test_window_s,
            self.opts.threads,
        )
    }

    /// The policy file of the shipped policy with `evaluation` as its figures.
    pub fn policy_file(&self, evaluation: Option<SetEvaluation>) -> SetPolicyFile {
        let (it, policy) = self.shipped();
        let config = serde_json::json!({
            "method": format!("{} on the delay reward ({} credit{}), from {}", self.ck.algo.name(), credit_name(self.ck.ppo.ppo_credit), if self.ck.ppo.ppo_supervised { ", behind the supervisor" } else { "" }, self.ck.init_origin) + &method_notes(&self.ck.ppo),
            "algo": self.ck.algo.name(),
            "credit": credit_name(self.ck.ppo.ppo_credit),
            "seed": self.ck.seed,
            "shipped_iteration": it,
            "best_validation_score": self.ck.best.as_ref().map(|b| b.0),
            "traffic": self.ck.traffic,
            "ppo": self.ck.ppo,
            "init": self.ck.init_origin,
            "init_hyperparameters": self.ck.init_hyperparameters,
            "init_real_samples": self.ck.init_provenance.as_ref().map(|p| p.real_samples),
        });
        let mut earlier = Vec::new();
        if let Some(p) = &self.ck.init_provenance {
            earlier.extend(p.earlier_commands.iter().cloned());
            earlier.push(p.command.clone());
        }
        earlier.extend(self.ck.earlier_commands.iter().cloned());
        let provenance = Provenance {
            command: self.opts.command.clone(),
            earlier_commands: earlier,
            git_rev: self.opts.git_rev.clone(),
            git_dirty: self.opts.git_dirty,
            threads: self.opts.threads,
            wall_s: self.clock.wall_s(),
            iterations_done: self.ck.iterations_done,
            real_samples: self.ck.real_samples,
            virtual_samples: self.ck.virtual_samples,
            written_unix_s: run::unix_now_s(),
        };
        let mut file = SetPolicyFile::new(policy.clone(), self.opts.world, config, provenance);
        file.evaluation = evaluation;
        file
    }

    fn append_log(&self, record: &IterationRecord) -> Result<(), TrafficTrainError> {
        run::append_log_line(&self.opts.log_path(), record)
    }

    fn save_checkpoint(&self) -> Result<(), TrafficTrainError> {
        run::write_checkpoint(&self.opts.checkpoint_path(), &self.ck)
    }
}

fn credit_name(c: Credit) -> &'static str {
    match c {
        Credit::Team => "team",
        Credit::Vehicle => "vehicle",
    }
}

fn check(p: &PpoConfig) -> Result<(), TrafficTrainError> {
    let bad = |what: &str| Err(TrafficTrainError::Config(what.to_string()));
    if p.ppo_episodes == 0 || p.ppo_minibatch_steps == 0 || p.ppo_epochs == 0 {
        return bad("--ppo-episodes, --ppo-minibatch-steps and --ppo-epochs must be at least 1");
    }
    if !(p.ppo_episode_s.is_finite() && p.ppo_episode_s > 0.0) {
        return bad("--ppo-episode-s must be positive");
    }
    let positive = |x: f32| x.is_finite() && x > 0.0;
    if !(positive(p.ppo_lr) && positive(p.ppo_critic_lr) && positive(p.ppo_max_grad_norm)) {
        return bad("--ppo-lr, --ppo-critic-lr and --ppo-max-grad-norm must be positive");
    }
    if !(positive(p.ppo_clip) && p.ppo_clip < 1.0) {
        return bad("--ppo-clip must be in (0, 1)");
    }
    let unit = |x: f32| (0.0..=1.0).contains(&x);
    if !(unit(p.ppo_gamma) && unit(p.ppo_lambda)) {
        return bad("--ppo-gamma and --ppo-lambda must be in [0, 1]");
    }
    let non_negative = |x: f32| x.is_finite() && x >= 0.0;
    if !(non_negative(p.ppo_log_std_lr) && non_negative(p.ppo_target_kl)) {
        return bad("--ppo-log-std-lr and --ppo-target-kl must be >= 0");
    }
    if p.ppo_log_std.is_some_and(|x| !x.is_finite()) {
        return bad("--ppo-log-std must be finite");
    }
    if !(p.ppo_intervention_cost_s.is_finite() && p.ppo_intervention_cost_s >= 0.0) {
        return bad("--ppo-intervention-cost-s must be >= 0");
    }
    if !(p.ppo_collision_penalty_s.is_finite() && p.ppo_collision_penalty_s >= 0.0) {
        return bad("--ppo-collision-penalty-s must be >= 0");
    }
    if !(p.ppo_shield_coef.is_finite() && p.ppo_shield_coef >= 0.0) {
        return bad("--ppo-shield-coef must be >= 0");
    }
    if !(p.ppo_val_low_flow_weight_s.is_finite() && p.ppo_val_low_flow_weight_s >= 0.0) {
        return bad("--ppo-val-low-flow-weight-s must be >= 0");
    }
    if !(p.ppo_val_high_flow_weight_s.is_finite() && p.ppo_val_high_flow_weight_s >= 0.0) {
        return bad("--ppo-val-high-flow-weight-s must be >= 0");
    }
    if !(p.ppo_val_high_flow_window_s.is_finite() && p.ppo_val_high_flow_window_s >= 60.0) {
        return bad("--ppo-val-high-flow-window-s must be at least 60 (s per flow and seed)");
    }
    if !(0.0..=1.0).contains(&p.ppo_val_min_wave_success) {
        return bad("--ppo-val-min-wave-success must be in [0, 1]");
    }
    if p.ppo_val_low_flow_max_ratio
        .is_some_and(|r| !(r.is_finite() && r > 0.0))
    {
        return bad("--ppo-val-low-flow-max-ratio must be > 0");
    }
    if p.ppo_val_low_flow_max_ratio.is_some() && p.ppo_val_low_flow_weight_s <= 0.0 {
        return bad("--ppo-val-low-flow-max-ratio needs --ppo-val-low-flow-weight-s (the low flows are run only then)");
    }
    if !(0.0..=1.0).contains(&p.ppo_high_flow_share) {
        return bad("--ppo-high-flow-share must be in [0, 1]");
    }
    if !(p.ppo_high_flow_warmup_s.is_finite() && p.ppo_high_flow_warmup_s >= 0.0) {
        return bad("--ppo-high-flow-warmup-s must be >= 0");
    }
    if !(0.0..=1.0).contains(&p.ppo_replay_failed_waves) {
        return bad("--ppo-replay-failed-waves must be in [0, 1]");
    }
    if !(p.ppo_list_lr_scale.is_finite() && p.ppo_list_lr_scale > 0.0) {
        return bad("--ppo-list-lr-scale must be a positive number");
    }
    if !(0.0..=1.0).contains(&p.ppo_supervised_traffic_share) {
        return bad("--ppo-supervised-traffic-share must be in [0, 1]");
    }
    if p.ppo_intervention_cost_s > 0.0 && !(p.ppo_supervised || p.supervised_traffic_share() > 0.0)
    {
        return bad(
            "--ppo-intervention-cost-s needs --ppo-supervised or --ppo-supervised-traffic (a bare run has no interventions)",
        );
    }
    Ok(())
}

/// The settings an episode of `source` runs with, given its draw (uniform in [0, 1)):
/// `supervised` (behind the supervisor) for open traffic whose draw is below the supervised
/// share (`--ppo-supervised-traffic[-share]`), else `settings` (behind the supervisor only
/// under `--ppo-supervised`).
pub(crate) fn episode_settings<'a>(
    p: &PpoConfig,
    source: Source,
    draw: f64,
    settings: &'a RealSettings,
    supervised: &'a RealSettings,
) -> &'a RealSettings {
    if source != Source::Wave && draw < p.supervised_traffic_share() {
        supervised
    } else {
        settings
    }
}

/// `band`'s figures for `policy`, their mean ratio to `reference` (the initial policy's,
/// set at the first call) and what they add to the score: `weight_s` times (the ratio minus
/// 1), or 1000 for a run that left a vehicle, deadlocked or collided.
fn band_score(
    band: &FlowBand,
    window_s: f64,
    weight_s: f64,
    policy: &SetPolicy,
    opts: &PpoOptions,
    reference: &mut Option<BandFigures>,
) -> Result<(BandFigures, f64, f64), TrafficTrainError> {
    let figures = band_figures(band, policy, &opts.world, window_s, opts.threads)?;
    let ratio = figures.ratio_to(reference.get_or_insert_with(|| figures.clone()));
    let cost = if ratio.is_finite() && figures.all_served_safely() {
        weight_s * (ratio - 1.0)
    } else {
        1e3
    };
    Ok((figures, ratio, cost))
}

/// What `--ppo-val-min-wave-success` and `--ppo-val-low-flow-max-ratio` add to the score
/// of a validation with bare success `wave_success` on the waves and `low_flow_ratio`: 1000
/// for each floor it is on the wrong side of.
pub(crate) fn floors_cost(p: &PpoConfig, wave_success: f64, low_flow_ratio: Option<f64>) -> f64 {
    let mut cost = 0.0;
    if wave_success < p.ppo_val_min_wave_success {
        cost += 1e3;
    }
    if let (Some(max), Some(ratio)) = (p.ppo_val_low_flow_max_ratio, low_flow_ratio) {
        if ratio.is_nan() || ratio > max {
            cost += 1e3;
        }
    }
    cost
}

/// What the provenance's method adds for the stage's optional parts (shield imitation, the
/// replay of failed waves, the low-flow validation, the floors on the choice of iterate,
/// the near-capacity episodes and validation), each only when it is on.
fn method_notes(p: &PpoConfig) -> String {
    let mut notes = String::new();
    if p.ppo_shield_coef > 0.0 {
        notes += &format!("; shield imitation, weight {}", p.ppo_shield_coef);
    }
    if p.supervised_traffic_share() > 0.0 && !p.ppo_supervised {
        notes += &format!(
            "; {} of the open traffic behind the supervisor, the waves bare",
            p.supervised_traffic_share()
        );
    }
    if p.ppo_list_input {
        notes += "; the supervisor's list as an input";
    }
    if p.ppo_list_lr_scale != 1.0 {
        notes += &format!("; the list's weights at {} x the step", p.ppo_list_lr_scale);
    }
    if p.ppo_replay_failed_waves > 0.0 {
        notes += &format!(
            "; failed waves replayed in {} of the waves",
            p.ppo_replay_failed_waves
        );
    }
    if p.ppo_val_low_flow_weight_s > 0.0 {
        notes += &format!(
            "; low-flow validation, weight {} s",
            p.ppo_val_low_flow_weight_s
        );
    }
    if p.ppo_val_min_wave_success > 0.0 {
        notes += &format!(
            "; iterates below {} bare success on the validation waves not kept",
            p.ppo_val_min_wave_success
        );
    }
    if let Some(max) = p.ppo_val_low_flow_max_ratio {
        notes += &format!("; iterates above {max} of the initial low-flow delay not kept");
    }
    if p.ppo_high_flow_share > 0.0 {
        notes += &format!(
            "; {} of the open-traffic episodes near capacity after {} s of warm-up",
            p.ppo_high_flow_share, p.ppo_high_flow_warmup_s
        );
    }
    if p.ppo_val_high_flow_weight_s > 0.0 {
        notes += &format!(
            "; near-capacity validation, weight {} s, {} s per flow and seed",
            p.ppo_val_high_flow_weight_s, p.ppo_val_high_flow_window_s
        );
    }
    notes
}

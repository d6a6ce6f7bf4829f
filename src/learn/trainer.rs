//! The training loop of PPO and MA-PPO, its per-iteration log (JSON Lines), checkpoints and
//! the policy file.
//!
//! One iteration: (1) every worker runs `B` real steps with the stochastic policy; (2) GAE per
//! worker; (3) a PPO update on the `workers * B` real samples; (4) MA-PPO only: the real
//! states join the buffer, `virtual_batch` of them are extended to depth `D` on the prior
//! model with the updated policy, and a second PPO update runs on those virtual samples;
//! (5) the observation normaliser absorbs the iteration's real observations (it is fixed
//! within an iteration, so stored log-probabilities stay consistent).

use super::buffer::StateBuffer;
use super::config::{Algo, TrainConfig};
use super::evaluate::evaluate_on_validation_set;
use super::gae::gae;
use super::guide::{guide_update, rear_vehicles_to_brake, GuideStats};
use super::model::{model_rollouts, ModelWorkspace};
use super::ppo::{update, Learner, Samples, UpdateConfig, UpdateStats, UpdateWorkspace};
use super::rollout::{collect_all, Actor, EnvWorker, Segment};
use super::seeds::stream_rng;
use super::yield_guide::{anchored_braking_update, predict_yielders, YieldWorkspace};
use super::LearnError;
use crate::control::policy::file::write_atomic;
use crate::control::policy::{
    EvalFigures, NetworkInfo, ObservationLayout, PolicyController, PolicyFile, Provenance,
    ACTION_DIM, OBS_DIM, POLICY_FORMAT, POLICY_FORMAT_VERSION, POLICY_SIZES, VALUE_SIZES,
};
use crate::nn::{Adam, Mlp, Normalizer, PpoLossConfig};
use crate::scenario::params::SLOT_COUNT;
use crate::scenario::{Outcome, VehicleState, WorldParams};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Value of a checkpoint's `format` field.
pub const CHECKPOINT_FORMAT: &str = "crossway-train-checkpoint";
/// Checkpoint layout version.
pub const CHECKPOINT_VERSION: u32 = 1;

/// What a run needs besides the training configuration.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The training configuration (recorded in the checkpoint and the policy file).
    pub hp: TrainConfig,
    /// The noisy world trained on.
    pub world: WorldParams,
    /// Threads for rollouts, model rollouts and gradients.
    pub threads: usize,
    /// Policy file to write; the log and checkpoint go beside it.
    pub out: PathBuf,
    /// Exact command line.
    pub command: Vec<String>,
    /// `git rev-parse HEAD` or "unknown".
    pub git_rev: String,
    /// Uncommitted changes in the work tree.
    pub git_dirty: bool,
    /// Checkpoint (and interim policy file) every this many iterations.
    pub checkpoint_every: u32,
    /// Validation-set evaluation logged every this many iterations (0: only at the end).
    pub eval_every: u32,
}

impl TrainOptions {
    /// `NAME.log.jsonl` beside the policy file `NAME.json`.
    pub fn log_path(&self) -> PathBuf {
        sibling(&self.out, "log.jsonl")
    }

    /// `NAME.ckpt.json` beside the policy file `NAME.json`.
    pub fn checkpoint_path(&self) -> PathBuf {
        sibling(&self.out, "ckpt.json")
    }
}

fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "policy".into());
    out.with_file_name(format!("{stem}.{suffix}"))
}

/// Everything needed to continue a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Always [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// [`CHECKPOINT_VERSION`].
    pub version: u32,
    /// Training configuration of the run.
    pub hp: TrainConfig,
    /// World trained on.
    pub world: WorldParams,
    /// Iterations completed.
    pub iterations_done: u32,
    /// Real steps so far.
    pub real_samples: u64,
    /// Virtual steps so far.
    pub virtual_samples: u64,
    /// Training wall time so far (s).
    pub wall_s: f64,
    /// Command lines of the segments so far.
    pub commands: Vec<Vec<String>>,
    /// Policy network.
    pub policy: Mlp,
    /// Value network.
    pub value: Mlp,
    /// Policy optimiser.
    pub adam_p: Adam,
    /// Value optimiser.
    pub adam_v: Adam,
    /// Observation normaliser.
    pub normalizer: Normalizer,
}

/// One line of the training log.
#[derive(Debug, Clone, Serialize)]
pub struct IterationRecord {
    /// Iterations completed (1-based).
    pub iteration: u32,
    /// Real environment steps so far.
    pub real_samples: u64,
    /// Virtual steps so far.
    pub virtual_samples: u64,
    /// Mean return of the training episodes finished in this iteration.
    pub mean_episode_reward: f64,
    /// Mean length of those episodes (steps).
    pub mean_episode_length: f64,
    /// Fraction of those episodes that succeeded (stochastic policy).
    pub success_rate: f64,
    /// Fraction ending in a collision.
    pub collision_rate: f64,
    /// Fraction ending in a timeout.
    pub timeout_rate: f64,
    /// Episodes finished in this iteration.
    pub episodes: usize,
    /// Training wall time so far (s).
    pub wall_s: f64,
    /// Learning rate of this iteration.
    pub lr: f32,
    /// Real steps per second of the rollout phase.
    pub real_steps_per_s: f64,
    /// Virtual steps per second of the model-rollout phase (0 for PPO).
    pub virtual_steps_per_s: f64,
    /// Seconds spent: rollouts, real update, model rollouts, virtual update.
    pub phase_s: [f64; 4],
    /// Statistics of the update on real samples.
    pub real_update: UpdateStats,
    /// Statistics of the update on virtual samples (MA-PPO).
    pub virtual_update: Option<UpdateStats>,
    /// Validation-set figures (mean action), when evaluated this iteration (the log's key
    /// is `held_out`, as in earlier logs).
    #[serde(rename = "held_out")]
    pub validation: Option<EvalFigures>,
    /// The following guide's update, when it is on.
    #[serde(default)]
    pub guide: Option<GuideStats>,
    /// The yield guide's update, when it is on.
    #[serde(default)]
    pub yield_guide: Option<GuideStats>,
}

/// A training run in progress.
pub struct Trainer {
    opts: TrainOptions,
    ckpt: Checkpoint,
    workers: Vec<EnvWorker>,
    segments: Vec<Segment>,
    buffer: StateBuffer,
    update_ws: Vec<UpdateWorkspace>,
    model_ws: Vec<ModelWorkspace>,
    yield_ws: Vec<YieldWorkspace>,
    yield_starts: Vec<VehicleState>,
    yield_rows: Vec<(usize, usize)>,
    yield_flags: Vec<[bool; ACTION_DIM]>,
    samples: Samples,
    virtual_samples: Samples,
    starts: Vec<VehicleState>,
    last_eval: Option<EvalFigures>,
}

impl Trainer {
    /// A fresh run (networks initialised from the seed).
    pub fn new(mut opts: TrainOptions) -> Result<Self, LearnError> {
        opts.hp = opts.hp.resolved();
        opts.hp.validate()?;
        let mut rng = stream_rng(opts.hp.seed, 0, 0, 0);
        let policy = Mlp::new_orthogonal(&POLICY_SIZES, opts.hp.policy_output_gain, &mut rng)?;
        let value = Mlp::new_orthogonal(&VALUE_SIZES, opts.hp.value_output_gain, &mut rng)?;
        let ckpt = Checkpoint {
            format: CHECKPOINT_FORMAT.into(),
            version: CHECKPOINT_VERSION,
            hp: opts.hp.clone(),
            world: opts.world,
            iterations_done: 0,
            real_samples: 0,
            virtual_samples: 0,
            wall_s: 0.0,
            commands: vec![opts.command.clone()],
            adam_p: Adam::for_mlp(&policy, opts.hp.adam),
            adam_v: Adam::for_mlp(&value, opts.hp.adam),
            policy,
            value,
            normalizer: Normalizer::new(OBS_DIM),
        };
        Ok(Self::with_checkpoint(opts, ckpt))
    }

    /// Continues from a checkpoint with the checkpoint's training configuration, except the
    /// settings named in `given` (recorded names, as [`TrainConfig::apply_given`]), which take
    /// their values from `opts.hp`; those that shape the checkpoint's state
    /// ([`FIXED_ON_RESUME`](super::config::FIXED_ON_RESUME)) cannot change. With
    /// `restart_lr_schedule` the linear learning-rate schedule starts again at the
    /// checkpoint's iteration. The world must match.
    pub fn resume<S: AsRef<str>>(
        mut opts: TrainOptions,
        path: &Path,
        given: &[S],
        restart_lr_schedule: bool,
    ) -> Result<Self, LearnError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LearnError::Io {
            path: p.clone(),
            source,
        })?;
        let mut ckpt: Checkpoint =
            serde_json::from_str(&text).map_err(|source| LearnError::Checkpoint {
                path: p.clone(),
                source,
            })?;
        let bad = |reason: String| LearnError::CheckpointMismatch {
            path: p.clone(),
            reason,
        };
        if ckpt.format != CHECKPOINT_FORMAT || ckpt.version != CHECKPOINT_VERSION {
            return Err(bad(format!(
                "format {:?} v{} is not {CHECKPOINT_FORMAT:?} v{CHECKPOINT_VERSION}",
                ckpt.format, ckpt.version
            )));
        }
        // The configuration as recorded, refused if it used an option this code dropped.
        let raw: serde_json::Value =
            serde_json::from_str(&text).map_err(|source| LearnError::Checkpoint {
                path: p.clone(),
                source,
            })?;
        TrainConfig::from_recorded(&raw["hp"])?;
        if ckpt.world != opts.world {
            return Err(bad(format!(
                "world {:?} differs from {:?}",
                ckpt.world, opts.world
            )));
        }
        if ckpt.policy.sizes() != POLICY_SIZES
            || ckpt.value.sizes() != VALUE_SIZES
            || ckpt.normalizer.dim() != OBS_DIM
        {
            return Err(bad(
                "network or normaliser sizes differ from this code's".into()
            ));
        }
        ckpt.adam_p.validate(ckpt.policy.num_params())?;
        ckpt.adam_v.validate(ckpt.value.num_params())?;
        ckpt.hp.apply_given(&opts.hp, given)?;
        if restart_lr_schedule {
            ckpt.hp.lr_schedule_start = ckpt.iterations_done;
        }
        ckpt.hp = ckpt.hp.resolved();
        ckpt.hp.validate()?;
        ckpt.commands.push(opts.command.clone());
        ckpt.normalizer.unfreeze();
        opts.hp = ckpt.hp.clone();
        Ok(Self::with_checkpoint(opts, ckpt))
    }

    fn with_checkpoint(opts: TrainOptions, ckpt: Checkpoint) -> Self {
        let hp = &opts.hp;
        let threads = opts.threads.max(1);
        let workers = (0..hp.workers)
            .map(|_| {
                EnvWorker::new(
                    opts.world,
                    hp.train_seed_limit,
                    hp.exploration.noise_correlation,
                )
            })
            .collect();
        let segments = (0..hp.workers).map(|_| Segment::default()).collect();
        let update_ws = (0..threads)
            .map(|_| UpdateWorkspace::new(&ckpt.policy, &ckpt.value))
            .collect();
        let model_ws = if hp.algo == Algo::MaPpo {
            (0..threads)
                .map(|_| {
                    ModelWorkspace::new(opts.world, hp.depth, hp.exploration.noise_correlation)
                })
                .collect()
        } else {
            Vec::new()
        };
        let yield_ws = if hp.yield_guide.yield_guide_coef > 0.0 {
            (0..threads)
                .map(|_| {
                    YieldWorkspace::new(
                        opts.world,
                        hp.yield_guide.yield_guide_horizon_steps,
                        f64::from(hp.yield_guide.yield_guide_margin_m),
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            buffer: StateBuffer::new(hp.buffer_capacity()),
            opts,
            ckpt,
            workers,
            segments,
            update_ws,
            model_ws,
            yield_ws,
            yield_starts: Vec::new(),
            yield_rows: Vec::new(),
            yield_flags: Vec::new(),
            samples: Samples::default(),
            virtual_samples: Samples::default(),
            starts: Vec::new(),
            last_eval: None,
        }
    }

    /// Options of the run.
    pub fn options(&self) -> &TrainOptions {
        &self.opts
    }

    /// Iterations completed.
    pub fn iterations_done(&self) -> u32 {
        self.ckpt.iterations_done
    }

    /// Real steps so far.
    pub fn real_samples(&self) -> u64 {
        self.ckpt.real_samples
    }

    /// Virtual steps so far.
    pub fn virtual_samples(&self) -> u64 {
        self.ckpt.virtual_samples
    }

    /// The current policy as a controller (frozen normaliser).
    pub fn controller(&self) -> PolicyController {
        PolicyController::new(self.ckpt.policy.clone(), self.ckpt.normalizer.clone())
    }

    /// Runs one iteration and returns its log record.
    pub fn iteration(&mut self) -> Result<IterationRecord, LearnError> {
        let started = Instant::now();
        let hp = self.opts.hp.clone();
        let threads = self.opts.threads.max(1);
        let it = self.ckpt.iterations_done;
        let lr = hp.learning_rate(it);
        let keep_states = hp.algo == Algo::MaPpo || hp.yield_guide.yield_guide_coef > 0.0;

        // (1) real rollouts.
        let t0 = Instant::now();
        {
            let actor = Actor {
                policy: &self.ckpt.policy,
                value: &self.ckpt.value,
                normalizer: &self.ckpt.normalizer,
            };
            collect_all(
                &mut self.workers,
                &mut self.segments,
                &actor,
                hp.steps_per_worker,
                keep_states,
                hp.seed,
                it,
                threads,
            );
        }
        let rollout_s = t0.elapsed().as_secs_f64();

        // (2) GAE per worker, batch assembly.
        self.samples.clear();
        let (gamma, lambda) = (hp.gamma as f32, hp.gae_lambda as f32);
        let mut adv = Vec::new();
        let mut tgt = Vec::new();
        let mut real_steps = 0u64;
        for seg in &self.segments {
            let n = seg.len();
            real_steps += n as u64;
            adv.resize(n, 0.0);
            tgt.resize(n, 0.0);
            gae(
                &seg.rewards,
                &seg.values,
                &seg.ends,
                seg.last_value,
                gamma,
                lambda,
                &mut adv,
                &mut tgt,
            );
            self.samples.obs_norm.extend_from_slice(&seg.obs_norm);
            self.samples.actions.extend_from_slice(&seg.actions);
            self.samples.log_probs.extend_from_slice(&seg.log_probs);
            self.samples.advantages.extend_from_slice(&adv);
            self.samples.targets.extend_from_slice(&tgt);
        }
        if hp.normalize_advantages {
            self.samples.normalize_advantages();
        }

        // (3) PPO update on real samples.
        let t1 = Instant::now();
        let cfg = UpdateConfig {
            epochs: hp.epochs,
            minibatch: hp.global_minibatch(),
            loss: PpoLossConfig {
                clip_eps: hp.clip_eps,
                entropy_coef: hp.entropy_coef,
            },
            lr,
            max_grad_norm: hp.max_grad_norm,
        };
        let mut rng = stream_rng(hp.seed, 2, u64::from(it), 0);
        let real_update = {
            let mut learner = Learner {
                policy: &mut self.ckpt.policy,
                value: &mut self.ckpt.value,
                adam_p: &mut self.ckpt.adam_p,
                adam_v: &mut self.ckpt.adam_v,
            };
            update(
                &mut learner,
                &self.samples,
                &cfg,
                &mut rng,
                &mut self.update_ws,
            )
        };
        let update_s = t1.elapsed().as_secs_f64();

        // (4) MA-PPO: virtual samples from the prior model, second update.
        let (mut model_s, mut vupdate_s, mut vsteps, mut virtual_update) = (0.0, 0.0, 0u64, None);
        if hp.algo == Algo::MaPpo {
            for seg in &self.segments {
                self.buffer.extend(&seg.states);
            }
            let mut srng = stream_rng(hp.seed, 4, u64::from(it), 0);
            self.buffer
                .sample(hp.virtual_batch(), &mut srng, &mut self.starts);
            let t2 = Instant::now();
            {
                let actor = Actor {
                    policy: &self.ckpt.policy,
                    value: &self.ckpt.value,
                    normalizer: &self.ckpt.normalizer,
                };
                vsteps = model_rollouts(
                    &actor,
                    &self.starts,
                    hp.depth,
                    gamma,
                    lambda,
                    hp.seed,
                    it,
                    &mut self.model_ws,
                    &mut self.virtual_samples,
                );
            }
            model_s = t2.elapsed().as_secs_f64();
            if hp.normalize_advantages {
                self.virtual_samples.normalize_advantages();
            }
            let t3 = Instant::now();
            let mut learner = Learner {
                policy: &mut self.ckpt.policy,
                value: &mut self.ckpt.value,
                adam_p: &mut self.ckpt.adam_p,
                adam_v: &mut self.ckpt.adam_v,
            };
            let mut vrng = stream_rng(hp.seed, 5, u64::from(it), 0);
            virtual_update = Some(update(
                &mut learner,
                &self.virtual_samples,
                &cfg,
                &mut vrng,
                &mut self.update_ws,
            ));
            vupdate_s = t3.elapsed().as_secs_f64();
        }

        // (4b) the following guide on this iteration's real states (off unless guide_coef > 0;
        // with the yield guide on, its rule joins the yield guide's anchored update instead).
        let mut guide = None;
        if hp.following_guide.guide_coef > 0.0 && hp.yield_guide.yield_guide_coef <= 0.0 {
            let mut grng = stream_rng(hp.seed, 6, u64::from(it), 0);
            let mut stats = GuideStats::default();
            for seg in &self.segments {
                stats.absorb(guide_update(
                    &mut self.ckpt.policy,
                    &mut self.ckpt.adam_p,
                    &seg.obs_raw,
                    &seg.obs_norm,
                    hp.following_guide.guide_coef,
                    hp.global_minibatch(),
                    lr,
                    hp.max_grad_norm,
                    &mut grng,
                ));
            }
            guide = Some(stats);
        }

        // (4c) the yield guide on a uniform draw of this iteration's real states (off unless
        // yield_guide_coef > 0).
        let mut yield_guide = None;
        if hp.yield_guide.yield_guide_coef > 0.0 {
            yield_guide = Some(self.yield_guide_update(lr, it));
        }

        // (5) normaliser update with this iteration's real observations.
        for seg in &self.segments {
            if !seg.is_empty() {
                let m = DMatrix::from_row_slice(seg.len(), OBS_DIM, &seg.obs_raw);
                self.ckpt.normalizer.update_batch(&m);
            }
        }

        self.ckpt.iterations_done += 1;
        self.ckpt.real_samples += real_steps;
        self.ckpt.virtual_samples += vsteps;
        self.ckpt.wall_s += started.elapsed().as_secs_f64();

        let episodes: Vec<_> = self
            .segments
            .iter()
            .flat_map(|s| s.episodes.iter())
            .collect();
        let ne = episodes.len().max(1) as f64;
        let count = |o: Outcome| episodes.iter().filter(|e| e.outcome == o).count() as f64 / ne;
        let mut record = IterationRecord {
            iteration: self.ckpt.iterations_done,
            real_samples: self.ckpt.real_samples,
            virtual_samples: self.ckpt.virtual_samples,
            mean_episode_reward: episodes.iter().map(|e| e.reward).sum::<f64>() / ne,
            mean_episode_length: episodes.iter().map(|e| f64::from(e.length)).sum::<f64>() / ne,
            success_rate: count(Outcome::Success),
            collision_rate: count(Outcome::Collision),
            timeout_rate: count(Outcome::Timeout),
            episodes: episodes.len(),
            wall_s: self.ckpt.wall_s,
            lr,
            real_steps_per_s: real_steps as f64 / rollout_s.max(1e-9),
            virtual_steps_per_s: if model_s > 0.0 {
                vsteps as f64 / model_s
            } else {
                0.0
            },
            phase_s: [rollout_s, update_s, model_s, vupdate_s],
            real_update,
            virtual_update,
            validation: None,
            guide,
            yield_guide,
        };
        let every = self.opts.eval_every;
        let last = self.ckpt.iterations_done >= hp.iterations;
        if (every > 0 && self.ckpt.iterations_done.is_multiple_of(every)) || last {
            let e = evaluate_on_validation_set(&self.controller(), self.opts.world, threads)?;
            self.last_eval = Some(e.clone());
            record.validation = Some(e);
        }
        Ok(record)
    }

    /// The yield guide's step: predicts from a uniform draw of the iteration's real states
    /// with the current policy, then regresses the flagged means towards braking.
    fn yield_guide_update(&mut self, lr: f32, it: u32) -> GuideStats {
        let hp = &self.opts.hp;
        let total: usize = self.segments.iter().map(Segment::len).sum();
        let want = hp.yield_guide.yield_guide_states.min(total);
        let mut rng = stream_rng(hp.seed, 7, u64::from(it), 0);
        let mut picks = rand::seq::index::sample(&mut rng, total, want).into_vec();
        picks.sort_unstable();
        self.yield_rows.clear();
        self.yield_starts.clear();
        let (mut seg, mut offset) = (0usize, 0usize);
        for g in picks {
            while g >= offset + self.segments[seg].len() {
                offset += self.segments[seg].len();
                seg += 1;
            }
            let step = g - offset;
            let states = &self.segments[seg].states;
            if states.len() < (step + 1) * SLOT_COUNT {
                continue;
            }
            self.yield_rows.push((seg, step));
            self.yield_starts
                .extend_from_slice(&states[step * SLOT_COUNT..(step + 1) * SLOT_COUNT]);
        }
        {
            let actor = Actor {
                policy: &self.ckpt.policy,
                value: &self.ckpt.value,
                normalizer: &self.ckpt.normalizer,
            };
            predict_yielders(
                &actor,
                &self.yield_starts,
                hp.yield_guide.yield_guide_horizon_steps,
                &mut self.yield_ws,
                &mut self.yield_flags,
            );
        }
        let mut obs_norm = Vec::with_capacity(self.yield_rows.len() * OBS_DIM);
        let mut rear = [false; ACTION_DIM];
        for (&(seg, step), flags) in self.yield_rows.iter().zip(self.yield_flags.iter_mut()) {
            let rows = step * OBS_DIM..(step + 1) * OBS_DIM;
            obs_norm.extend_from_slice(&self.segments[seg].obs_norm[rows.clone()]);
            // With the following guide on too, its rule flags these states as well.
            if hp.following_guide.guide_coef > 0.0
                && rear_vehicles_to_brake(&self.segments[seg].obs_raw[rows], &mut rear)
            {
                for (f, r) in flags.iter_mut().zip(rear) {
                    *f |= r;
                }
            }
        }
        anchored_braking_update(
            &mut self.ckpt.policy,
            &mut self.ckpt.adam_p,
            &obs_norm,
            &self.yield_flags,
            hp.yield_guide.yield_guide_coef,
            hp.yield_guide.yield_guide_nudge_mps2,
            hp.yield_guide.yield_guide_epochs,
            hp.global_minibatch(),
            lr,
            hp.max_grad_norm,
            &mut rng,
        )
    }

    /// The policy file of the current state (with the latest validation-set figures).
    pub fn policy_file(&self) -> PolicyFile {
        let mut normalizer = self.ckpt.normalizer.clone();
        normalizer.freeze();
        let mut earlier = self.ckpt.commands.clone();
        let command = earlier.pop().unwrap_or_else(|| self.opts.command.clone());
        PolicyFile {
            format: POLICY_FORMAT.into(),
            format_version: POLICY_FORMAT_VERSION,
            observation: ObservationLayout::current(),
            world: self.opts.world,
            network: NetworkInfo::current(),
            policy: self.ckpt.policy.clone(),
            obs_normalizer: normalizer,
            training_config: recorded(&self.opts.hp),
            provenance: Provenance {
                command,
                earlier_commands: earlier,
                git_rev: self.opts.git_rev.clone(),
                git_dirty: self.opts.git_dirty,
                threads: self.opts.threads,
                wall_s: self.ckpt.wall_s,
                iterations_done: self.ckpt.iterations_done,
                real_samples: self.ckpt.real_samples,
                virtual_samples: self.ckpt.virtual_samples,
                written_unix_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs())
                    .unwrap_or(0),
            },
            evaluation: self.last_eval.clone(),
        }
    }

    /// Writes the checkpoint and the interim policy file.
    pub fn save(&self) -> Result<(), LearnError> {
        let path = self.opts.checkpoint_path();
        let p = path.display().to_string();
        let text = serde_json::to_string(&self.ckpt).map_err(|source| LearnError::Checkpoint {
            path: p.clone(),
            source,
        })?;
        write_atomic(&path, text.as_bytes())
            .map_err(|source| LearnError::Io { path: p, source })?;
        self.policy_file().save(&self.opts.out)?;
        Ok(())
    }

    /// Runs the remaining iterations, appending to the log, checkpointing, and calling
    /// `progress` after each iteration; writes the final policy file.
    pub fn run(&mut self, mut progress: impl FnMut(&IterationRecord)) -> Result<(), LearnError> {
        let mut log = TrainingLog::open(&self.opts.log_path(), self.ckpt.iterations_done)?;
        while self.ckpt.iterations_done < self.opts.hp.iterations {
            let record = self.iteration()?;
            log.append(&record)?;
            progress(&record);
            let every = self.opts.checkpoint_every.max(1);
            if self.ckpt.iterations_done.is_multiple_of(every)
                || self.ckpt.iterations_done >= self.opts.hp.iterations
            {
                self.save()?;
            }
        }
        if self.last_eval.is_none() {
            let threads = self.opts.threads.max(1);
            self.last_eval = Some(evaluate_on_validation_set(
                &self.controller(),
                self.opts.world,
                threads,
            )?);
        }
        self.save()
    }
}

/// The configuration as the policy file records it. Through the JSON text, so that `f32`
/// settings keep their shortest form (0.9, not 0.8999999761581421).
fn recorded(hp: &TrainConfig) -> serde_json::Value {
    serde_json::to_string(hp)
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// The JSON Lines training log (one [`IterationRecord`] per line).
pub struct TrainingLog {
    file: std::fs::File,
    path: String,
}

impl TrainingLog {
    /// Opens the log for a run that has completed `done` iterations: lines of later
    /// iterations (from a run cut after its last checkpoint) are dropped.
    pub fn open(path: &Path, done: u32) -> Result<Self, LearnError> {
        let p = path.display().to_string();
        let io = |source| LearnError::Io {
            path: p.clone(),
            source,
        };
        let kept: String = if done == 0 {
            String::new()
        } else {
            match std::fs::read_to_string(path) {
                Ok(text) => text
                    .lines()
                    .filter(|l| {
                        serde_json::from_str::<serde_json::Value>(l)
                            .ok()
                            .and_then(|v| v.get("iteration").and_then(|i| i.as_u64()))
                            .is_some_and(|i| i <= u64::from(done))
                    })
                    .map(|l| format!("{l}\n"))
                    .collect(),
                Err(_) => String::new(),
            }
        };
        std::fs::write(path, kept).map_err(io)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io)?;
        Ok(Self { file, path: p })
    }

    /// Appends one record.
    pub fn append(&mut self, record: &IterationRecord) -> Result<(), LearnError> {
        let line = serde_json::to_string(record).map_err(|source| LearnError::Checkpoint {
            path: self.path.clone(),
            source,
        })?;
        writeln!(self.file, "{line}").map_err(|source| LearnError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

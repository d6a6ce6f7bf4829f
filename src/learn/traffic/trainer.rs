//! The set-policy training loop: DAgger rounds of collection and regression, a validation
//! run per round (the best round is shipped), a JSON Lines log, a checkpoint per round
//! (`--resume` continues from it; the data set starts empty again), and at the end the
//! policy file with test-set figures.

use super::bc::{regress, BcWorkspace, RegressSettings, SetAdam};
use super::collect::{collect, Collected, Driver, EpisodePlan, Source};
use super::dataset::Dataset;
use super::evaluate::{episodes, traffic_runs, TrafficJob};
use super::flow_bands::BandFigures;
use super::run::{self, RunClock};
use super::{TeacherSpec, TrafficTrainConfig, TrafficTrainError};
use crate::control::policy::set::{SetEvaluation, SetPolicy, SetPolicyFile, TrafficFigures};
use crate::control::policy::{EvalFigures, Provenance};
use crate::eval::{evaluation_set, test_set, TEST_FIRST_SEED, VALIDATION_FIRST_SEED};
use crate::learn::seeds::stream_rng;
use crate::scenario::WorldParams;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Purpose tag of the round's random stream (episode draws and minibatches).
const ROUND_STREAM: u64 = 0x5e7;
/// Training seeds are below this (docs/training.md: the training range).
pub const TRAIN_SEED_LIMIT: u64 = 1_000_000;
/// Warm-up of validation and test runs (s).
const EVAL_WARMUP_S: f64 = 60.0;
/// Flows of the validation runs (veh/h).
pub const VAL_FLOWS_VPH: [f64; 2] = [1800.0, 3600.0];
/// Paper episodes of the per-round validation.
pub const VAL_EPISODES: usize = 200;
/// Flows of the sweep validation (`--val-sweep`, veh/h): bare and supervised at each.
pub const VAL_SWEEP_FLOWS_VPH: [f64; 8] = [
    600.0, 1200.0, 1800.0, 2400.0, 3000.0, 3600.0, 4200.0, 4800.0,
];
/// Paper episodes of the sweep validation.
pub const VAL_SWEEP_EPISODES: usize = 1000;
/// Flows of the test-set runs written into the file (veh/h).
pub const TEST_FLOWS_VPH: [f64; 4] = [600.0, 1800.0, 3000.0, 4200.0];
/// Initial log-std of the shipped policy's exploration noise (m/s^2; unused by the mean
/// action, kept for a later PPO stage).
const LOG_STD_INIT: f32 = -0.7;

/// How to run: the recorded settings plus where and how.
#[derive(Debug, Clone)]
pub struct TrafficTrainOptions {
    /// Run seed.
    pub seed: u64,
    /// The recorded settings.
    pub config: TrafficTrainConfig,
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

impl TrafficTrainOptions {
    /// The log's path.
    pub fn log_path(&self) -> PathBuf {
        run::log_path(&self.out)
    }

    /// The checkpoint's path.
    pub fn checkpoint_path(&self) -> PathBuf {
        run::checkpoint_path(&self.out)
    }
}

/// Validation figures of one round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Bare runs at [`VAL_FLOWS_VPH`] (with `--val-sweep`: at [`VAL_SWEEP_FLOWS_VPH`]).
    pub bare: Vec<TrafficFigures>,
    /// Supervised run at the highest validation flow.
    pub supervised: TrafficFigures,
    /// Bare policy on the first validation episodes.
    pub waves: EvalFigures,
    /// The supervised runs (the last is `supervised`): at every flow of
    /// [`VAL_SWEEP_FLOWS_VPH`] with `--val-sweep`, else the one at the highest of
    /// [`VAL_FLOWS_VPH`] (empty in logs written before 2026-12-17).
    #[serde(default)]
    pub supervised_sweep: Vec<TrafficFigures>,
    /// The PPO stage's low-flow validation (`--ppo-val-low-flow-weight-s`), when run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low_flows: Option<BandFigures>,
    /// Its mean ratio to the initial policy's figures (1: the same), when run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low_flow_ratio: Option<f64>,
    /// The PPO stage's near-capacity validation (`--ppo-val-high-flow-weight-s`), when run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub high_flows: Option<BandFigures>,
    /// Its mean ratio to the initial policy's figures (1: the same), when run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub high_flow_ratio: Option<f64>,
    /// The score the shipped round is chosen by (lower is better).
    pub score: f64,
}

/// One line of the log.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoundRecord {
    /// Round (from 1).
    pub round: u32,
    /// Rows in the data set after collection.
    pub rows: usize,
    /// Rows added this round.
    pub new_rows: usize,
    /// Vehicle-steps simulated this round (real samples).
    pub vehicle_steps: u64,
    /// Collisions in this round's collection episodes.
    pub collisions: u64,
    /// Mean squared error of the regression (mean-scale units).
    pub loss: f64,
    /// Learning rate.
    pub lr: f32,
    /// Validation figures.
    pub validation: Validation,
    /// Wall time so far (s).
    pub wall_s: f64,
}

/// What a checkpoint holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Checkpoint {
    seed: u64,
    config: TrafficTrainConfig,
    rounds_done: u32,
    policy: SetPolicy,
    adam: SetAdam,
    best: run::Best,
    wall_s: f64,
    real_samples: u64,
    /// The command line of the segment that wrote the checkpoint (absent in checkpoints
    /// written before it was recorded).
    #[serde(default)]
    command: Vec<String>,
    earlier_commands: Vec<Vec<String>>,
}

/// The trainer.
pub struct TrafficTrainer {
    opts: TrafficTrainOptions,
    ck: Checkpoint,
    data: Dataset,
    ws: BcWorkspace,
    /// The teacher (with `--bc-wave-policy` loaded), made once for the run.
    teacher: TeacherSpec,
    clock: RunClock,
}

impl TrafficTrainer {
    /// A fresh run.
    pub fn new(opts: TrafficTrainOptions) -> Result<Self, TrafficTrainError> {
        check_config(&opts.config)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
        // From an initial file, its commands come first in the provenance (as the PPO
        // stage's do), so the file says how its whole network was made.
        let (mut policy, earlier_commands) = match &opts.config.bc_init {
            Some(path) => {
                let init = SetPolicyFile::load(path, &opts.world)?;
                let mut earlier = init.provenance.earlier_commands;
                earlier.push(init.provenance.command);
                (init.policy, earlier)
            }
            None => (
                SetPolicy::with_sizes(opts.config.fresh_sizes(), LOG_STD_INIT, &mut rng)?,
                Vec::new(),
            ),
        };
        if opts.config.bc_list_input {
            policy.list_input = true;
        }
        let ck = Checkpoint {
            seed: opts.seed,
            config: opts.config.clone(),
            rounds_done: 0,
            adam: SetAdam::new(&policy),
            policy,
            best: None,
            wall_s: 0.0,
            real_samples: 0,
            command: opts.command.clone(),
            earlier_commands,
        };
        // A fresh run starts a fresh log.
        let _ = std::fs::remove_file(opts.log_path());
        Self::with(opts, ck)
    }

    /// Continues from a checkpoint; `rounds` (when given) replaces its round count.
    pub fn resume(
        mut opts: TrafficTrainOptions,
        path: &Path,
        rounds: Option<u32>,
    ) -> Result<Self, TrafficTrainError> {
        let mut ck: Checkpoint = run::read_checkpoint(path)?;
        ck.policy.validate()?;
        if let Some(r) = rounds {
            ck.config.bc_rounds = r;
        }
        let earlier = std::mem::replace(&mut ck.command, opts.command.clone());
        if !earlier.is_empty() {
            ck.earlier_commands.push(earlier);
        }
        opts.seed = ck.seed;
        opts.config = ck.config.clone();
        Self::with(opts, ck)
    }

    fn with(opts: TrafficTrainOptions, ck: Checkpoint) -> Result<Self, TrafficTrainError> {
        let data = Dataset::new(ck.config.bc_buffer_rows);
        let clock = RunClock::new(ck.wall_s);
        let teacher = TeacherSpec::of(&ck.config, &opts.world)?;
        Ok(Self {
            opts,
            ck,
            data,
            ws: BcWorkspace::default(),
            teacher,
            clock,
        })
    }

    /// Rounds done so far.
    pub fn rounds_done(&self) -> u32 {
        self.ck.rounds_done
    }

    /// Rounds of the run.
    pub fn rounds(&self) -> u32 {
        self.ck.config.bc_rounds
    }

    /// The options in use.
    pub fn options(&self) -> &TrafficTrainOptions {
        &self.opts
    }

    /// The episodes of round `round` (0-based).
    fn plans(&self, round: u32, rng: &mut impl Rng) -> Vec<EpisodePlan> {
        let c = &self.ck.config;
        let flows = (c.train_flow_max_vph / 300.0).floor().max(1.0) as u32;
        // A random network only drives once it has been trained on the teacher's episodes.
        let teacher_only = round == 0 && c.bc_init.is_none();
        (0..c.bc_episodes)
            .map(|k| {
                let source = if rng.random_bool(c.wave_share.clamp(0.0, 1.0)) {
                    Source::Wave
                } else {
                    Source::Traffic {
                        flow_vph: 300.0 * f64::from(rng.random_range(1..=flows)),
                        duration_s: c.bc_episode_s,
                    }
                };
                let driver = match k % 3 {
                    _ if teacher_only => Driver::Teacher,
                    2 => Driver::Teacher,
                    0 => Driver::Learner,
                    _ => Driver::SupervisedLearner,
                };
                EpisodePlan {
                    source,
                    driver,
                    seed: rng.random_range(0..TRAIN_SEED_LIMIT),
                }
            })
            .collect()
    }

    /// One round: collect, regress, validate, log, checkpoint.
    pub fn round(&mut self) -> Result<RoundRecord, TrafficTrainError> {
        let round = self.ck.rounds_done;
        let mut rng = stream_rng(self.ck.seed, ROUND_STREAM, u64::from(round), 0);
        let plans = self.plans(round, &mut rng);
        let threads = self.opts.threads.max(1);
        let share = crate::parallel::share_len(plans.len(), threads);
        let (policy, world) = (&self.ck.policy, self.opts.world);
        let (stride, spec) = (self.ck.config.bc_stride, &self.teacher);
        let results = crate::parallel::run_parts(plans.chunks(share), |_, part| {
            part.iter()
                .map(|p| collect(p, policy, &world, stride, spec))
                .collect::<Result<Vec<Collected>, _>>()
        });
        let (mut new_rows, mut vehicle_steps, mut collisions) = (0, 0, 0);
        for part in results {
            for c in part? {
                new_rows += c.chunk.rows();
                vehicle_steps += c.vehicle_steps;
                collisions += c.collisions;
                self.data.push(c.chunk);
            }
        }
        self.ck.real_samples += vehicle_steps;
        let c = &self.ck.config;
        let progress = f64::from(round) / f64::from(c.bc_rounds.max(1));
        let lr = c.bc_lr * (1.0 - 0.9 * progress as f32);
        let settings = RegressSettings {
            updates: c.bc_updates,
            minibatch: c.bc_minibatch,
            lr,
            loss: c.bc_loss,
        };
        let loss = regress(
            &mut self.ck.policy,
            &mut self.ck.adam,
            &self.data,
            settings,
            &mut rng,
            &mut self.ws,
        );
        let validation = self.validate()?;
        self.ck.rounds_done += 1;
        run::keep_if_best(
            &mut self.ck.best,
            validation.score,
            round + 1,
            &self.ck.policy,
        );
        self.ck.wall_s = self.clock.wall_s();
        let record = RoundRecord {
            round: round + 1,
            rows: self.data.rows(),
            new_rows,
            vehicle_steps,
            collisions,
            loss,
            lr,
            validation,
            wall_s: self.ck.wall_s,
        };
        run::append_log_line(&self.opts.log_path(), &record)?;
        run::write_checkpoint(&self.opts.checkpoint_path(), &self.ck)?;
        Ok(record)
    }

    /// Validation runs of the current policy (validation seeds only).
    fn validate(&self) -> Result<Validation, TrafficTrainError> {
        validate(
            &self.ck.policy,
            &self.opts.world,
            &self.ck.config,
            self.opts.threads,
        )
    }

    /// Runs the remaining rounds, calling `progress` after each.
    pub fn run(&mut self, mut progress: impl FnMut(&RoundRecord)) -> Result<(), TrafficTrainError> {
        while self.ck.rounds_done < self.ck.config.bc_rounds {
            let r = self.round()?;
            progress(&r);
        }
        Ok(())
    }

    /// The policy to ship: the best validated round's (the last one if none validated).
    pub fn shipped(&self) -> (u32, &SetPolicy) {
        run::shipped(&self.ck.best, self.ck.rounds_done, &self.ck.policy)
    }

    /// Test-set figures of the shipped policy ([`test_figures`]).
    pub fn test_figures(&self) -> Result<SetEvaluation, TrafficTrainError> {
        let (_, policy) = self.shipped();
        test_figures(
            policy,
            &self.opts.world,
            self.ck.config.test_window_s,
            self.opts.threads,
        )
    }

    /// The policy file of the shipped policy, with `evaluation` as its figures.
    pub fn policy_file(&self, evaluation: Option<SetEvaluation>) -> SetPolicyFile {
        let (round, policy) = self.shipped();
        let mut config = serde_json::to_value(&self.ck.config).unwrap_or_default();
        if let Some(obj) = config.as_object_mut() {
            obj.insert("seed".into(), self.ck.seed.into());
            obj.insert("shipped_round".into(), round.into());
            let teacher = self.ck.config.bc_teacher.label();
            let config = &self.ck.config;
            let method = match (&config.bc_teacher_policy, &config.bc_wave_policy) {
                (Some(p), _) if config.bc_teacher_rollout => format!(
                    "dagger-bc of rollout {} (horizon {} s, hold {} s, candidates {:?} m/s^2)",
                    p.display(),
                    config.bc_rollout_horizon_s,
                    config.bc_rollout_hold_s,
                    config.bc_rollout_candidates
                ),
                (Some(p), _) => format!("dagger-bc of supervised:policy {}", p.display()),
                (None, None) => format!("dagger-bc of {teacher}"),
                (None, Some(p)) => format!(
                    "dagger-bc of {teacher} (waves: supervised:policy {})",
                    p.display()
                ),
            };
            obj.insert("method".into(), method.into());
        }
        let provenance = Provenance {
            command: self.opts.command.clone(),
            earlier_commands: self.ck.earlier_commands.clone(),
            git_rev: self.opts.git_rev.clone(),
            git_dirty: self.opts.git_dirty,
            threads: self.opts.threads,
            wall_s: self.clock.wall_s(),
            iterations_done: self.ck.rounds_done,
            real_samples: self.ck.real_samples,
            virtual_samples: 0,
            written_unix_s: run::unix_now_s(),
        };
        let mut file = SetPolicyFile::new(policy.clone(), self.opts.world, config, provenance);
        file.evaluation = evaluation;
        file
    }
}

/// What a validation runs and how it scores: bare runs at `bare_flows_vph`, supervised ones
/// at `supervised_flows_vph`, `episodes` paper episodes bare; score = the mean supervised
/// delay (s; 1000 for a run with none) + `per_bare_collision_s` x bare collisions +
/// `per_wave_collision_rate_s` x the waves' collision rate + `config.val_length_weight` x
/// their mean length (steps) + 1000 if a supervised run deadlocked.
struct ValidationPlan {
    bare_flows_vph: &'static [f64],
    supervised_flows_vph: &'static [f64],
    episodes: usize,
    per_bare_collision_s: f64,
    per_wave_collision_rate_s: f64,
}

/// The per-round validation: bare at [`VAL_FLOWS_VPH`], supervised at the highest,
/// [`VAL_EPISODES`] waves; a bare collision costs 10 s, the waves' collision rate 100 s.
const SHORT_VALIDATION: ValidationPlan = ValidationPlan {
    bare_flows_vph: &VAL_FLOWS_VPH,
    supervised_flows_vph: &[VAL_FLOWS_VPH[VAL_FLOWS_VPH.len() - 1]],
    episodes: VAL_EPISODES,
    per_bare_collision_s: 10.0,
    per_wave_collision_rate_s: 100.0,
};

/// `--val-sweep`: bare and supervised at every flow of [`VAL_SWEEP_FLOWS_VPH`],
/// [`VAL_SWEEP_EPISODES`] waves. It weighs the deployed system first: one bare collision
/// costs what 0.01 s of mean supervised delay does, so a safer bare policy wins only
/// between near equals; the waves' collision rate costs 10 s.
const SWEEP_VALIDATION: ValidationPlan = ValidationPlan {
    bare_flows_vph: &VAL_SWEEP_FLOWS_VPH,
    supervised_flows_vph: &VAL_SWEEP_FLOWS_VPH,
    episodes: VAL_SWEEP_EPISODES,
    per_bare_collision_s: 0.01,
    per_wave_collision_rate_s: 10.0,
};

/// Validation runs of `policy` (validation seeds only, `config.val_window_s` each), as
/// [`SWEEP_VALIDATION`] with `--val-sweep`, else as [`SHORT_VALIDATION`] (the score
/// formula is [`ValidationPlan`]'s).
pub fn validate(
    policy: &SetPolicy,
    world: &WorldParams,
    config: &TrafficTrainConfig,
    threads: usize,
) -> Result<Validation, TrafficTrainError> {
    let plan = if config.val_sweep {
        &SWEEP_VALIDATION
    } else {
        &SHORT_VALIDATION
    };
    let threads = threads.max(1);
    let jobs: Vec<(bool, f64)> = (plan.bare_flows_vph.iter().map(|&q| (false, q)))
        .chain(plan.supervised_flows_vph.iter().map(|&q| (true, q)))
        .collect();
    let mut bare = traffic_runs(
        policy,
        world,
        &on_seed(&jobs, VALIDATION_FIRST_SEED),
        EVAL_WARMUP_S,
        config.val_window_s,
        threads,
    )?;
    let supervised_sweep = bare.split_off(plan.bare_flows_vph.len());
    let supervised = supervised_sweep
        .last()
        .cloned()
        .ok_or_else(|| TrafficTrainError::Config("validation produced no supervised run".into()))?;
    let specs = evaluation_set(
        VALIDATION_FIRST_SEED,
        config.val_waves.unwrap_or(plan.episodes),
    );
    let waves = episodes(policy, world, false, &specs, VALIDATION_FIRST_SEED, threads)?;
    let finite = |d: f64| if d.is_finite() { d } else { 1e3 };
    let delay = supervised_sweep
        .iter()
        .map(|f| finite(f.delay_mean_s))
        .sum::<f64>()
        / supervised_sweep.len() as f64;
    let bare_collisions: u64 = bare.iter().map(|f| f.collisions).sum();
    let deadlock = supervised_sweep.iter().any(|f| f.deadlock);
    let score = delay
        + plan.per_bare_collision_s * bare_collisions as f64
        + plan.per_wave_collision_rate_s * waves.collision_rate
        + config.val_length_weight * waves.mean_episode_length
        + if deadlock { 1e3 } else { 0.0 };
    Ok(Validation {
        bare,
        supervised,
        waves,
        supervised_sweep,
        low_flows: None,
        low_flow_ratio: None,
        high_flows: None,
        high_flow_ratio: None,
        score,
    })
}

/// Test-set figures of `policy`: open traffic at [`TEST_FLOWS_VPH`] on the first test seed
/// (`window_s` each), bare and supervised, and the paper's test set, bare and supervised.
pub fn test_figures(
    policy: &SetPolicy,
    world: &WorldParams,
    window_s: f64,
    threads: usize,
) -> Result<SetEvaluation, TrafficTrainError> {
    let threads = threads.max(1);
    let jobs: Vec<(bool, f64)> = [false, true]
        .iter()
        .flat_map(|&s| TEST_FLOWS_VPH.iter().map(move |&q| (s, q)))
        .collect();
    let traffic = traffic_runs(
        policy,
        world,
        &on_seed(&jobs, TEST_FIRST_SEED),
        EVAL_WARMUP_S,
        window_s,
        threads,
    )?;
    let specs = test_set();
    Ok(SetEvaluation {
        set: "test".into(),
        traffic,
        episodes: Some(episodes(
            policy,
            world,
            false,
            &specs,
            TEST_FIRST_SEED,
            threads,
        )?),
        supervised_episodes: Some(episodes(
            policy,
            world,
            true,
            &specs,
            TEST_FIRST_SEED,
            threads,
        )?),
    })
}

/// Open-traffic jobs on one seed, one per `(supervised, flow)`.
fn on_seed(jobs: &[(bool, f64)], seed: u64) -> Vec<TrafficJob> {
    jobs.iter()
        .map(|&(supervised, flow_vph)| TrafficJob {
            supervised,
            flow_vph,
            seed,
        })
        .collect()
}

/// Refuses settings out of range, before a run starts.
pub(super) fn check_config(c: &TrafficTrainConfig) -> Result<(), TrafficTrainError> {
    let bad = |what: &str| Err(TrafficTrainError::Config(what.to_string()));
    if c.set_encoder_hidden == 0 || c.set_embed == 0 || c.set_head_hidden == 0 {
        return bad("--set-encoder-hidden, --set-embed and --set-head-hidden must be at least 1");
    }
    if c.bc_episodes == 0 || c.bc_minibatch == 0 || c.bc_buffer_rows == 0 {
        return bad("--bc-episodes, --bc-minibatch and --bc-buffer-rows must be at least 1");
    }
    if !(c.bc_episode_s.is_finite() && c.bc_episode_s > 0.0) {
        return bad("--bc-episode-s must be positive");
    }
    if !(c.bc_lr.is_finite() && c.bc_lr > 0.0) {
        return bad("--bc-lr must be positive");
    }
    if c.val_waves == Some(0) {
        return bad("--val-waves must be at least 1");
    }
    if !(0.0..=1.0).contains(&c.wave_share) {
        return bad("--wave-share must be in [0, 1]");
    }
    if !(c.train_flow_max_vph.is_finite() && c.train_flow_max_vph >= 300.0) {
        return bad("--train-flow-max-vph must be at least 300");
    }
    if !(c.val_window_s > 0.0 && c.test_window_s > 0.0) {
        return bad("--val-window-s and --test-window-s must be positive");
    }
    Ok(())
}

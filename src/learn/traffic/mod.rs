//! Training the set policy (`control::policy::set`) for any traffic: `crossway train
//! --world traffic`. The eight-slot trainer (`learn::trainer`) is untouched.
//!
//! What runs (docs/set-policy.md has the reasons and the figures): behaviour cloning of
//! supervised `fcfs` with DAgger rounds. Each round collects episodes (open traffic at flows
//! drawn from the sweep's grid, and the paper's waves) driven by the teacher, the bare
//! learner or the supervised learner; the teacher labels every visited state; the network
//! regresses its mean onto the labels over the aggregated data. After every round a small
//! validation run picks the round to ship; at the end the shipped policy is run on test
//! seeds and those figures go into the file.
//!
//! - [`dataset`]: labelled rows and minibatches;
//! - [`collect`]: one episode with a driver and the teacher;
//! - [`bc`]: the regression step and the optimiser state;
//! - [`evaluate`]: open-traffic and episode figures of a policy;
//! - [`trainer`]: rounds, validation, the policy file;
//! - [`run`]: what both stages share about a run (log, checkpoint, best policy, wall clock).

pub mod bc;
pub mod collect;
pub mod dataset;
pub mod evaluate;
pub mod flow_bands;
pub mod ppo;
pub mod run;
pub mod trainer;

#[cfg(test)]
mod tests;

pub use trainer::{TrafficTrainOptions, TrafficTrainer};

use crate::control::policy::set::SetPolicyFile;
use crate::control::policy::set::{SetPolicy, POLICY_SET_SIZES};
use crate::control::policy::PolicyFile;
use crate::control::rollout::RolloutSettings;
use crate::nn::SetSizes;
use crate::scenario::WorldParams;
use bc::BcLoss;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// The controller the DAgger rounds clone, always behind the supervisor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BcTeacher {
    /// Supervised `fcfs` (reservations): the shipped `policies/traffic.json`'s teacher.
    #[default]
    Fcfs,
    /// Supervised `vics` (the fallback MPC) on a clock that never moves, so no solve is cut
    /// by wall time: a fixed iteration cap (`--bc-vics-iterations`) bounds the work and the
    /// labels do not depend on the machine's load.
    Vics,
}

/// What a rollout teacher's labels are (`--bc-rollout-labels`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum RolloutLabels {
    /// What the teacher sends: every command after the supervisor (a network cloned on them
    /// must learn the supervisor's replacements too; from the shipped file it got worse).
    #[default]
    Sent,
    /// Only the rollout's changes: the policy's own command (before the supervisor) where
    /// the rollout kept it, the sent command where it changed it, so the clone keeps its own
    /// commands everywhere else.
    Changed,
}

/// The teacher of a run: which controller, VICS's iteration cap per solve, and the
/// eight-slot policy that teaches the paper's waves instead, if any.
#[derive(Debug, Clone)]
pub struct TeacherSpec {
    /// Which controller.
    pub kind: BcTeacher,
    /// Most solver iterations per VICS solve (unused by `fcfs`).
    pub vics_max_iterations: u32,
    /// Teacher of the paper's waves (behind the supervisor) in place of `kind`.
    pub wave_policy: Option<Arc<PolicyFile>>,
    /// A set policy that teaches every episode in place of `kind` and `wave_policy`, and how.
    pub set_policy: Option<SetTeacher>,
}

/// A set policy teaching every episode (`--bc-teacher-policy`), and how it labels them.
#[derive(Debug, Clone)]
pub struct SetTeacher {
    /// The policy.
    pub policy: Arc<SetPolicy>,
    /// How its commands become labels.
    pub mode: SetTeacherMode,
}

/// How a set-policy teacher decides and labels.
#[derive(Debug, Clone, PartialEq)]
pub enum SetTeacherMode {
    /// Behind the supervisor; the labels are what it sends (the supervisor's replacements of
    /// its commands among them).
    Supervised,
    /// Improved by rollouts (`control::rollout`, `--bc-teacher-rollout`) with these
    /// settings; the labels as the `RolloutLabels` say.
    Rollout(RolloutSettings, RolloutLabels),
    /// Commands above `above_mps2` raised to full acceleration (`--bc-teacher-full-above`),
    /// driving behind the supervisor; the labels are its own commands, the raised ones as
    /// `labels` says.
    Raised {
        /// The threshold (m/s^2).
        above_mps2: f64,
        /// The label of a raised command.
        labels: RaisedLabels,
    },
}

/// The label of a command the raised teacher (`--bc-teacher-full-above`) raised to full
/// acceleration (`--bc-raised-labels`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum RaisedLabels {
    /// Full acceleration itself: behind the supervisor the clone does what the raised
    /// policy does, bare it also accelerates where the supervisor would not let it.
    #[default]
    Full,
    /// What the supervisor sends for it (its largest safe command up to full acceleration):
    /// the same behind the supervisor, and bare it is not taught to go past that bound.
    Bound,
}

impl TeacherSpec {
    /// Supervised `fcfs`.
    pub const FCFS: TeacherSpec = TeacherSpec {
        kind: BcTeacher::Fcfs,
        vics_max_iterations: 0,
        wave_policy: None,
        set_policy: None,
    };

    /// The teacher `config` asks for; loads `--bc-wave-policy` (an eight-slot file for
    /// `world`) if given.
    pub fn of(config: &TrafficTrainConfig, world: &WorldParams) -> Result<Self, TrafficTrainError> {
        let wave_policy = match &config.bc_wave_policy {
            None => None,
            Some(path) => Some(Arc::new(PolicyFile::load(path, world).map_err(|e| {
                TrafficTrainError::Config(format!(
                    "--bc-wave-policy takes an eight-slot policy file (e.g. policies/ma-ppo.json): {e}"
                ))
            })?)),
        };
        let set_policy = match &config.bc_teacher_policy {
            None => None,
            Some(path) => Some(Arc::new(
                SetPolicyFile::load(path, world)
                    .map_err(|e| {
                        TrafficTrainError::Config(format!(
                            "--bc-teacher-policy takes a set-policy file (e.g. policies/traffic.json): {e}"
                        ))
                    })?
                    .policy,
            )),
        };
        if set_policy.is_some() && wave_policy.is_some() {
            return Err(TrafficTrainError::Config(
                "--bc-teacher-policy teaches the waves too: drop --bc-wave-policy".into(),
            ));
        }
        if let Some(t) = config.bc_teacher_full_above {
            if set_policy.is_none() || config.bc_teacher_rollout || !t.is_finite() {
                return Err(TrafficTrainError::Config(format!(
                    "--bc-teacher-full-above {t} raises a set policy's commands: give a finite \
                     threshold with --bc-teacher-policy FILE, without --bc-teacher-rollout"
                )));
            }
        }
        if config.bc_teacher_rollout && set_policy.is_none() {
            return Err(TrafficTrainError::Config(
                "--bc-teacher-rollout improves a set policy: give it with --bc-teacher-policy FILE"
                    .into(),
            ));
        }
        let mode = match (config.bc_teacher_rollout, config.bc_teacher_full_above) {
            (true, _) => SetTeacherMode::Rollout(
                RolloutSettings::from_seconds(
                    config.bc_rollout_horizon_s,
                    config.bc_rollout_hold_s,
                    config.bc_rollout_candidates.clone(),
                )
                .map_err(|e| {
                    TrafficTrainError::Config(format!(
                        "--bc-rollout-horizon-s, --bc-rollout-hold-s, --bc-rollout-candidates: {e}"
                    ))
                })?,
                config.bc_rollout_labels,
            ),
            (false, Some(above_mps2)) => SetTeacherMode::Raised {
                above_mps2,
                labels: config.bc_raised_labels,
            },
            (false, None) => SetTeacherMode::Supervised,
        };
        Ok(Self {
            kind: config.bc_teacher,
            vics_max_iterations: config.bc_vics_iterations,
            wave_policy,
            set_policy: set_policy.map(|policy| SetTeacher { policy, mode }),
        })
    }
}

impl BcTeacher {
    /// The name recorded in the file (`supervised:fcfs`, `supervised:vics`).
    pub fn label(self) -> &'static str {
        match self {
            BcTeacher::Fcfs => "supervised:fcfs",
            BcTeacher::Vics => "supervised:vics",
        }
    }
}

/// Default iteration cap of the VICS teacher's solves.
pub const DEFAULT_VICS_TEACHER_ITERATIONS: u32 = 100;

fn default_rollout_horizon_s() -> f64 {
    crate::control::rollout::HORIZON_S_DEFAULT
}

fn default_rollout_candidates() -> Vec<f64> {
    vec![crate::scenario::params::ACCEL_MAX_MPS2]
}

fn default_rollout_hold_s() -> f64 {
    crate::control::rollout::HOLD_S_DEFAULT
}

fn default_vics_teacher_iterations() -> u32 {
    DEFAULT_VICS_TEACHER_ITERATIONS
}

/// Settings of a set-policy training run (`crossway train --world traffic`), recorded in the
/// checkpoint and, as provenance, in the policy file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = "Set policy for any traffic (--world traffic)")]
pub struct TrafficTrainConfig {
    /// DAgger rounds (collect, then regress).
    #[arg(long, value_name = "N", default_value_t = 30)]
    pub bc_rounds: u32,
    /// Episodes collected per round.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub bc_episodes: usize,
    /// Simulated time of one open-traffic episode (s), from an empty road.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub bc_episode_s: f64,
    /// Record every N-th step of an episode.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub bc_stride: u64,
    /// Minibatch updates per round.
    #[arg(long, value_name = "N", default_value_t = 1500)]
    pub bc_updates: usize,
    /// Vehicle rows per minibatch.
    #[arg(long, value_name = "N", default_value_t = 256)]
    pub bc_minibatch: usize,
    /// Learning rate at the first round (falls linearly to a tenth at the last).
    #[arg(long, value_name = "LR", default_value_t = 1e-3)]
    pub bc_lr: f32,
    /// Loss of the regression: `mse`, or `saturating` (no loss where the target is a
    /// command limit and the output is at or past it, as both send the same command; for
    /// fine-tuning a PPO-trained file, whose outputs go past the limits).
    #[arg(long, value_enum, value_name = "LOSS", default_value_t = BcLoss::Mse)]
    #[serde(default)]
    pub bc_loss: BcLoss,
    /// Most vehicle rows kept (the oldest episodes go first).
    #[arg(long, value_name = "N", default_value_t = 400_000)]
    pub bc_buffer_rows: usize,
    /// Share of episodes that are the paper's waves (the rest: open traffic).
    #[arg(long, value_name = "P", default_value_t = 0.25)]
    pub wave_share: f64,
    /// Highest flow drawn for open-traffic episodes (veh/h); flows are drawn from 300 to
    /// this in steps of 300 (the sweep's grid).
    #[arg(long, value_name = "VPH", default_value_t = 4800.0)]
    pub train_flow_max_vph: f64,
    /// Window of the per-round validation runs (s).
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub val_window_s: f64,
    /// Paper waves of each validation, bare, from the validation set's first seed
    /// [default: 200, with `--val-sweep` 1000]. The waves' collision rate is in the score; at
    /// 1000 waves its standard error is 0.3 points, which a best-of-many choice turns into
    /// luck (stop 29: chosen at 99.1%, 98.7% over 10,000 unseen waves). 10,000 take about
    /// 5 s of one core.
    #[arg(long, value_name = "N")]
    #[serde(default)]
    pub val_waves: Option<usize>,
    /// Window of each test-set run written into the file (s).
    #[arg(long, value_name = "S", default_value_t = 600.0)]
    pub test_window_s: f64,
    /// Teacher of the DAgger rounds, behind the supervisor: `fcfs`, or `vics` with no wall
    /// budget (a fixed iteration cap bounds each solve, so labels are reproducible).
    #[arg(long, value_enum, value_name = "TEACHER", default_value_t = BcTeacher::Fcfs)]
    #[serde(default)]
    pub bc_teacher: BcTeacher,
    /// With `--bc-teacher vics`: most solver iterations per solve, in place of the wall-clock
    /// budget (the fallback's own cap is 800; unbounded by time, 800 made congested scenes
    /// cost seconds per decision).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_VICS_TEACHER_ITERATIONS)]
    #[serde(default = "default_vics_teacher_iterations")]
    pub bc_vics_iterations: u32,
    /// Start behaviour cloning from this set-policy file's network (and log-std) instead of
    /// a random one; every round, the first included, then collects with the learner too.
    #[arg(long, value_name = "FILE")]
    #[serde(default)]
    pub bc_init: Option<PathBuf>,
    /// Clone a policy that reads the supervisor's priority list (the input of
    /// `--ppo-list-input`, here from the first stage on, so the network learns with it rather
    /// than meeting it as a zero-weighted input later). Every collected scene's observation
    /// carries the list of a shadow supervisor that follows the commands driving the
    /// episode; the file records `list_input`, and the PPO stage after it keeps it.
    #[arg(long)]
    #[serde(default)]
    pub bc_list_input: bool,
    /// Teacher of the paper's waves: this eight-slot policy file behind the supervisor
    /// (e.g. `policies/ma-ppo.json`, the best controller on them) instead of `--bc-teacher`,
    /// which still teaches open traffic.
    #[arg(long, value_name = "FILE")]
    #[serde(default)]
    pub bc_wave_policy: Option<PathBuf>,
    /// Teacher of every episode: this set-policy file behind the supervisor, in place of
    /// `--bc-teacher` (and `--bc-wave-policy`). From the same file (`--bc-init`) the labels
    /// are the learner's own commands except where the supervisor replaced them, meant to
    /// teach the bare policy what the supervisor corrects (from the shipped file it made the
    /// policy worse: docs/set-policy.md).
    #[arg(long, value_name = "FILE")]
    #[serde(default)]
    pub bc_teacher_policy: Option<PathBuf>,
    /// With `--bc-teacher-policy FILE`: the teacher is that policy improved every cycle by
    /// rollouts on the prior model (`--controller rollout`, behind the supervisor), one step
    /// of policy iteration; slow (milliseconds per labelled scene).
    #[arg(long)]
    #[serde(default)]
    pub bc_teacher_rollout: bool,
    /// `--bc-teacher-rollout`: how far each candidate command is rolled forward (s).
    #[arg(long, value_name = "S", default_value_t = crate::control::rollout::HORIZON_S_DEFAULT)]
    #[serde(default = "default_rollout_horizon_s")]
    pub bc_rollout_horizon_s: f64,
    /// `--bc-teacher-rollout`: how long a candidate command is held (s).
    #[arg(long, value_name = "S", default_value_t = crate::control::rollout::HOLD_S_DEFAULT)]
    #[serde(default = "default_rollout_hold_s")]
    pub bc_rollout_hold_s: f64,
    /// `--bc-teacher-rollout`: the commands each vehicle tries besides the policy's (m/s^2).
    #[arg(long, value_name = "A,..", value_delimiter = ',', allow_hyphen_values = true, default_values_t = [5.0])]
    #[serde(default = "default_rollout_candidates")]
    pub bc_rollout_candidates: Vec<f64>,
    /// `--bc-teacher-rollout`: the labels, `sent` (every command after the supervisor) or
    /// `changed` (the policy's own command except where the rollout changed it).
    #[arg(long, value_enum, value_name = "LABELS", default_value_t = RolloutLabels::Sent)]
    #[serde(default)]
    pub bc_rollout_labels: RolloutLabels,
    /// With `--bc-teacher-policy FILE`: the teacher is that policy with every command above
    /// this (m/s^2) raised to full acceleration, driving behind the supervisor; the labels
    /// are its own commands, before the supervisor (use with `--bc-loss saturating`).
    #[arg(long, value_name = "MPS2", allow_hyphen_values = true)]
    #[serde(default)]
    pub bc_teacher_full_above: Option<f64>,
    /// `--bc-teacher-full-above`: the label of a raised command, `full` (full acceleration)
    /// or `bound` (what the supervisor sends for it).
    #[arg(long, value_enum, value_name = "LABELS", default_value_t = RaisedLabels::Full)]
    #[serde(default)]
    pub bc_raised_labels: RaisedLabels,
    /// Weight of the validation waves' mean length in the validation score (s of delay per
    /// step of mean length; 0: the score ignores the length).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    #[serde(default)]
    pub val_length_weight: f64,
    /// Validate on a sweep instead: bare and supervised at 600..4800 veh/h (every 600) and
    /// 1000 paper episodes, scored by the mean supervised delay first (use with
    /// `--val-window-s 600`; about 3 s per validation on this box).
    #[arg(long)]
    #[serde(default)]
    pub val_sweep: bool,
    /// Hidden width of the pair encoder of a fresh network (ignored with an initial file,
    /// whose network keeps its sizes). Wider layers cost inference time: `cargo bench
    /// --bench set_policy` times the shipped file's sizes.
    #[arg(long, value_name = "N", default_value_t = POLICY_SET_SIZES.encoder_hidden)]
    #[serde(default = "default_encoder_hidden")]
    pub set_encoder_hidden: usize,
    /// Embedding width (the encoder's output, pooled) of a fresh network.
    #[arg(long, value_name = "N", default_value_t = POLICY_SET_SIZES.embed)]
    #[serde(default = "default_embed")]
    pub set_embed: usize,
    /// Width of the head's two hidden layers of a fresh network.
    #[arg(long, value_name = "N", default_value_t = POLICY_SET_SIZES.head_hidden)]
    #[serde(default = "default_head_hidden")]
    pub set_head_hidden: usize,
}

fn default_encoder_hidden() -> usize {
    POLICY_SET_SIZES.encoder_hidden
}

fn default_embed() -> usize {
    POLICY_SET_SIZES.embed
}

fn default_head_hidden() -> usize {
    POLICY_SET_SIZES.head_hidden
}

impl TrafficTrainConfig {
    /// Network sizes of a fresh policy under these settings.
    pub fn fresh_sizes(&self) -> SetSizes {
        SetSizes {
            encoder_hidden: self.set_encoder_hidden,
            embed: self.set_embed,
            head_hidden: self.set_head_hidden,
            ..POLICY_SET_SIZES
        }
    }
}

/// Errors of set-policy training.
#[derive(Debug, thiserror::Error)]
pub enum TrafficTrainError {
    /// A log or checkpoint could not be read, parsed or written (path, then the cause).
    #[error("{0}: {1}")]
    File(String, String),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// The supervisor could not be made.
    #[error(transparent)]
    Supervisor(#[from] crate::control::supervisor::SupervisorError),
    /// A flow was refused.
    #[error(transparent)]
    Demand(#[from] crate::scenario::traffic::DemandError),
    /// An open-traffic run failed.
    #[error(transparent)]
    Traffic(#[from] crate::eval::traffic::TrafficEvalError),
    /// An episode evaluation failed.
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    /// Writing or checking the policy file failed.
    #[error(transparent)]
    Policy(#[from] crate::control::policy::PolicyFileError),
    /// A network failed its checks.
    #[error("network: {0}")]
    Network(#[from] crate::nn::NnError),
}

//! The training configuration: one struct, [`TrainConfig`], that is both the command line of
//! `crossway train` (clap `Args`) and the configuration recorded in checkpoints and, as
//! provenance, in policy files (serde). The paper's settings (Table III) are the defaults;
//! the options beyond the paper sit in their own groups ([`Exploration`], [`FollowingGuide`],
//! [`YieldGuide`]), each off by default.
//!
//! The recorded JSON is flat (the groups are flattened) and keeps the field names of earlier
//! files, so every shipped checkpoint still resumes. On `--resume` only the settings the user
//! gave on the command line replace the checkpoint's ([`TrainConfig::apply_given`]); the
//! settings that shape the run's state ([`FIXED_ON_RESUME`]) cannot change.

use crate::eval::VALIDATION_FIRST_SEED;
use crate::nn::AdamConfig;
use serde::{Deserialize, Serialize};

/// Training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Model-accelerated PPO (paper Algorithm 1): PPO plus a second update per iteration on
    /// virtual samples from the prior model.
    #[value(name = "ma-ppo")]
    MaPpo,
    /// Plain PPO on real samples only.
    #[value(name = "ppo")]
    Ppo,
}

impl Algo {
    /// Name as written on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ppo => "ppo",
            Algo::MaPpo => "ma-ppo",
        }
    }
}

/// Exploration beyond the paper's white Gaussian action noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = "Exploration (beyond the paper)")]
pub struct Exploration {
    /// Correlation of the exploration noise from one step to the next, in [0, 1), in real
    /// and virtual rollouts: z_t = rho z_(t-1) + sqrt(1 - rho^2) e_t, so every step's noise
    /// is still standard normal (paper: 0, white noise; 0.9 explores deviations lasting
    /// about a second).
    #[arg(long, value_name = "RHO", default_value_t = 0.0)]
    #[serde(default)]
    pub noise_correlation: f32,
}

/// The following guide (`learn::guide`): each iteration the policy's means of rear vehicles
/// that could not stop behind the vehicle ahead in their lane are regressed towards full
/// braking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = "Following guide (beyond the paper)")]
pub struct FollowingGuide {
    /// Weight of the following guide (paper: 0, off). With the yield guide on too, its rule
    /// flags join the yield guide's anchored update instead (only whether it is above 0
    /// matters then). See src/learn/guide.rs.
    #[arg(long = "guide-following", value_name = "WEIGHT", default_value_t = 0.0)]
    #[serde(default)]
    pub guide_coef: f32,
}

/// The yield guide (`learn::yield_guide`): each iteration the policy's mean actions are
/// rolled out on the prior model from real states; in states whose prediction collides, the
/// mean of the vehicle that should yield is regressed towards braking, the other means
/// anchored where they were.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = "Yield guide (beyond the paper)")]
pub struct YieldGuide {
    /// Weight of the yield guide (paper: 0, off). The vehicle that should yield is the one
    /// that can still stop short, else the one farther behind the conflict point. See
    /// src/learn/yield_guide.rs.
    #[arg(long = "guide-yield", value_name = "WEIGHT", default_value_t = 0.0)]
    #[serde(default)]
    pub yield_guide_coef: f32,
    /// Prediction horizon of the yield guide, in steps of 0.1 s.
    #[arg(
        long = "guide-yield-horizon",
        value_name = "STEPS",
        default_value_t = 30
    )]
    #[serde(default = "default_horizon_steps")]
    pub yield_guide_horizon_steps: u32,
    /// Real states per iteration the yield guide predicts from (drawn uniformly).
    #[arg(long = "guide-yield-states", value_name = "N", default_value_t = 8192)]
    #[serde(default = "default_states")]
    pub yield_guide_states: usize,
    /// Passes of the yield guide's regression per iteration over its predicted states, in
    /// minibatches of the global minibatch size.
    #[arg(long = "guide-yield-epochs", value_name = "N", default_value_t = 10)]
    #[serde(default = "default_epochs")]
    pub yield_guide_epochs: u32,
    /// Yield guide target: lower the flagged mean by this much (m/s^2) per iteration instead
    /// of pulling it to full braking (0: full braking).
    #[arg(long = "guide-yield-nudge", value_name = "MPS2", default_value_t = 0.0)]
    #[serde(default)]
    pub yield_guide_nudge_mps2: f32,
    /// The yield guide predicts with bodies this much longer (m) and half this much wider
    /// than they are, so that it also flags following closer than the noise allows.
    #[arg(long = "guide-yield-margin", value_name = "M", default_value_t = 0.0)]
    #[serde(default)]
    pub yield_guide_margin_m: f32,
}

fn default_horizon_steps() -> u32 {
    30
}

fn default_states() -> usize {
    8192
}

fn default_epochs() -> u32 {
    10
}

/// Every setting of a training run: the command line of `crossway train` and the
/// configuration recorded in checkpoints and policy files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct TrainConfig {
    /// Training algorithm.
    #[arg(long, value_enum)]
    pub algo: Algo,
    /// Run seed (network init, action noise, training episode draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Iterations of the run (the learning rate falls linearly to --lr-end over them).
    #[arg(long, default_value_t = 500)]
    pub iterations: u32,
    /// Parallel environments ("workers" in the paper).
    #[arg(long, default_value_t = 16)]
    pub workers: usize,
    /// Real steps per worker per iteration (B).
    #[arg(long, default_value_t = 2048)]
    pub steps_per_worker: usize,
    /// Minibatch per worker (MB; global minibatch = workers x this).
    #[arg(long = "minibatch", value_name = "MB", default_value_t = 64)]
    pub minibatch_per_worker: usize,
    /// Passes over each batch (U).
    #[arg(long, default_value_t = 10)]
    pub epochs: u32,
    /// Discount factor.
    #[arg(long, default_value_t = 0.99)]
    pub gamma: f64,
    /// GAE lambda.
    #[arg(long, default_value_t = 0.95)]
    pub gae_lambda: f64,
    /// PPO clip range.
    #[arg(long, default_value_t = 0.2)]
    pub clip_eps: f32,
    /// Learning rate at the start of the schedule (falls linearly to --lr-end).
    #[arg(long, default_value_t = 3e-4)]
    pub lr_start: f32,
    /// Learning rate reached after the last iteration.
    #[arg(long, default_value_t = 0.0)]
    pub lr_end: f32,
    /// Adam constants (policy and value have separate optimisers; not a flag).
    #[arg(skip = AdamConfig::default())]
    pub adam: AdamConfig,
    /// Global gradient-norm clip, per network, per minibatch step.
    #[arg(long, default_value_t = 0.5)]
    pub max_grad_norm: f32,
    /// Standardise the advantages (mean 0, std 1) over each whole batch before the update.
    #[arg(long, value_name = "BOOL", default_value_t = true, action = clap::ArgAction::Set)]
    pub normalize_advantages: bool,
    /// Entropy bonus coefficient (paper: 0).
    #[arg(long, default_value_t = 0.0)]
    pub entropy_coef: f32,
    /// Model rollout depth D (MA-PPO).
    #[arg(long, default_value_t = 50)]
    pub depth: u32,
    /// Buffer states extended per iteration (MA-PPO) [default: workers x steps per worker].
    #[arg(long, value_name = "N")]
    pub virtual_batch: Option<usize>,
    /// Most recent real states kept in the MA-PPO buffer [default: 8 x workers x steps per
    /// worker].
    #[arg(long, value_name = "N")]
    pub buffer_capacity: Option<usize>,
    /// Orthogonal-init gain of the policy's output layer.
    #[arg(long, default_value_t = 0.01)]
    pub policy_output_gain: f32,
    /// Orthogonal-init gain of the value's output layer.
    #[arg(long, default_value_t = 1.0)]
    pub value_output_gain: f32,
    /// Training episode seeds are drawn uniformly from [0, this); at most the first seed of
    /// the validation set (1000000).
    #[arg(long, value_name = "N", default_value_t = VALIDATION_FIRST_SEED)]
    pub train_seed_limit: u64,
    /// Iteration at which the linear learning-rate schedule starts at `lr_start` (a resumed
    /// run restarts it with `--restart-lr`; not a flag).
    #[arg(skip)]
    #[serde(default)]
    pub lr_schedule_start: u32,
    /// Exploration beyond the paper.
    #[command(flatten)]
    #[serde(flatten)]
    pub exploration: Exploration,
    /// The following guide.
    #[command(flatten)]
    #[serde(flatten)]
    pub following_guide: FollowingGuide,
    /// The yield guide.
    #[command(flatten)]
    #[serde(flatten)]
    pub yield_guide: YieldGuide,
}

/// Settings (recorded names, which are also the command line's argument ids) that shape the
/// state a checkpoint holds, so `--resume` refuses to change them.
pub const FIXED_ON_RESUME: [&str; 9] = [
    "algo",
    "seed",
    "workers",
    "steps_per_worker",
    "epochs",
    "minibatch_per_worker",
    "depth",
    "policy_output_gain",
    "value_output_gain",
];

/// Training options that earlier versions had and this one dropped (they did not help; see
/// policies/README.md): a checkpoint that used one cannot resume faithfully.
const REMOVED_OPTIONS: [&str; 2] = ["focus_failures", "replay_failures"];

/// Why a configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A setting is out of range.
    #[error("invalid training configuration: {0}")]
    Invalid(String),
    /// A setting the checkpoint fixes was given a different value on `--resume`.
    #[error("--{flag} cannot change on --resume (the checkpoint has {checkpoint}, the command gives {given})")]
    FixedOnResume {
        /// The setting, as on the command line.
        flag: String,
        /// The checkpoint's value.
        checkpoint: String,
        /// The value given.
        given: String,
    },
    /// A recorded configuration uses an option this code no longer has.
    #[error(
        "the recorded configuration uses {option} = {value}, an option this version no longer has"
    )]
    Removed {
        /// The option.
        option: String,
        /// Its recorded value.
        value: String,
    },
    /// The configuration could not be converted (a bug, or a corrupt record).
    #[error("training configuration: {0}")]
    Serde(String),
}

impl TrainConfig {
    /// The paper's Table III settings for `algo` with this project's stated choices (the
    /// command line's defaults).
    pub fn paper(algo: Algo) -> Self {
        Self {
            algo,
            seed: 1,
            iterations: 500,
            workers: 16,
            steps_per_worker: 2048,
            minibatch_per_worker: 64,
            epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_eps: 0.2,
            lr_start: 3e-4,
            lr_end: 0.0,
            adam: AdamConfig::default(),
            max_grad_norm: 0.5,
            normalize_advantages: true,
            entropy_coef: 0.0,
            depth: 50,
            virtual_batch: None,
            buffer_capacity: None,
            policy_output_gain: 0.01,
            value_output_gain: 1.0,
            train_seed_limit: VALIDATION_FIRST_SEED,
            lr_schedule_start: 0,
            exploration: Exploration {
                noise_correlation: 0.0,
            },
            following_guide: FollowingGuide { guide_coef: 0.0 },
            yield_guide: YieldGuide {
                yield_guide_coef: 0.0,
                yield_guide_horizon_steps: default_horizon_steps(),
                yield_guide_states: default_states(),
                yield_guide_epochs: default_epochs(),
                yield_guide_nudge_mps2: 0.0,
                yield_guide_margin_m: 0.0,
            },
        }
    }

    /// The same with the sizes left to their defaults written out (what is recorded).
    pub fn resolved(mut self) -> Self {
        self.virtual_batch = Some(self.virtual_batch());
        self.buffer_capacity = Some(self.buffer_capacity());
        self
    }

    /// Buffer states extended per iteration (default: one batch).
    pub fn virtual_batch(&self) -> usize {
        self.virtual_batch.unwrap_or(self.batch())
    }

    /// States kept in the MA-PPO buffer (default: eight batches).
    pub fn buffer_capacity(&self) -> usize {
        self.buffer_capacity.unwrap_or(8 * self.batch())
    }

    /// Global minibatch size (`workers * minibatch_per_worker`).
    pub fn global_minibatch(&self) -> usize {
        self.workers * self.minibatch_per_worker
    }

    /// Real samples per iteration (`workers * steps_per_worker`).
    pub fn batch(&self) -> usize {
        self.workers * self.steps_per_worker
    }

    /// Learning rate of iteration `it` (0-based): linear from `lr_start` at
    /// `lr_schedule_start` to `lr_end` at `iterations`.
    pub fn learning_rate(&self, it: u32) -> f32 {
        let span = self
            .iterations
            .saturating_sub(self.lr_schedule_start)
            .max(1);
        let frac = f64::from(it.saturating_sub(self.lr_schedule_start)) / f64::from(span);
        (f64::from(self.lr_start)
            + (f64::from(self.lr_end) - f64::from(self.lr_start)) * frac.min(1.0)) as f32
    }

    /// Checks ranges (the trainer's; loading a policy file never runs them).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let y = &self.yield_guide;
        let checks: [(bool, &str); 17] = [
            (self.iterations > 0, "iterations must be > 0"),
            (self.workers > 0, "workers must be > 0"),
            (self.steps_per_worker > 0, "steps_per_worker must be > 0"),
            (
                self.minibatch_per_worker > 0 && self.minibatch_per_worker <= self.steps_per_worker,
                "minibatch_per_worker must be in 1..=steps_per_worker",
            ),
            (self.epochs > 0, "epochs must be > 0"),
            ((0.0..=1.0).contains(&self.gamma), "gamma must be in [0, 1]"),
            (
                (0.0..=1.0).contains(&self.gae_lambda),
                "gae_lambda must be in [0, 1]",
            ),
            (
                self.clip_eps > 0.0 && self.clip_eps < 1.0,
                "clip_eps must be in (0, 1)",
            ),
            (
                self.lr_start.is_finite() && self.lr_start > 0.0 && self.lr_end >= 0.0,
                "learning rates must be finite, lr_start > 0, lr_end >= 0",
            ),
            (
                self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0,
                "max_grad_norm must be > 0",
            ),
            (self.entropy_coef.is_finite(), "entropy_coef must be finite"),
            (
                self.algo == Algo::Ppo
                    || (self.depth > 0 && self.virtual_batch() > 0 && self.buffer_capacity() > 0),
                "MA-PPO needs depth, virtual_batch and buffer_capacity > 0",
            ),
            (
                self.policy_output_gain.is_finite() && self.value_output_gain.is_finite(),
                "output gains must be finite",
            ),
            (
                self.train_seed_limit > 0 && self.train_seed_limit <= VALIDATION_FIRST_SEED,
                "training seeds must stay below the validation set (train_seed_limit in 1..=1000000)",
            ),
            (
                self.following_guide.guide_coef.is_finite()
                    && self.following_guide.guide_coef >= 0.0,
                "guide_coef must be >= 0",
            ),
            (
                y.yield_guide_coef.is_finite()
                    && y.yield_guide_coef >= 0.0
                    && y.yield_guide_horizon_steps > 0
                    && y.yield_guide_states > 0
                    && y.yield_guide_epochs > 0
                    && y.yield_guide_nudge_mps2.is_finite()
                    && y.yield_guide_margin_m.is_finite()
                    && y.yield_guide_margin_m >= 0.0,
                "yield_guide_coef must be >= 0, its horizon, state count and epochs > 0",
            ),
            (
                (0.0..1.0).contains(&self.exploration.noise_correlation),
                "noise_correlation must be in [0, 1)",
            ),
        ];
        if let Some((_, msg)) = checks.iter().find(|(ok, _)| !ok) {
            return Err(ConfigError::Invalid((*msg).to_string()));
        }
        if self.lr_schedule_start >= self.iterations {
            return Err(ConfigError::Invalid(
                "the learning-rate schedule must start before the last iteration".into(),
            ));
        }
        Ok(())
    }

    /// Reads a recorded configuration (a checkpoint's), refusing one that used a removed
    /// option.
    pub fn from_recorded(value: &serde_json::Value) -> Result<Self, ConfigError> {
        for option in REMOVED_OPTIONS {
            if let Some(v) = value.get(option).filter(|v| v.as_f64() != Some(0.0)) {
                return Err(ConfigError::Removed {
                    option: option.into(),
                    value: v.to_string(),
                });
            }
        }
        serde_json::from_value(value.clone()).map_err(|e| ConfigError::Serde(e.to_string()))
    }

    /// Replaces this (a checkpoint's) configuration's settings named in `given` (recorded
    /// names, which are the command line's argument ids; other names are ignored) by their
    /// values in `cli`. A setting of [`FIXED_ON_RESUME`] given with a different value is an
    /// error.
    pub fn apply_given<S: AsRef<str>>(
        &mut self,
        cli: &TrainConfig,
        given: &[S],
    ) -> Result<(), ConfigError> {
        let to_value = |c: &TrainConfig| {
            serde_json::to_value(c).map_err(|e| ConfigError::Serde(e.to_string()))
        };
        let (mut mine, theirs) = (to_value(self)?, to_value(cli)?);
        let (Some(mine_map), Some(theirs_map)) = (mine.as_object_mut(), theirs.as_object()) else {
            return Err(ConfigError::Serde("not an object".into()));
        };
        for key in given.iter().map(AsRef::as_ref) {
            let Some(new) = theirs_map.get(key) else {
                continue;
            };
            let old = mine_map
                .get(key)
                .cloned()
                .unwrap_or(serde_json::Value::Null);
            if FIXED_ON_RESUME.contains(&key) && old != *new {
                return Err(ConfigError::FixedOnResume {
                    flag: key.replace('_', "-"),
                    checkpoint: old.to_string(),
                    given: new.to_string(),
                });
            }
            mine_map.insert(key.to_string(), new.clone());
        }
        *self = serde_json::from_value(mine).map_err(|e| ConfigError::Serde(e.to_string()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        config: TrainConfig,
    }

    fn parse(args: &[&str]) -> TrainConfig {
        let argv = std::iter::once("train").chain(args.iter().copied());
        Cli::try_parse_from(argv).expect("parses").config
    }

    #[test]
    fn the_command_lines_defaults_are_the_papers_settings() {
        assert_eq!(
            parse(&["--algo", "ma-ppo"]),
            TrainConfig::paper(Algo::MaPpo)
        );
        assert_eq!(parse(&["--algo", "ppo"]), TrainConfig::paper(Algo::Ppo));
        let c = parse(&["--algo", "ppo", "--guide-yield", "0.5", "--minibatch", "8"]);
        assert_eq!(
            (c.yield_guide.yield_guide_coef, c.minibatch_per_worker),
            (0.5, 8)
        );
    }

    #[test]
    fn the_recorded_layout_is_flat_with_the_earlier_names() {
        let v = serde_json::to_value(TrainConfig::paper(Algo::MaPpo).resolved()).expect("json");
        for key in [
            "noise_correlation",
            "guide_coef",
            "yield_guide_coef",
            "yield_guide_horizon_steps",
            "yield_guide_states",
            "yield_guide_epochs",
            "yield_guide_nudge_mps2",
            "yield_guide_margin_m",
            "virtual_batch",
            "buffer_capacity",
        ] {
            assert!(v.get(key).is_some_and(|x| !x.is_null()), "{key} in {v}");
        }
        assert_eq!(v["virtual_batch"], 16 * 2048);
        assert_eq!(v["buffer_capacity"], 8 * 16 * 2048);
    }

    #[test]
    fn every_argument_id_is_a_recorded_name() {
        use clap::CommandFactory;
        let v = serde_json::to_value(TrainConfig::paper(Algo::MaPpo).resolved()).expect("json");
        for arg in Cli::command().get_arguments() {
            let id = arg.get_id().as_str();
            assert!(v.get(id).is_some(), "argument {id} has no recorded field");
        }
        for key in FIXED_ON_RESUME {
            assert!(v.get(key).is_some(), "{key}");
        }
    }

    #[test]
    fn old_records_without_the_later_fields_load_with_the_papers_defaults() {
        let mut v = serde_json::to_value(TrainConfig::paper(Algo::Ppo).resolved()).expect("json");
        if let Some(m) = v.as_object_mut() {
            m.retain(|k, _| !k.starts_with("yield_guide") && k != "guide_coef");
            m.remove("noise_correlation");
            m.remove("lr_schedule_start");
            m.insert("focus_failures".into(), 0.0.into());
            m.insert("failure_window".into(), 30.into());
        }
        let c = TrainConfig::from_recorded(&v).expect("old layout loads");
        assert_eq!(c, TrainConfig::paper(Algo::Ppo).resolved());
        v["replay_failures"] = 0.5.into();
        let e = TrainConfig::from_recorded(&v).unwrap_err();
        assert!(e.to_string().contains("replay_failures"), "{e}");
    }

    #[test]
    fn only_the_given_settings_replace_a_checkpoints() {
        let mut ckpt = TrainConfig::paper(Algo::MaPpo).resolved();
        ckpt.entropy_coef = 0.01;
        ckpt.yield_guide.yield_guide_coef = 1.0;
        let cli = parse(&[
            "--algo",
            "ma-ppo",
            "--guide-yield-margin",
            "0.3",
            "--workers",
            "16",
        ]);
        let mut c = ckpt.clone();
        c.apply_given(&cli, &["algo", "yield_guide_margin_m", "workers", "out"])
            .expect("applies");
        assert_eq!(
            (c.entropy_coef, c.yield_guide.yield_guide_coef),
            (0.01, 1.0)
        );
        assert_eq!(c.yield_guide.yield_guide_margin_m, 0.3);
        // A fixed setting given with another value is refused.
        let cli = parse(&["--algo", "ma-ppo", "--epochs", "3"]);
        let e = ckpt.clone().apply_given(&cli, &["epochs"]).unwrap_err();
        assert!(e.to_string().contains("--epochs cannot change"), "{e}");
    }

    #[test]
    fn learning_rate_falls_linearly_from_the_schedule_start() {
        let mut c = TrainConfig::paper(Algo::MaPpo);
        c.iterations = 100;
        assert_eq!(c.learning_rate(0), c.lr_start);
        assert!((c.learning_rate(50) - c.lr_start / 2.0).abs() < 1e-9);
        c.lr_start = 1e-4;
        c.lr_schedule_start = 80;
        c.iterations = 120;
        assert!(c.validate().is_ok());
        assert_eq!(c.learning_rate(80), 1e-4);
        assert!((c.learning_rate(100) - 5e-5).abs() < 1e-9);
        assert_eq!(c.learning_rate(130), 0.0);
        c.lr_schedule_start = 120;
        assert!(c.validate().is_err());
        c.lr_schedule_start = 0;
        c.train_seed_limit = 2_000_000;
        assert!(c.validate().unwrap_err().to_string().contains("validation"));
    }
}

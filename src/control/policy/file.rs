//! The policy file (JSON via `serde_json`): the network, its observation normalisation, what it
//! was trained on and how, where it came from, and how it did on the held-out set.
//!
//! [`PolicyFile::load`] checks every part against what this code and the running scenario
//! expect and refuses a corrupt or mismatching file with a clear message; it never panics.

use super::observation::{ACTION_DIM, LEFT_D_M, LEFT_SPEED_MPS, OBS_DIM};
use crate::nn::{AdamConfig, Mlp, NnError, Normalizer};
use crate::scenario::{WorldParams, SLOT_ROUTES};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Value of the `format` field.
pub const POLICY_FORMAT: &str = "crossway-policy";
/// Version of the layout written by this code (loading accepts exactly this one).
pub const POLICY_FORMAT_VERSION: u32 = 1;
/// Layer widths of the policy network (paper Section V-A).
pub const POLICY_SIZES: [usize; 4] = [OBS_DIM, 128, 128, 2 * ACTION_DIM];
/// Layer widths of the value network.
pub const VALUE_SIZES: [usize; 4] = [OBS_DIM, 128, 128, 1];

/// Training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Proximal policy optimisation on real samples only.
    Ppo,
    /// PPO plus a second update per iteration on virtual samples from the prior model.
    MaPpo,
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

/// How the observation vector is laid out (checked against this code on load).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservationLayout {
    /// Route name of each slot, in order.
    pub slots: Vec<String>,
    /// Per-slot entries, in order.
    pub per_slot: Vec<String>,
    /// `d` of a slot whose vehicle left (m).
    pub left_d_m: f32,
    /// `v` of a slot whose vehicle left (m/s).
    pub left_speed_mps: f32,
}

impl ObservationLayout {
    /// The layout this code produces.
    pub fn current() -> Self {
        Self {
            slots: SLOT_ROUTES.iter().map(|r| r.name().to_string()).collect(),
            per_slot: vec!["d_m".into(), "speed_mps".into()],
            left_d_m: LEFT_D_M,
            left_speed_mps: LEFT_SPEED_MPS,
        }
    }
}

/// Every hyperparameter of a training run (also the trainer's configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hyperparameters {
    /// PPO or MA-PPO.
    pub algo: Algo,
    /// Seed of network initialisation, action noise and training episode draws.
    pub seed: u64,
    /// Iterations of the run (the learning rate reaches 0 at the end of the last one).
    pub iterations: u32,
    /// Environments stepped in parallel ("workers" in the paper).
    pub workers: usize,
    /// Real steps per worker per iteration (`B`).
    pub steps_per_worker: usize,
    /// Minibatch size per worker (`MB`); the global minibatch is `workers * minibatch_per_worker`.
    pub minibatch_per_worker: usize,
    /// Passes over each batch (`U`).
    pub epochs: u32,
    /// Discount factor.
    pub gamma: f64,
    /// GAE lambda.
    pub gae_lambda: f64,
    /// PPO clip range.
    pub clip_eps: f32,
    /// Learning rate at the first iteration (falls linearly to `lr_end`).
    pub lr_start: f32,
    /// Learning rate reached after the last iteration.
    pub lr_end: f32,
    /// Adam constants (policy and value have separate optimisers).
    pub adam: AdamConfig,
    /// Global gradient-norm clip, per network, per minibatch step.
    pub max_grad_norm: f32,
    /// Advantages standardised (mean 0, std 1) over each whole batch before the update.
    pub normalize_advantages: bool,
    /// Entropy bonus coefficient.
    pub entropy_coef: f32,
    /// Model rollout depth `D` (MA-PPO).
    pub depth: u32,
    /// Buffer states extended per iteration (MA-PPO; the paper uses `B` per worker).
    pub virtual_batch: usize,
    /// Most recent real states kept in the MA-PPO buffer.
    pub buffer_capacity: usize,
    /// Orthogonal-init gain of the policy's output layer.
    pub policy_output_gain: f32,
    /// Orthogonal-init gain of the value's output layer.
    pub value_output_gain: f32,
    /// Training episode seeds are drawn uniformly from `[0, train_seed_limit)`.
    pub train_seed_limit: u64,
    /// Fraction of MA-PPO's virtual batch drawn from real states that preceded a collision
    /// (within `failure_window` steps); 0 is the paper's uniform draw from the buffer.
    #[serde(default)]
    pub focus_failures: f64,
    /// Steps before a collision whose states count as preceding it (`focus_failures`).
    #[serde(default = "default_failure_window")]
    pub failure_window: u32,
    /// Iteration at which the linear learning-rate schedule starts at `lr_start` (it reaches
    /// `lr_end` after `iterations`); a resumed run may restart the schedule here.
    #[serde(default)]
    pub lr_schedule_start: u32,
    /// Correlation `rho` of the exploration noise from one step to the next, in real and
    /// virtual rollouts: `z_t = rho z_(t-1) + sqrt(1 - rho^2) e_t`, so every step's noise is
    /// still standard normal and the log-probabilities are the policy's; 0 is the paper's
    /// white noise. Correlated noise explores sustained deviations (braking for a second,
    /// not for a step).
    #[serde(default)]
    pub noise_correlation: f32,
    /// Weight of the following guide (`learn::guide`): each iteration the policy's means of
    /// rear vehicles that could not stop behind the vehicle ahead in their lane are
    /// regressed towards full braking; 0 (the paper) turns it off. With the yield guide on
    /// too, this rule's flags join the yield guide's anchored update on its states instead
    /// (and only whether this weight is above 0 matters).
    #[serde(default)]
    pub guide_coef: f32,
    /// Weight of the yield guide (`learn::yield_guide`): each iteration the policy's mean
    /// actions are rolled out on the prior model from real states, and in states whose
    /// prediction collides the mean of the vehicle that should yield is regressed towards
    /// braking, the other means anchored; 0 (the paper) turns it off.
    #[serde(default)]
    pub yield_guide_coef: f32,
    /// Prediction horizon of the yield guide (steps of 0.1 s).
    #[serde(default = "default_yield_guide_horizon")]
    pub yield_guide_horizon_steps: u32,
    /// Real states per iteration the yield guide predicts from (drawn uniformly).
    #[serde(default = "default_yield_guide_states")]
    pub yield_guide_states: usize,
    /// Passes of the yield guide's regression per iteration over its predicted states, in
    /// minibatches of `global_minibatch` states (as PPO's update).
    #[serde(default = "default_yield_guide_epochs")]
    pub yield_guide_epochs: u32,
    /// Yield guide target: 0 is full braking; above 0 the flagged mean lowered by this much
    /// (m/s^2) per iteration.
    #[serde(default)]
    pub yield_guide_nudge_mps2: f32,
    /// The yield guide predicts with bodies this much longer (m) and half this much wider
    /// than they are, so that it also flags following closer than the noise allows.
    #[serde(default)]
    pub yield_guide_margin_m: f32,
    /// Probability that a new training episode replays the initial state of one of its
    /// worker's recent failed episodes (prioritised replay of hard initial states; 0, the
    /// paper, draws every episode fresh). Training success figures then count replays.
    #[serde(default)]
    pub replay_failures: f64,
}

fn default_yield_guide_epochs() -> u32 {
    10
}

fn default_yield_guide_horizon() -> u32 {
    30
}

fn default_yield_guide_states() -> usize {
    8192
}

fn default_failure_window() -> u32 {
    30
}

impl Hyperparameters {
    /// The paper's Table III settings for `algo` with this project's stated choices.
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
            virtual_batch: 16 * 2048,
            buffer_capacity: 8 * 16 * 2048,
            policy_output_gain: 0.01,
            value_output_gain: 1.0,
            train_seed_limit: 1_000_000,
            focus_failures: 0.0,
            failure_window: default_failure_window(),
            lr_schedule_start: 0,
            noise_correlation: 0.0,
            guide_coef: 0.0,
            yield_guide_coef: 0.0,
            yield_guide_horizon_steps: default_yield_guide_horizon(),
            yield_guide_states: default_yield_guide_states(),
            yield_guide_epochs: default_yield_guide_epochs(),
            yield_guide_nudge_mps2: 0.0,
            yield_guide_margin_m: 0.0,
            replay_failures: 0.0,
        }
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

    /// Checks ranges; returns what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let checks: [(bool, &str); 20] = [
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
                    || (self.depth > 0 && self.virtual_batch > 0 && self.buffer_capacity > 0),
                "MA-PPO needs depth, virtual_batch and buffer_capacity > 0",
            ),
            (
                self.policy_output_gain.is_finite() && self.value_output_gain.is_finite(),
                "output gains must be finite",
            ),
            (
                self.train_seed_limit > 0 && self.train_seed_limit <= 1_000_000,
                "training seeds must stay below the held-out range (limit in 1..=1000000)",
            ),
            (
                (0.0..=1.0).contains(&self.focus_failures) && self.failure_window > 0,
                "focus_failures must be in [0, 1] and failure_window > 0",
            ),
            (
                self.guide_coef.is_finite() && self.guide_coef >= 0.0,
                "guide_coef must be >= 0",
            ),
            (
                self.yield_guide_coef.is_finite()
                    && self.yield_guide_coef >= 0.0
                    && self.yield_guide_horizon_steps > 0
                    && self.yield_guide_states > 0
                    && self.yield_guide_epochs > 0
                    && self.yield_guide_nudge_mps2.is_finite()
                    && self.yield_guide_margin_m.is_finite()
                    && self.yield_guide_margin_m >= 0.0,
                "yield_guide_coef must be >= 0, its horizon, state count and epochs > 0",
            ),
            (
                (0.0..=1.0).contains(&self.replay_failures),
                "replay_failures must be in [0, 1]",
            ),
            (
                (0.0..1.0).contains(&self.noise_correlation),
                "noise_correlation must be in [0, 1)",
            ),
            (
                self.lr_schedule_start < self.iterations,
                "the learning-rate schedule must start before the last iteration",
            ),
        ];
        match checks.iter().find(|(ok, _)| !ok) {
            Some((_, msg)) => Err((*msg).to_string()),
            None => Ok(()),
        }
    }

    /// Global minibatch size (`workers * minibatch_per_worker`).
    pub fn global_minibatch(&self) -> usize {
        self.workers * self.minibatch_per_worker
    }

    /// Real samples per iteration (`workers * steps_per_worker`).
    pub fn batch(&self) -> usize {
        self.workers * self.steps_per_worker
    }
}

/// Where a policy came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The exact command line (argv) of the training run that wrote the file.
    pub command: Vec<String>,
    /// Command lines of earlier segments when the run was resumed from checkpoints.
    #[serde(default)]
    pub earlier_commands: Vec<Vec<String>>,
    /// `git rev-parse HEAD` of the code, or "unknown".
    pub git_rev: String,
    /// Whether the work tree had uncommitted changes.
    pub git_dirty: bool,
    /// Worker threads used.
    pub threads: usize,
    /// Wall time of training (s), over all resumed segments.
    pub wall_s: f64,
    /// Iterations completed.
    pub iterations_done: u32,
    /// Real environment steps used.
    pub real_samples: u64,
    /// Virtual (model) steps used.
    pub virtual_samples: u64,
    /// Time the file was written (s since the Unix epoch, system clock).
    pub written_unix_s: u64,
}

/// Figures of the policy (mean action) on an evaluation set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalFigures {
    /// First seed of the set.
    pub first_seed: u64,
    /// Episodes.
    pub episodes: u32,
    /// Fraction of episodes ending in success.
    pub success_rate: f64,
    /// Fraction ending in a collision.
    pub collision_rate: f64,
    /// Fraction ending in a timeout.
    pub timeout_rate: f64,
    /// Mean episode length over successful episodes (steps).
    pub mean_episode_length: f64,
    /// Mean over successful episodes of length / free-flow bound.
    pub mean_length_ratio_free_flow: f64,
}

/// Network details needed to rebuild and interpret it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkInfo {
    /// Hidden activation.
    pub hidden_activation: String,
    /// Initialisation used.
    pub init: String,
    /// Meaning of the outputs.
    pub head: String,
    /// Range the raw log-std outputs are clamped to.
    pub log_std_range: [f32; 2],
}

impl NetworkInfo {
    /// The description of this code's networks.
    pub fn current() -> Self {
        Self {
            hidden_activation: crate::nn::mlp_file::HIDDEN_ACTIVATION.into(),
            init: "orthogonal, hidden gain sqrt(2), zero biases".into(),
            head: "diagonal Gaussian: 8 means then 8 log-stds; deployment uses the means".into(),
            log_std_range: [
                crate::nn::gaussian::LOG_STD_MIN,
                crate::nn::gaussian::LOG_STD_MAX,
            ],
        }
    }
}

/// The whole policy file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Always [`POLICY_FORMAT`].
    pub format: String,
    /// Layout version, [`POLICY_FORMAT_VERSION`].
    pub format_version: u32,
    /// Observation layout.
    pub observation: ObservationLayout,
    /// Scenario parameters trained on.
    pub world: WorldParams,
    /// Network description.
    pub network: NetworkInfo,
    /// Policy network 16-128-128-16.
    pub policy: Mlp,
    /// Observation normaliser (frozen).
    pub obs_normalizer: Normalizer,
    /// All hyperparameters.
    pub hyperparameters: Hyperparameters,
    /// Command, revision, wall time and sample counts.
    pub provenance: Provenance,
    /// Figures on the default held-out set (None before evaluation).
    pub evaluation: Option<EvalFigures>,
}

/// Why a policy file was refused.
#[derive(Debug, thiserror::Error)]
pub enum PolicyFileError {
    /// Reading or writing failed.
    #[error("policy file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid JSON of the policy layout (includes corrupt weights and normaliser).
    #[error("policy file {path}: not a valid policy file: {source}")]
    Parse {
        /// File path.
        path: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A field does not match what this code or the running scenario expects.
    #[error("policy file {path}: {what} mismatch: file has {file}, expected {expected}")]
    Mismatch {
        /// File path.
        path: String,
        /// Which field.
        what: String,
        /// Value in the file.
        file: String,
        /// Value expected.
        expected: String,
    },
    /// A field is out of range.
    #[error("policy file {path}: invalid {what}: {reason}")]
    Invalid {
        /// File path.
        path: String,
        /// Which field.
        what: String,
        /// What is wrong.
        reason: String,
    },
    /// A network-level check failed.
    #[error("policy file {path}: {source}")]
    Network {
        /// File path.
        path: String,
        /// Cause.
        source: NnError,
    },
}

impl PolicyFile {
    /// Reads and checks a policy file against the running scenario `world`.
    pub fn load(path: &Path, world: &WorldParams) -> Result<Self, PolicyFileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PolicyFileError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_json(&text, &p, world)
    }

    /// Parses and checks policy JSON (`origin` names it in messages).
    pub fn from_json(
        text: &str,
        origin: &str,
        world: &WorldParams,
    ) -> Result<Self, PolicyFileError> {
        // Check the header first so an unrelated or future file gets a precise message.
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            format_version: Option<u32>,
        }
        let parse = |source| PolicyFileError::Parse {
            path: origin.to_string(),
            source,
        };
        let header: Header = serde_json::from_str(text).map_err(parse)?;
        let mismatch = |what: &str, file: String, expected: String| PolicyFileError::Mismatch {
            path: origin.to_string(),
            what: what.to_string(),
            file,
            expected,
        };
        if header.format.as_deref() != Some(POLICY_FORMAT) {
            return Err(mismatch(
                "format",
                format!("{:?}", header.format),
                format!("{POLICY_FORMAT:?}"),
            ));
        }
        if header.format_version != Some(POLICY_FORMAT_VERSION) {
            return Err(mismatch(
                "format_version",
                format!("{:?}", header.format_version),
                POLICY_FORMAT_VERSION.to_string(),
            ));
        }
        let file: PolicyFile = serde_json::from_str(text).map_err(parse)?;
        file.check(origin, world)?;
        Ok(file)
    }

    /// Checks the parsed file against this code and the running scenario.
    pub fn check(&self, origin: &str, world: &WorldParams) -> Result<(), PolicyFileError> {
        let mismatch = |what: &str, file: String, expected: String| PolicyFileError::Mismatch {
            path: origin.to_string(),
            what: what.to_string(),
            file,
            expected,
        };
        let invalid = |what: &str, reason: String| PolicyFileError::Invalid {
            path: origin.to_string(),
            what: what.to_string(),
            reason,
        };
        let layout = ObservationLayout::current();
        if self.observation != layout {
            return Err(mismatch(
                "observation layout",
                format!("{:?}", self.observation),
                format!("{layout:?}"),
            ));
        }
        if self.world != *world {
            return Err(mismatch(
                "scenario parameters",
                format!("{:?}", self.world),
                format!("{world:?}"),
            ));
        }
        let net = NetworkInfo::current();
        if self.network.hidden_activation != net.hidden_activation
            || self.network.log_std_range != net.log_std_range
        {
            return Err(mismatch(
                "network",
                format!("{:?}", self.network),
                format!("{net:?}"),
            ));
        }
        if self.policy.sizes() != POLICY_SIZES {
            return Err(mismatch(
                "policy layer sizes",
                format!("{:?}", self.policy.sizes()),
                format!("{POLICY_SIZES:?}"),
            ));
        }
        if self.obs_normalizer.dim() != OBS_DIM {
            return Err(mismatch(
                "normaliser width",
                self.obs_normalizer.dim().to_string(),
                OBS_DIM.to_string(),
            ));
        }
        self.hyperparameters
            .validate()
            .map_err(|reason| invalid("hyperparameters", reason))?;
        let pv = &self.provenance;
        if pv.command.is_empty() {
            return Err(invalid("provenance", "empty command".into()));
        }
        let rev_ok = pv.git_rev == "unknown"
            || (pv.git_rev.len() == 40 && pv.git_rev.chars().all(|c| c.is_ascii_hexdigit()));
        if !rev_ok {
            return Err(invalid(
                "provenance",
                format!("git_rev {:?} is not a commit id", pv.git_rev),
            ));
        }
        if !(pv.wall_s.is_finite() && pv.wall_s >= 0.0) {
            return Err(invalid("provenance", format!("wall_s {}", pv.wall_s)));
        }
        if let Some(e) = &self.evaluation {
            let rates = [e.success_rate, e.collision_rate, e.timeout_rate];
            if rates.iter().any(|r| !(0.0..=1.0).contains(r)) || !e.mean_episode_length.is_finite()
            {
                return Err(invalid("evaluation", format!("{e:?}")));
            }
        }
        Ok(())
    }

    /// Writes the file (pretty JSON) via a temporary file and a rename, so a reader never sees
    /// half a file.
    pub fn save(&self, path: &Path) -> Result<(), PolicyFileError> {
        let p = path.display().to_string();
        let text = serde_json::to_string_pretty(self).map_err(|source| PolicyFileError::Parse {
            path: p.clone(),
            source,
        })?;
        write_atomic(path, text.as_bytes())
            .map_err(|source| PolicyFileError::Io { path: p, source })
    }
}

/// Writes `bytes` to `path` through `path.tmp` and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learning_rate_falls_linearly_from_the_schedule_start() {
        let mut hp = Hyperparameters::paper(Algo::MaPpo);
        hp.iterations = 100;
        assert_eq!(hp.learning_rate(0), hp.lr_start);
        assert!((hp.learning_rate(50) - hp.lr_start / 2.0).abs() < 1e-9);
        hp.lr_start = 1e-4;
        hp.lr_schedule_start = 80;
        hp.iterations = 120;
        assert!(hp.validate().is_ok());
        assert_eq!(hp.learning_rate(80), 1e-4);
        assert!((hp.learning_rate(100) - 5e-5).abs() < 1e-9);
        assert_eq!(hp.learning_rate(130), 0.0);
        hp.lr_schedule_start = 120;
        assert!(hp.validate().is_err());
    }

    #[test]
    fn files_without_the_new_fields_load_with_the_papers_defaults() {
        let mut v = serde_json::to_value(Hyperparameters::paper(Algo::Ppo)).unwrap_or_default();
        if let Some(m) = v.as_object_mut() {
            m.remove("focus_failures");
            m.remove("failure_window");
            m.remove("lr_schedule_start");
            m.remove("noise_correlation");
            m.remove("guide_coef");
            m.remove("yield_guide_coef");
            m.remove("yield_guide_horizon_steps");
            m.remove("yield_guide_states");
            m.remove("yield_guide_epochs");
            m.remove("yield_guide_nudge_mps2");
            m.remove("yield_guide_margin_m");
            m.remove("replay_failures");
        }
        let hp: Hyperparameters = serde_json::from_value(v).expect("old layout loads");
        assert_eq!(hp, Hyperparameters::paper(Algo::Ppo));
    }
}

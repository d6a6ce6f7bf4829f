//! Learning: PPO and MA-PPO (paper Sections II-III, Algorithm 1) training the policy that
//! the `policy` controller runs.
//!
//! - [`rollout`]: real-environment workers, samples with the stochastic policy;
//! - [`gae`]: advantages and value targets (timeouts bootstrap, they are not terminal);
//! - [`ppo`]: the clipped-surrogate / value update over minibatches, split over threads;
//! - [`buffer`] and [`model`]: MA-PPO's buffer of real states and its batched virtual
//!   rollouts on the prior model;
//! - [`config`]: the training configuration, command line and record in one struct;
//! - [`trainer`]: the iteration loop, the per-iteration log, checkpoints and the policy file;
//! - [`noise`]: exploration noise, white or correlated across steps;
//! - [`guide`] and [`yield_guide`]: the two guides beyond the paper;
//! - [`evaluate`]: the validation-set figures (through `eval`) written into the policy file.

pub mod buffer;
pub mod config;
pub mod evaluate;
pub mod gae;
pub mod guide;
pub mod model;
pub mod noise;
pub mod ppo;
pub mod rollout;
pub mod seeds;
pub mod traffic;
pub mod trainer;
pub mod yield_guide;

#[cfg(test)]
mod tests;

pub use config::{Algo, ConfigError, Exploration, FollowingGuide, TrainConfig, YieldGuide};
pub use trainer::{IterationRecord, TrainOptions, Trainer};

/// Errors of training, checkpoints and logs.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A checkpoint is not valid JSON of the expected layout.
    #[error("checkpoint {path}: {source}")]
    Checkpoint {
        /// File path.
        path: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A checkpoint does not fit the requested run.
    #[error("checkpoint {path}: {reason}")]
    CheckpointMismatch {
        /// File path.
        path: String,
        /// What does not fit.
        reason: String,
    },
    /// A training configuration was refused (out of range, or a change `--resume` cannot
    /// make).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The validation-set evaluation failed.
    #[error("validation-set evaluation: {0}")]
    Eval(#[from] crate::eval::EvalError),
    /// Writing the policy file failed.
    #[error(transparent)]
    Policy(#[from] crate::control::policy::PolicyFileError),
    /// A network in a checkpoint failed its checks.
    #[error("checkpoint network: {0}")]
    Network(#[from] crate::nn::NnError),
}

//! Learning: PPO and MA-PPO (paper Sections II-III, Algorithm 1) training the policy that
//! the `policy` controller runs.
//!
//! - [`rollout`]: real-environment workers, samples with the stochastic policy;
//! - [`gae`]: advantages and value targets (timeouts bootstrap, they are not terminal);
//! - [`ppo`]: the clipped-surrogate / value update over minibatches, split over threads;
//! - [`buffer`] and [`model`]: MA-PPO's buffer of real states and its batched virtual
//!   rollouts on the prior model;
//! - [`trainer`]: the iteration loop, the per-iteration log, checkpoints and the policy file;
//! - [`noise`]: exploration noise, white or correlated across steps;
//! - [`evaluate`]: the held-out check written into the policy file.

pub mod buffer;
pub mod evaluate;
pub mod gae;
pub mod guide;
pub mod model;
pub mod noise;
pub mod ppo;
pub mod rollout;
pub mod seeds;
pub mod trainer;
pub mod yield_guide;

#[cfg(test)]
mod tests;

pub use trainer::{IterationRecord, ResumeOverrides, TrainOptions, Trainer};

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
    /// Bad hyperparameters.
    #[error("invalid training configuration: {0}")]
    Config(String),
    /// Writing the policy file failed.
    #[error(transparent)]
    Policy(#[from] crate::control::policy::PolicyFileError),
    /// A network in a checkpoint failed its checks.
    #[error("checkpoint network: {0}")]
    Network(#[from] crate::nn::NnError),
}

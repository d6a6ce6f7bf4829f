//! The PPO / MA-PPO stage of the set policy on the delay reward (`crossway train --world
//! traffic --algo ppo|ma-ppo`), started from the behaviour-cloned policy
//! (docs/set-policy.md, "The PPO / MA-PPO stage").
//!
//! - [`reward`]: the delay reward and the collision penalty;
//! - [`critic`]: the centralised critic, Deep Sets over the whole scene plus its queues;
//! - [`credit`]: per-vehicle reward, critic and GAE (`--ppo-credit vehicle`);
//! - [`actor`]: the stochastic policy and the critic deciding one scene;
//! - [`samples`]: samples grouped by scene step, GAE, minibatches;
//! - [`real_rollout`]: episodes on the noisy simulators (open traffic, the paper's waves);
//! - [`virtual_rollout`]: MA-PPO's rollouts on the prior model from real states;
//! - [`replay`]: the waves that failed, run again (`--ppo-replay-failed-waves`);
//! - [`update`]: the clipped-surrogate / value update;
//! - [`config`] and [`trainer`]: settings, iterations, validation, log, checkpoint, file.

pub mod actor;
pub mod config;
pub mod credit;
pub mod critic;
pub mod real_rollout;
pub mod replay;
pub mod reward;
pub mod samples;
pub mod trainer;
pub mod update;
pub mod virtual_rollout;

#[cfg(test)]
mod tests;

pub use config::PpoConfig;
pub use trainer::{is_ppo_checkpoint, InitialPolicy, IterationRecord, PpoOptions, PpoTrainer};

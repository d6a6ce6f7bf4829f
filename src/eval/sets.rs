//! The evaluation sets, each a range of episode seeds (`EpisodeSpec::generate(seed)`):
//!
//! - training draws its episodes from seeds `0..1000000` (`TrainConfig::train_seed_limit`);
//! - the **validation set**, [`VALIDATION_FIRST_SEED`]`..+1000`, is what training looks at:
//!   the trainer's periodic evaluation, the figures written into a policy file, and the
//!   choice of which iteration to ship;
//! - the **test set**, [`TEST_FIRST_SEED`]`..+1000`, is what is reported (`crossway eval`'s
//!   default): no training run or model selection looked at it before the policies were
//!   shipped, so its figures are not biased by the selection.

use crate::scenario::EpisodeSpec;

/// First seed of the validation set (the seeds just above the training range).
pub const VALIDATION_FIRST_SEED: u64 = 1_000_000;
/// First seed of the test set (far from both the training range and the validation set).
pub const TEST_FIRST_SEED: u64 = 2_000_000;
/// Episodes of the validation set and of the test set.
pub const SET_EPISODES: usize = 1000;

/// The paper's evaluation set: `count` generated episodes with seeds `first_seed..`.
pub fn evaluation_set(first_seed: u64, count: usize) -> Vec<EpisodeSpec> {
    (0..count as u64)
        .map(|k| EpisodeSpec::generate(first_seed + k))
        .collect()
}

/// The validation set (what training and model selection look at).
pub fn validation_set() -> Vec<EpisodeSpec> {
    evaluation_set(VALIDATION_FIRST_SEED, SET_EPISODES)
}

/// The test set (what is reported).
pub fn test_set() -> Vec<EpisodeSpec> {
    evaluation_set(TEST_FIRST_SEED, SET_EPISODES)
}

//! The delay reward of the PPO stage: every vehicle on the road or in an entry queue costs
//! one step (0.1 s) of delay per step, and every vehicle removed in a collision costs
//! [`COLLISION_PENALTY_S`]. Summed over a run in which every vehicle is served, the reward is
//! minus the vehicles' total time in the system, i.e. minus their total delay and a constant
//! (their free-flow times).
//!
//! The penalty (100 s per collided vehicle, 200 s per colliding pair) is chosen to be twice
//! the 50 s mean delay that ends a flow's capacity (docs/scenario.md, level of service F)
//! and about ten times what removing a vehicle saves (a vehicle is on the road for about
//! 8 s, so a collision that removes two saves at most some 20 s of cost): a collision is
//! never worth it, and the penalty is not so large that one rare event swamps a batch's
//! advantages (they are standardised per batch).

use crate::scenario::params::DT_S;

/// Cost of one vehicle for one step (s of delay).
pub const STEP_COST_S: f64 = DT_S;

/// Default penalty per vehicle removed in a collision (s of delay;
/// `--ppo-collision-penalty-s` changes it).
pub const COLLISION_PENALTY_S: f64 = 100.0;

/// Reward of one step: `on_road` vehicles in the scene decided and `queued` in the entry
/// queues at the start of the step, `collided` vehicles removed in a collision in it, each
/// costing `collision_penalty_s`.
pub fn delay_reward(
    on_road: usize,
    queued: usize,
    collided: usize,
    collision_penalty_s: f64,
) -> f64 {
    -STEP_COST_S * (on_road + queued) as f64 - collision_penalty_s * collided as f64
}

/// Vehicles involved in the colliding `pairs` (each counted once).
pub fn collided_vehicles(pairs: &[(usize, usize)]) -> usize {
    let mut keys: Vec<usize> = pairs.iter().flat_map(|&(a, b)| [a, b]).collect();
    keys.sort_unstable();
    keys.dedup();
    keys.len()
}

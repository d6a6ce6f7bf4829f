//! Settings of the PPO / MA-PPO stage of the set policy (`crossway train --world traffic
//! --algo ppo|ma-ppo`), recorded in its checkpoint and, as provenance, in the policy file.
//! The workload settings (wave share, flows, validation and test windows) are the BC
//! trainer's ([`TrafficTrainConfig`](crate::learn::traffic::TrafficTrainConfig)).

use super::credit::Credit;
use super::reward::COLLISION_PENALTY_S;
use crate::learn::traffic::flow_bands::BAND_WINDOW_S;
use serde::{Deserialize, Serialize};

/// Settings of the PPO stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
#[command(next_help_heading = "Set policy, PPO / MA-PPO stage (--world traffic)")]
pub struct PpoConfig {
    /// PPO iterations after the initial policy (0: behaviour cloning only, as before).
    #[arg(long, value_name = "N", default_value_t = 150)]
    pub ppo_iterations: u32,
    /// Episodes collected per iteration (real samples).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub ppo_episodes: usize,
    /// Simulated time of one open-traffic episode (s), from an empty road.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub ppo_episode_s: f64,
    /// Passes over each iteration's samples.
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub ppo_epochs: u32,
    /// Scene steps per minibatch.
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub ppo_minibatch_steps: usize,
    /// Policy learning rate (constant).
    #[arg(long, value_name = "LR", default_value_t = 3e-5)]
    pub ppo_lr: f32,
    /// Learning rate of the shared log-std (0: the exploration noise stays at its initial
    /// value; learnt, it grew steadily in trials and the policy degraded).
    #[arg(long, value_name = "LR", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_log_std_lr: f32,
    /// An update stops once a minibatch's approximate KL exceeds 1.5 x this (0: never).
    #[arg(long, value_name = "KL", default_value_t = 0.01)]
    #[serde(default)]
    pub ppo_target_kl: f32,
    /// Critic learning rate (constant).
    #[arg(long, value_name = "LR", default_value_t = 1e-3)]
    pub ppo_critic_lr: f32,
    /// Clip range of the probability ratio.
    #[arg(long, value_name = "EPS", default_value_t = 0.2)]
    pub ppo_clip: f32,
    /// Global gradient-norm clip per network and minibatch.
    #[arg(long, value_name = "NORM", default_value_t = 0.5)]
    pub ppo_max_grad_norm: f32,
    /// Discount per step (0.1 s).
    #[arg(long, value_name = "G", default_value_t = 0.99)]
    pub ppo_gamma: f32,
    /// GAE lambda.
    #[arg(long, value_name = "L", default_value_t = 0.95)]
    pub ppo_lambda: f32,
    /// First iterations that train only the critic (the initial policy is kept while the
    /// fresh critic learns its values).
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub ppo_critic_warmup: u32,
    /// Initial log-std of the exploration noise (m/s^2) [default: the initial policy's].
    #[arg(long, value_name = "LOG_STD")]
    pub ppo_log_std: Option<f32>,
    /// MA-PPO: depth D of the virtual rollouts on the prior model (steps of 0.1 s).
    #[arg(long, value_name = "STEPS", default_value_t = 20)]
    pub ppo_depth: u32,
    /// MA-PPO: every N-th real state is a start of a virtual rollout.
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub ppo_virtual_stride: u64,
    /// Credit assignment: `team` (one advantage per scene step from the centralised critic)
    /// or `vehicle` (per-vehicle reward, critic and GAE; `ppo::credit`).
    #[arg(long, value_enum, default_value_t = Credit::Team)]
    #[serde(default)]
    pub ppo_credit: Credit,
    /// Real samples behind the safety supervisor: the simulator applies the supervised
    /// commands, the policy is updated on the commands it proposed (the supervisor is part
    /// of the environment), so it learns what the deployed `supervised:policy` does. MA-PPO's
    /// virtual rollouts stay bare on the prior model.
    #[arg(long)]
    #[serde(default)]
    pub ppo_supervised: bool,
    /// Open-traffic episodes behind the supervisor (as `--ppo-supervised`), the paper's
    /// waves bare: the waves carry the bare-safety target (99% of them bare) and their
    /// collisions stay visible to PPO, open traffic is where the supervised delay is
    /// measured. Implied for every episode by `--ppo-supervised`.
    #[arg(long)]
    #[serde(default)]
    pub ppo_supervised_traffic: bool,
    /// A share P of the open-traffic episodes behind the supervisor (drawn per episode),
    /// the rest bare, the waves bare: the supervised delay is taught while bare collisions
    /// in traffic stay visible to PPO. `--ppo-supervised-traffic` is P = 1. 0: off.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_supervised_traffic_share: f64,
    /// With `--ppo-supervised`: cost of each command the supervisor replaced (s of delay, as
    /// a vehicle-step costs 0.1 s), so the policy also learns to propose safe commands and
    /// stays safe bare. Charged to the team reward (under `--ppo-credit vehicle` the
    /// per-vehicle rewards do not carry it).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_intervention_cost_s: f64,
    /// Penalty per vehicle removed in a collision in the reward (s of delay; a vehicle-step
    /// costs 0.1 s). The default, 100, is `ppo::reward`'s choice; larger values weigh bare
    /// safety more against delay.
    #[arg(long, value_name = "S", default_value_t = COLLISION_PENALTY_S)]
    #[serde(default = "default_collision_penalty_s")]
    pub ppo_collision_penalty_s: f64,
    /// Weight of the shield-imitation loss: on every row whose command the supervisor
    /// replaced (the real one with `--ppo-supervised`, otherwise a shadow supervisor that
    /// watches the bare rollout without acting), the squared distance of the policy's mean
    /// to the supervisor's command (in units of the mean's scale) joins the policy loss with
    /// this weight, meant to teach the bare policy the corrections it would have needed
    /// (from the shipped file it did not help: docs/set-policy.md). 0: off.
    #[arg(long, value_name = "C", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_shield_coef: f32,
    /// Share of the paper's waves that replay one on which the policy collided in an earlier
    /// iteration's real samples (a training seed, fresh noise; `ppo::replay`): a wave leaves
    /// the list the first time it runs without a collision, and the list keeps the 256 most
    /// recent. Puts more of each batch where the bare policy is unsafe. 0: off.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_replay_failed_waves: f64,
    /// Weight of the low-flow validation in the score (s per unit of ratio; 0: not run).
    /// Above 0, each validation also runs the supervised policy at 300-3300 veh/h for an
    /// hour on four validation seeds of its own (`learn::traffic::low_flows`), and the score
    /// adds this weight times (the mean over those flows of the pooled delay over the initial
    /// policy's, minus 1): each low flow counts alike, where the sweep's mean delay is
    /// carried by the high flows. At 10, 1% more delay at the low flows costs what one point
    /// of bare success on the validation waves does; a run with an unserved vehicle, a
    /// deadlock or a collision adds 1000. Adds about 8 s of one core per validation.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_val_low_flow_weight_s: f64,
    /// Weight of the near-capacity validation in the score (s per unit of ratio; 0: not
    /// run): as `--ppo-val-low-flow-weight-s`, at 5100, 5400 and 5700 veh/h on four
    /// validation seeds of its own (1,000,009-1,000,012; `learn::traffic::flow_bands`). Near
    /// capacity the delay moves by factors between iterates, and the sweep validation stops
    /// at 4800 veh/h. Adds about 3 s of one core per validation.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_val_high_flow_weight_s: f64,
    /// Measured window of the near-capacity validation per flow and seed (s; 4 seeds, 3
    /// flows). One hour at 5700 veh/h is a handful of queue build-ups: two policies' hours
    /// on the same arrivals can differ by 2x either way, and four of them do not tell a 10%
    /// change from the seed (docs/set-policy.md, stop 34). 36000 (ten hours) costs about 25
    /// min of one core per validation, so validate less often (`--ppo-eval-every 25`).
    #[arg(long, value_name = "S", default_value_t = BAND_WINDOW_S)]
    #[serde(default = "default_high_flow_window_s")]
    pub ppo_val_high_flow_window_s: f64,
    /// Share of the open-traffic episodes drawn near capacity (5100-6000 veh/h, the sweep's
    /// grid) in place of the flows up to `--train-flow-max-vph`, each started after
    /// `--ppo-high-flow-warmup-s` of unrecorded driving by the current policy: a stretch from
    /// an empty road ends before the queues of congestion form. 0: off.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_high_flow_share: f64,
    /// Warm-up of each near-capacity episode (s): the current policy drives (as in the
    /// episode, bare or supervised), nothing is recorded.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    #[serde(default = "default_high_flow_warmup_s")]
    pub ppo_high_flow_warmup_s: f64,
    /// Floor on the bare success over the validation waves (a share, 0-1; 0: none): an
    /// iterate below it adds 1000 to its score, so it is kept only if every iterate is
    /// below. The score's own weight on the waves' collision rate (10 s per unit) lets a
    /// point of bare success trade against 0.1 s of score, which near-capacity gains outbid.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    #[serde(default)]
    pub ppo_val_min_wave_success: f64,
    /// With `--ppo-val-low-flow-weight-s`: ceiling on the low-flow ratio to the initial
    /// policy (e.g. 1: no worse than the start); an iterate above it adds 1000 to its
    /// score. None: no ceiling.
    #[arg(long, value_name = "R")]
    #[serde(default)]
    pub ppo_val_low_flow_max_ratio: Option<f64>,
    /// Give the policy the supervisor's priority list as an input (each pair: is the other
    /// vehicle ahead of this one in the list a supervisor behind the policy holds, +1, or
    /// behind, -1). A network without it (an initial file made before it) gets the input with
    /// a zero weight, so PPO starts from the same function; rollouts keep the list with a
    /// shadow supervisor when they run bare, and the file records it. Meant for the supervised
    /// policy's price: the network proposes commands without knowing whom the supervisor
    /// lets through first.
    #[arg(long)]
    #[serde(default)]
    pub ppo_list_input: bool,
    /// Factor on the policy's step size for the list input's first-layer weights (the
    /// new input of a trained network starts at zero, and at a fine-tuning step size it
    /// stays near zero, while a larger step for every weight breaks the trained function).
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    #[serde(default = "default_list_lr_scale")]
    pub ppo_list_lr_scale: f32,
    /// Validation every N iterations (and at the last).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub ppo_eval_every: u32,
}

impl PpoConfig {
    /// Share of the open-traffic episodes behind the supervisor under
    /// `--ppo-supervised-traffic` (1) or `--ppo-supervised-traffic-share` (0: none; every
    /// episode under `--ppo-supervised`, which does not go through this).
    pub fn supervised_traffic_share(&self) -> f64 {
        if self.ppo_supervised_traffic {
            1.0
        } else {
            self.ppo_supervised_traffic_share
        }
    }
}

fn default_list_lr_scale() -> f32 {
    1.0
}

fn default_high_flow_warmup_s() -> f64 {
    120.0
}

fn default_high_flow_window_s() -> f64 {
    BAND_WINDOW_S
}

fn default_collision_penalty_s() -> f64 {
    COLLISION_PENALTY_S
}

//! Per-vehicle credit assignment (`--ppo-credit vehicle`): a per-vehicle delay reward, a
//! per-vehicle critic and GAE along each vehicle's own life, in place of one team advantage
//! per scene step (docs/set-policy.md, "Per-vehicle credit").
//!
//! **Reward of vehicle `i` in one step** ([`vehicle_rewards`]):
//! - its own delay: [`STEP_COST_S`] (0.1 s) while it is on the road;
//! - the queue it holds up: each entrance's queue costs 0.1 s per queued vehicle per step,
//!   charged to that entrance's vehicle nearest its entry (the last to have entered, the one
//!   the simulator's admission rule waits for, `TrafficSim::insert_head`); with no vehicle of
//!   that entrance on the road, the queue's cost is split equally over the scene's vehicles
//!   (nobody holds it up; the head enters at the next step);
//! - the collision penalty (`--ppo-collision-penalty-s`, default [`super::reward::COLLISION_PENALTY_S`]) for each vehicle involved in a collision in the step.
//!
//! Why this and not more: lane followers and conflict neighbours already pay their own
//! delay in their own reward, so charging it to the vehicle that holds them up as well
//! would count it twice and make the per-vehicle rewards sum to more than the team's; the
//! queued vehicles, in contrast, have no row of their own, and the last entered vehicle is
//! the one whose motion decides when the head of its queue may enter. So the rewards of a
//! step sum to the team's delay reward exactly whenever the road is not empty (a test checks
//! this), and each vehicle's return is its own time to exit plus the queue time it causes.
//!
//! **Critic** ([`VehicleCritic`]): the actor-shaped [`SetNet`] over the vehicle's own set
//! observation, its own row extended with the scene features (queues, vehicles on the road,
//! flow); output times [`VEHICLE_VALUE_SCALE_S`]. **GAE** ([`vehicle_gae`]) runs along each
//! vehicle's rows: its exit or its collision is terminal (value 0 after it; the penalty is in
//! the reward), the end of the episode while it is on the road bootstraps with its value.

use super::critic::SCENE_DIM;
use super::reward::STEP_COST_S;
use crate::control::policy::set::{SetFeatures, OWN_DIM, PAIR_DIM, POLICY_SET_SIZES};
use crate::control::SceneVehicle;
use crate::learn::gae::{gae, StepEnd};
use crate::nn::gaussian::value_loss_grad;
use crate::nn::{NnError, SetBatch, SetCache, SetGrads, SetNet, SetScratch, SetSizes};
use crate::scenario::traffic::demand::entrance_index;
use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// How the PPO stage assigns credit (`--ppo-credit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Credit {
    /// One team advantage per scene step from the centralised critic (the stage as first
    /// built).
    #[default]
    Team,
    /// One advantage per vehicle row from the per-vehicle reward and critic.
    Vehicle,
}

/// Own-feature width of the per-vehicle critic: the vehicle's own row, then the scene's.
pub const VEHICLE_CRITIC_OWN_DIM: usize = OWN_DIM + SCENE_DIM;

/// Network sizes of the per-vehicle critic (the actor's, with the scene features added).
pub const VEHICLE_CRITIC_SIZES: SetSizes = SetSizes {
    own_dim: VEHICLE_CRITIC_OWN_DIM,
    ..POLICY_SET_SIZES
};

/// The per-vehicle critic's output times this is the value (s).
pub const VEHICLE_VALUE_SCALE_S: f32 = 10.0;

/// Writes into `out` the reward (s) of each vehicle of `scene` for one step: `queues` (D, U,
/// L, R) waiting at the step's start, `collided(k)` whether the `k`-th vehicle of the scene
/// was removed in a collision in the step (module doc), at `collision_penalty_s` each.
pub fn vehicle_rewards(
    scene: &[SceneVehicle],
    queues: [usize; 4],
    collided: impl Fn(usize) -> bool,
    collision_penalty_s: f64,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.extend((0..scene.len()).map(|k| {
        let penalty = if collided(k) {
            collision_penalty_s
        } else {
            0.0
        };
        (-STEP_COST_S - penalty) as f32
    }));
    if scene.is_empty() {
        return;
    }
    let mut shared = 0.0f64;
    for (entrance, &q) in queues.iter().enumerate() {
        if q == 0 {
            continue;
        }
        let cost = STEP_COST_S * q as f64;
        let last = scene
            .iter()
            .enumerate()
            .filter(|(_, v)| entrance_index(v.route.entrance()) == entrance)
            .min_by(|a, b| a.1.s_m.total_cmp(&b.1.s_m))
            .map(|(k, _)| k);
        match last {
            Some(k) => out[k] -= cost as f32,
            None => shared += cost,
        }
    }
    if shared > 0.0 {
        let each = (shared / scene.len() as f64) as f32;
        for r in out.iter_mut() {
            *r -= each;
        }
    }
}

/// How an episode's last step ended, for the vehicles still on the road in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeEnd {
    /// A wave's success or collision: nothing after it.
    Terminal,
    /// Cut (end of the stretch, a deadlock, a wave's timeout): bootstrap with the values.
    Truncated,
}

/// Per-vehicle GAE of one episode's rows: `keys`, `rewards`, `values` per row, rows grouped
/// by step (`row_start`, steps + 1 entries, relative to the episode). A vehicle's rows are
/// its steps in order; its last row is terminal if it left the scene before the episode's
/// last step, and otherwise ends as `end` says. Writes `advantages` and `targets` per row.
#[allow(clippy::too_many_arguments)]
pub fn vehicle_gae(
    keys: &[usize],
    row_start: &[u32],
    rewards: &[f32],
    values: &[f32],
    end: EpisodeEnd,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    targets: &mut [f32],
) {
    let steps = row_start.len().saturating_sub(1);
    let last_step_rows = if steps == 0 {
        0..0
    } else {
        row_start[steps - 1] as usize..row_start[steps] as usize
    };
    let mut lives: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    for (row, &key) in keys.iter().enumerate() {
        lives.entry(key).or_default().push(row);
    }
    let (mut r, mut v, mut e, mut a, mut t) = (vec![], vec![], vec![], vec![], vec![]);
    for rows in lives.values() {
        r.clear();
        v.clear();
        e.clear();
        r.extend(rows.iter().map(|&k| rewards[k]));
        v.extend(rows.iter().map(|&k| values[k]));
        e.resize(rows.len(), StepEnd::Continue);
        let last = rows[rows.len() - 1];
        e[rows.len() - 1] = if last_step_rows.contains(&last) && end == EpisodeEnd::Truncated {
            StepEnd::Truncated(values[last])
        } else {
            StepEnd::Terminal
        };
        a.clear();
        a.resize(rows.len(), 0.0);
        t.clear();
        t.resize(rows.len(), 0.0);
        gae(&r, &v, &e, 0.0, gamma, lambda, &mut a, &mut t);
        for (k, &row) in rows.iter().enumerate() {
            advantages[row] = a[k];
            targets[row] = t[k];
        }
    }
}

/// Appends to `out` the critic's own rows of a scene: each vehicle's own features (`own`,
/// `OWN_DIM` per vehicle), then the scene's.
pub fn critic_rows(own: &[f32], scene: &[f32], out: &mut Vec<f32>) {
    for row in own.chunks_exact(OWN_DIM) {
        out.extend_from_slice(row);
        out.extend_from_slice(scene);
    }
}

/// The per-vehicle critic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleCritic {
    /// The network (one element per vehicle, its set observation).
    pub net: SetNet,
}

/// Buffers of [`VehicleCritic::values`].
#[derive(Debug, Clone, Default)]
pub struct VehicleCriticScratch {
    own: Vec<f32>,
    scratch: SetScratch,
    out: Option<DMatrix<f32>>,
}

/// A minibatch for the per-vehicle critic: rows, pairs, owners and value targets.
#[derive(Debug, Clone, Default)]
pub struct VehicleCriticBatch {
    /// Own rows (`VEHICLE_CRITIC_OWN_DIM` each).
    pub own: Vec<f32>,
    /// Pair features, `PAIR_DIM` each.
    pub pairs: Vec<f32>,
    /// Owner row of each pair.
    pub owner: Vec<u32>,
    /// Value target per row (s).
    pub target: Vec<f32>,
}

impl VehicleCriticBatch {
    /// Empties it (keeps the allocations).
    pub fn clear(&mut self) {
        self.own.clear();
        self.pairs.clear();
        self.owner.clear();
        self.target.clear();
    }
}

/// Buffers of [`VehicleCritic::loss_grad`].
#[derive(Debug, Clone, Default)]
pub struct VehicleCriticWorkspace {
    cache: SetCache,
    scaled: Vec<f32>,
    d_out: DMatrix<f32>,
}

impl VehicleCritic {
    /// A fresh critic (orthogonal init, output gain 1).
    pub fn new<R: Rng + ?Sized>(rng: &mut R) -> Result<Self, NnError> {
        Ok(Self {
            net: SetNet::new(VEHICLE_CRITIC_SIZES, 1.0, rng)?,
        })
    }

    /// Checks a loaded critic's sizes.
    pub fn validate(&self) -> Result<(), NnError> {
        let s = self.net.sizes();
        if (s.own_dim, s.pair_dim, s.out_dim) != (VEHICLE_CRITIC_OWN_DIM, PAIR_DIM, 1) {
            return Err(NnError::Invalid {
                what: "vehicle critic".into(),
                reason: format!("sizes {s:?} do not fit ({VEHICLE_CRITIC_OWN_DIM}, {PAIR_DIM}, 1)"),
            });
        }
        Ok(())
    }

    /// Values (s) of every vehicle of a scene, into `out` (scene order).
    pub fn values(
        &self,
        features: &SetFeatures,
        scene: &[f32; SCENE_DIM],
        s: &mut VehicleCriticScratch,
        out: &mut Vec<f32>,
    ) {
        out.clear();
        if features.vehicles() == 0 {
            return;
        }
        s.own.clear();
        critic_rows(&features.own, scene, &mut s.own);
        let y = s.out.get_or_insert_with(|| DMatrix::zeros(0, 0));
        let batch = SetBatch {
            own: &s.own,
            pairs: &features.pairs,
            owner: &features.owner,
        };
        self.net.forward_inference(batch, &mut s.scratch, y);
        out.extend(y.iter().map(|&x| VEHICLE_VALUE_SCALE_S * x));
    }

    /// Loss `mean 0.5 (V / scale - target / scale)^2` over the batch's rows; ADDS its
    /// gradient to `grads`. Returns the loss.
    pub fn loss_grad(
        &self,
        batch: &VehicleCriticBatch,
        ws: &mut VehicleCriticWorkspace,
        grads: &mut SetGrads,
    ) -> f32 {
        let b = SetBatch {
            own: &batch.own,
            pairs: &batch.pairs,
            owner: &batch.owner,
        };
        ws.scaled.clear();
        ws.scaled
            .extend(batch.target.iter().map(|&t| t / VEHICLE_VALUE_SCALE_S));
        let y = self.net.forward(b, &mut ws.cache);
        let loss = value_loss_grad(y, &ws.scaled, &mut ws.d_out);
        self.net.backward(b, &mut ws.cache, &ws.d_out, grads);
        loss
    }
}

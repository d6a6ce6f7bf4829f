//! MA-PPO's virtual samples for the set policy: a real state (a scene, its queues, the
//! observation's priority times) extended `D` steps on the prior model
//! (`scenario::dynamics::step_prior`, no noise) with the current stochastic policy, on a copy
//! of the state: the real simulator is never touched.
//!
//! - **Arrivals**: none arrive within the `D` steps, and the queues are frozen (nobody
//!   enters): each queued vehicle goes on costing 0.1 s per step, as it would in reality
//!   while it waits. Over the default depth (2 s) a real queue admits at most one vehicle
//!   per arm per ~1 s, so this is a small bias, and it never invents vehicles.
//! - **Events**: every pair of bodies is tested after each step (as the real simulators do);
//!   colliding vehicles are removed with the collision penalty, passed vehicles leave. A
//!   rollout from one of the paper's waves ends (terminal, no value after) when the scene is
//!   empty or on a collision, as the wave's simulator does; an open-traffic rollout does not
//!   end.
//! - **Sample**: the start state's rows, the first sampled commands and their
//!   log-probabilities, with the team advantage `sum_{l<D} (gamma lambda)^l delta_l`,
//!   `delta_l = r_l + gamma V(s_{l+1}) - V(s_l)`, and value target `A + V(s_0)`; under
//!   vehicle credit one such advantage per start row, over the vehicle's own rewards and
//!   the per-vehicle critic's values, ended when it passes or collides.

use super::actor::{Actor, Decision};
use super::credit::vehicle_rewards;
use super::reward::delay_reward;
use super::samples::Samples;
use crate::control::policy::set::SetFeatures;
use crate::control::SceneVehicle;
use crate::learn::gae::StepEnd;
use crate::scenario::dynamics::step_prior;
use crate::scenario::sim::{has_passed, overlapping_pairs};
use crate::scenario::Pose;
use rand::Rng;

/// A real state to extend.
#[derive(Debug, Clone)]
pub struct VirtualStart {
    /// Vehicles on the road.
    pub scene: Vec<SceneVehicle>,
    /// Entry queues (D, U, L, R).
    pub queues: [usize; 4],
    /// Total flow of the run (veh/h; 0 for a wave).
    pub flow_vph: f64,
    /// Control cycle of the state.
    pub cycle: u64,
    /// The observation's state there (priority times of the vehicles seen so far).
    pub features: SetFeatures,
    /// A wave: empty scene or a collision ends the rollout.
    pub wave: bool,
}

/// Buffers of [`extend`].
#[derive(Debug, Clone, Default)]
pub struct VirtualWorkspace {
    decision: Decision,
    vehicles: Vec<SceneVehicle>,
    poses: Vec<Pose>,
    pairs: Vec<(usize, usize)>,
    hit: Vec<bool>,
    /// Vehicle credit: row of the start state of each current vehicle.
    origin: Vec<usize>,
    rewards: Vec<f32>,
    adv: Vec<f32>,
    prev_v: Vec<f32>,
}

/// How far and how a virtual rollout is extended and scored.
#[derive(Debug, Clone, Copy)]
pub struct VirtualSettings {
    /// Depth D (steps of 0.1 s).
    pub depth: u32,
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub lambda: f32,
    /// Penalty per vehicle removed in a collision (s).
    pub collision_penalty_s: f64,
}

/// Extends `start` to depth `vs.depth` and appends its one sample to `out` (advantage and
/// target set); returns the vehicle-steps simulated on the prior model.
pub fn extend<R: Rng + ?Sized>(
    start: &VirtualStart,
    actor: &Actor<'_>,
    vs: &VirtualSettings,
    rng: &mut R,
    ws: &mut VirtualWorkspace,
    out: &mut Samples,
) -> u64 {
    let d = &mut ws.decision;
    d.features.clone_from(&start.features);
    ws.vehicles.clone_from(&start.scene);
    let queued: usize = start.queues.iter().sum();
    let (queues, flow) = (start.queues, start.flow_vph);
    d.decide(actor, &ws.vehicles, start.cycle, queues, flow, rng);
    let v0 = d.value;
    out.push_step(
        &d.features,
        &d.scene,
        &d.action_mps2,
        &d.log_prob,
        v0,
        0.0,
        StepEnd::Continue,
    );
    if actor.vehicle_critic.is_some() {
        return extend_vehicles(start, actor, vs, rng, ws, out);
    }
    let VirtualSettings {
        depth,
        gamma,
        lambda,
        collision_penalty_s,
    } = *vs;
    let (mut adv, mut coef, mut prev_v, mut steps) = (0.0f32, 1.0f32, v0, 0u64);
    for l in 0..depth {
        let n = advance(ws);
        steps += n as u64;
        let collided = ws.hit.iter().filter(|&&h| h).count();
        let mut k = 0;
        let hit = &ws.hit;
        ws.vehicles.retain(|v| {
            let keep = !hit[k] && !has_passed(v.route, v.s_m);
            k += 1;
            keep
        });
        let reward = delay_reward(n, queued, collided, collision_penalty_s) as f32;
        if start.wave && (ws.vehicles.is_empty() || collided > 0) {
            adv += coef * (reward - prev_v);
            break;
        }
        let cycle = start.cycle + u64::from(l) + 1;
        ws.decision
            .decide(actor, &ws.vehicles, cycle, queues, flow, rng);
        adv += coef * (reward + gamma * ws.decision.value - prev_v);
        coef *= gamma * lambda;
        prev_v = ws.decision.value;
    }
    out.advantage.resize(out.steps() - 1, 0.0);
    out.target.resize(out.steps() - 1, 0.0);
    out.advantage.push(adv);
    out.target.push(adv + v0);
    steps
}

/// One step of the scene on the prior model with the decision's commands; marks in `hit`
/// the vehicles whose bodies overlap another's. Returns the vehicles stepped.
fn advance(ws: &mut VirtualWorkspace) -> usize {
    let n = ws.vehicles.len();
    ws.poses.clear();
    for (v, &a) in ws.vehicles.iter_mut().zip(&ws.decision.command_mps2) {
        (v.s_m, v.speed_mps) = step_prior(v.s_m, v.speed_mps, a);
        ws.poses.push(v.route.pose(v.s_m));
    }
    overlapping_pairs(&ws.poses, |_| true, |_, _| true, &mut ws.pairs);
    ws.hit.clear();
    ws.hit.resize(n, false);
    for &(i, j) in &ws.pairs {
        ws.hit[i] = true;
        ws.hit[j] = true;
    }
    n
}

/// Vehicle credit: the rest of [`extend`] once the start state is decided and pushed; each
/// start row gets its own D-step advantage `sum_l (gamma lambda)^l delta_{i,l}` over its own
/// rewards ([`vehicle_rewards`]) and per-vehicle values, ended (value 0 after) when it passes
/// or collides, and for a wave when the rollout ends; target `A_i + V_i(s_0)`.
fn extend_vehicles<R: Rng + ?Sized>(
    start: &VirtualStart,
    actor: &Actor<'_>,
    vs: &VirtualSettings,
    rng: &mut R,
    ws: &mut VirtualWorkspace,
    out: &mut Samples,
) -> u64 {
    let (queues, flow, gamma) = (start.queues, start.flow_vph, vs.gamma);
    let n0 = ws.vehicles.len();
    ws.origin.clear();
    ws.origin.extend(0..n0);
    ws.adv.clear();
    ws.adv.resize(n0, 0.0);
    ws.prev_v.clone_from(&ws.decision.vehicle_values);
    let v0 = ws.prev_v.clone();
    let (mut coef, mut steps) = (1.0f32, 0u64);
    for l in 0..vs.depth {
        if ws.vehicles.is_empty() {
            break;
        }
        let n = advance(ws);
        steps += n as u64;
        let hit = &ws.hit;
        vehicle_rewards(
            &ws.vehicles,
            queues,
            |k| hit[k],
            vs.collision_penalty_s,
            &mut ws.rewards,
        );
        let gone: Vec<bool> = (0..n)
            .map(|k| hit[k] || has_passed(ws.vehicles[k].route, ws.vehicles[k].s_m))
            .collect();
        let ends_all = start.wave && (gone.iter().all(|&g| g) || hit.iter().any(|&h| h));
        // Vehicles that leave (or every vehicle, when a wave's rollout ends): no value after.
        for k in 0..n {
            if gone[k] || ends_all {
                let i = ws.origin[k];
                ws.adv[i] += coef * (ws.rewards[k] - ws.prev_v[i]);
            }
        }
        if ends_all {
            break;
        }
        let mut k = 0;
        ws.vehicles.retain(|_| {
            k += 1;
            !gone[k - 1]
        });
        let mut k = 0;
        ws.origin.retain(|_| {
            k += 1;
            !gone[k - 1]
        });
        let kept: Vec<f32> = (0..n)
            .filter(|&k| !gone[k])
            .map(|k| ws.rewards[k])
            .collect();
        let cycle = start.cycle + u64::from(l) + 1;
        ws.decision
            .decide(actor, &ws.vehicles, cycle, queues, flow, rng);
        for (k, &i) in ws.origin.iter().enumerate() {
            let v = ws.decision.vehicle_values[k];
            ws.adv[i] += coef * (kept[k] + gamma * v - ws.prev_v[i]);
            ws.prev_v[i] = v;
        }
        coef *= gamma * vs.lambda;
    }
    out.advantage.resize(out.steps() - 1, 0.0);
    out.target.resize(out.steps() - 1, 0.0);
    out.advantage.push(0.0);
    out.target.push(0.0);
    let rows = out.rows();
    out.row_advantage.resize(rows - n0, 0.0);
    out.row_target.resize(rows - n0, 0.0);
    out.row_advantage.extend_from_slice(&ws.adv);
    out.row_target
        .extend(ws.adv.iter().zip(&v0).map(|(&a, &v)| a + v));
    steps
}

//! The yield guide: an auxiliary supervised loss that teaches the policy to yield wherever
//! its own closed loop, played forward on the prior model, would collide.
//!
//! Why: the following guide (`learn::guide`) removed the same-lane rear-ends of the 72-86%
//! plateau, but collisions at crossings took their place (policies/README.md). This guide
//! generalises its rule to every conflict and uses the model MA-PPO already has: from a
//! real state of the iteration, the policy's *mean* actions are rolled out on the prior
//! model (no noise) for `horizon` steps, the bodies optionally enlarged by a margin. If two
//! bodies overlap, one vehicle of the pair should yield now ([`yielder`]): the one that can
//! still stop before the stretch where they can touch, if only one can; otherwise the one
//! farther behind its conflict point at the collision (the rear one of a shared lane or of
//! a merge, the one running into the other's side at a crossing), unless it is standing
//! already. Its mean in the start state is pulled towards full braking, or lowered by a
//! fixed nudge per iteration. Every other mean of the predicted states is anchored at its
//! value before the update, so that braking where a collision is predicted does not spread
//! to the states where none is (an unanchored pull makes every vehicle stop within a few
//! iterations). The reward and the PPO and MA-PPO updates are unchanged. Once the policy
//! yields by itself, its predictions stop colliding and the braking part of the loss is
//! zero.
//!
//! With it (and then the entropy bonus off) the shipped policy went from 86% to 99.6%
//! validation-set success (policies/README.md, "Past the 86% ceiling").

use super::guide::{step_on_output_grad, GuideStats};
use super::model::split_over_workspaces;
use super::rollout::Actor;
use crate::control::policy::{encode_vehicles, ACTION_DIM, OBS_DIM};
use crate::nn::{Adam, BatchScratch, ForwardCache, Mlp, MlpGrads};
use crate::scenario::body::inflated_bodies_overlap;
use crate::scenario::params::{ACCEL_MAX_MPS2, SLOT_COUNT};
use crate::scenario::{conflict, Simulator, VehicleState, WorldParams};
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Below this speed (m/s) a vehicle counts as standing: braking it cannot avoid anything.
const STANDING_MPS: f64 = 0.5;

/// States predicted together by one thread (one forward per step over this many rows).
const CHUNK: usize = 1024;

/// One thread's simulators and matrices for the predictions (allocated once, reused).
#[derive(Debug)]
pub struct YieldWorkspace {
    sims: Vec<Simulator>,
    obs: DMatrix<f32>,
    out: DMatrix<f32>,
    scratch: BatchScratch,
    raw: [f32; OBS_DIM],
    cmd: [f64; ACTION_DIM],
    flags: Vec<[bool; ACTION_DIM]>,
    in_scene_before: [bool; ACTION_DIM],
    margin_m: f64,
}

impl YieldWorkspace {
    /// Workspace predicting on the prior model of `world` for up to `horizon` steps, with
    /// bodies `margin_m` longer and `margin_m / 2` wider than they are.
    pub fn new(world: WorldParams, horizon: u32, margin_m: f64) -> Self {
        let prior = WorldParams {
            max_steps: horizon.saturating_add(1),
            ..world.prior_model()
        };
        Self {
            sims: (0..CHUNK).map(|_| Simulator::new(prior)).collect(),
            obs: DMatrix::zeros(0, OBS_DIM),
            out: DMatrix::zeros(0, 0),
            scratch: BatchScratch::default(),
            raw: [0.0; OBS_DIM],
            cmd: [0.0; ACTION_DIM],
            flags: Vec::new(),
            in_scene_before: [false; ACTION_DIM],
            margin_m,
        }
    }

    fn encode_row(&mut self, k: usize) {
        encode_vehicles(self.sims[k].vehicles(), &mut self.raw);
        for j in 0..OBS_DIM {
            self.obs[(k, j)] = self.raw[j];
        }
    }

    fn run(&mut self, actor: &Actor<'_>, starts: &[VehicleState], horizon: u32) {
        self.flags.clear();
        for chunk in starts.chunks(CHUNK * SLOT_COUNT) {
            self.run_chunk(actor, chunk, horizon);
        }
    }

    fn run_chunk(&mut self, actor: &Actor<'_>, chunk: &[VehicleState], horizon: u32) {
        let c = chunk.len() / SLOT_COUNT;
        if self.obs.nrows() != c {
            self.obs = DMatrix::zeros(c, OBS_DIM);
        }
        let base = self.flags.len();
        self.flags.resize(base + c, [false; ACTION_DIM]);
        let mut alive = vec![true; c];
        for k in 0..c {
            self.sims[k].reset_states(0, &chunk[k * SLOT_COUNT..(k + 1) * SLOT_COUNT]);
            self.encode_row(k);
        }
        actor.normalizer.normalize_batch(&mut self.obs);
        for _ in 0..horizon {
            if !alive.iter().any(|&a| a) {
                break;
            }
            actor
                .policy
                .forward_batch(&self.obs, &mut self.scratch, &mut self.out);
            for k in 0..c {
                if !alive[k] {
                    continue;
                }
                for j in 0..ACTION_DIM {
                    self.cmd[j] = f64::from(self.out[(k, j)]);
                }
                let sim = &mut self.sims[k];
                for (i, v) in sim.vehicles().iter().enumerate().take(ACTION_DIM) {
                    self.in_scene_before[i] = v.in_scene;
                }
                let report = sim.step(&self.cmd);
                // Every pair of the step's vehicles whose enlarged bodies overlap (a real
                // collision among them) ends the prediction.
                let (poses, vehicles) = (sim.poses(), sim.vehicles());
                let n = vehicles.len().min(ACTION_DIM);
                let mut hit = false;
                for a in 0..n {
                    for b in a + 1..n {
                        if self.in_scene_before[a]
                            && self.in_scene_before[b]
                            && inflated_bodies_overlap(
                                &poses[a],
                                &poses[b],
                                self.margin_m,
                                self.margin_m / 2.0,
                            )
                        {
                            hit = true;
                            let start = &chunk[k * SLOT_COUNT..(k + 1) * SLOT_COUNT];
                            let pair = [a, b];
                            let y =
                                pair[yielder([&start[a], &start[b]], [&vehicles[a], &vehicles[b]])];
                            if vehicles[y].slot < SLOT_COUNT {
                                self.flags[base + k][vehicles[y].slot] = true;
                            }
                        }
                    }
                }
                if hit || report.outcome.is_some() {
                    alive[k] = false;
                } else {
                    self.encode_row(k);
                }
            }
            actor.normalizer.normalize_batch(&mut self.obs);
        }
    }
}

/// Of two vehicles predicted to collide, the one that should yield now (0 or 1): `now` are
/// their states in the start state, `at_hit` where the prediction has them collide. If
/// only one of them can still stop (braking fully from now on) before the stretch where
/// their bodies can overlap, that one; otherwise the one farther behind its conflict point
/// at the collision (the rear one of a shared lane or a merge, the one running into the
/// other's side at a crossing), unless that one is standing still already (braking cannot
/// help; the other must stop short of it).
pub fn yielder(now: [&VehicleState; 2], at_hit: [&VehicleState; 2]) -> usize {
    let Some(c) = conflict(now[0].route, now[1].route) else {
        let d = |v: &VehicleState| v.route.distance_to_centre_m(v.s_m);
        return usize::from(d(at_hit[1]) > d(at_hit[0]));
    };
    let can_stop = |v: &VehicleState, side: usize| {
        let stop_m = v.speed_mps.max(0.0).powi(2) / (2.0 * ACCEL_MAX_MPS2);
        v.s_m + stop_m < c.stretch_m[side].0
    };
    match (can_stop(now[0], 0), can_stop(now[1], 1)) {
        (true, false) => 0,
        (false, true) => 1,
        _ => {
            let behind = |side: usize| c.s_point_m[side] - at_hit[side].s_m;
            let y = usize::from(behind(1) > behind(0));
            if now[y].speed_mps < STANDING_MPS {
                1 - y
            } else {
                y
            }
        }
    }
}

/// For each start state (`SLOT_COUNT` vehicles each), the slots that must brake, by the
/// rule above; the states are split over the workspaces' threads. `out` gets one entry per
/// state, in order.
pub fn predict_yielders(
    actor: &Actor<'_>,
    starts: &[VehicleState],
    horizon: u32,
    workspaces: &mut [YieldWorkspace],
    out: &mut Vec<[bool; ACTION_DIM]>,
) {
    out.clear();
    let used = split_over_workspaces(workspaces, starts, |_, ws, st| ws.run(actor, st, horizon));
    for ws in workspaces.iter().take(used) {
        out.extend_from_slice(&ws.flags);
    }
}

/// The anchored regression: `epochs` passes of shuffled minibatches over all predicted
/// states (`obs_norm`, `OBS_DIM` numbers each, with their `flags`), each an Adam step on the
/// policy of `coef * mean(0.5 * sum_j err_j^2)` after gradient-norm clipping. A flagged
/// slot's target is full braking (`nudge_mps2 <= 0`) or its mean before the update lowered
/// by `nudge_mps2` (a smaller correction each iteration, repeated while the prediction
/// still collides), never below `-a_max`; `err` is `mean - target` while the mean is above
/// it (the vehicle clips the command, so any mean at or below the limit is right). For
/// every other slot `err` is the mean's change since before the update. Returns the states and flags seen and the
/// braking part of the loss per flagged state before the update.
#[allow(clippy::too_many_arguments)]
pub fn anchored_braking_update(
    policy: &mut Mlp,
    adam: &mut Adam,
    obs_norm: &[f32],
    flags: &[[bool; ACTION_DIM]],
    coef: f32,
    nudge_mps2: f32,
    epochs: u32,
    minibatch: usize,
    lr: f32,
    max_grad_norm: f32,
    rng: &mut ChaCha8Rng,
) -> GuideStats {
    let n = flags.len().min(obs_norm.len() / OBS_DIM);
    let fired: Vec<usize> = (0..n).filter(|&k| flags[k].iter().any(|&f| f)).collect();
    let mut stats = GuideStats {
        states: fired.len(),
        flagged: fired.iter().flat_map(|&k| flags[k]).filter(|&f| f).count(),
        loss: 0.0,
    };
    if fired.is_empty() || coef <= 0.0 {
        return stats;
    }
    let brake = -(ACCEL_MAX_MPS2 as f32);
    // Anchors: the means before the update.
    let x_all = DMatrix::from_row_slice(n, OBS_DIM, &obs_norm[..n * OBS_DIM]);
    let mut scratch = BatchScratch::default();
    let mut before = DMatrix::zeros(0, 0);
    policy.forward_batch(&x_all, &mut scratch, &mut before);
    let target = |k: usize, j: usize| {
        if nudge_mps2 > 0.0 {
            (before[(k, j)] - nudge_mps2).max(brake)
        } else {
            brake
        }
    };
    let mut loss0 = 0.0f64;
    for &k in &fired {
        for j in 0..ACTION_DIM {
            if flags[k][j] && before[(k, j)] > target(k, j) {
                loss0 += 0.5 * f64::from((before[(k, j)] - target(k, j)).powi(2));
            }
        }
    }
    stats.loss = (loss0 / fired.len() as f64) as f32;
    let mut order: Vec<usize> = (0..n).collect();
    let mut cache = ForwardCache::new();
    let mut grads = MlpGrads::new(policy);
    for _ in 0..epochs {
        order.shuffle(rng);
        for batch in order.chunks(minibatch.max(1)) {
            let m = batch.len();
            let mut x = DMatrix::zeros(m, OBS_DIM);
            for (r, &k) in batch.iter().enumerate() {
                for j in 0..OBS_DIM {
                    x[(r, j)] = x_all[(k, j)];
                }
            }
            let scale = coef / m as f32;
            let out = policy.forward(&x, &mut cache);
            let mut g_out = DMatrix::zeros(m, 2 * ACTION_DIM);
            for (r, &k) in batch.iter().enumerate() {
                for j in 0..ACTION_DIM {
                    let mean = out[(r, j)];
                    let err = if flags[k][j] {
                        (mean - target(k, j)).max(0.0)
                    } else {
                        mean - before[(k, j)]
                    };
                    g_out[(r, j)] = err * scale;
                }
            }
            step_on_output_grad(
                policy,
                adam,
                &mut cache,
                &g_out,
                &mut grads,
                lr,
                max_grad_norm,
            );
        }
    }
    stats
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Mlp, Normalizer};
    use crate::scenario::{Route, SLOT_ROUTES};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn vehicle(slot: usize, s_m: f64, speed_mps: f64) -> VehicleState {
        VehicleState {
            slot,
            route: SLOT_ROUTES[slot],
            s_m,
            speed_mps,
            in_scene: true,
        }
    }

    #[test]
    fn the_rear_vehicle_of_a_lane_and_the_later_one_at_a_crossing_yield() {
        // LD (slot 4) behind LU (slot 5) on the L approach.
        let (ld, lu) = (vehicle(4, 30.0, 10.0), vehicle(5, 34.0, 3.0));
        assert_eq!(yielder([&ld, &lu], [&ld, &lu]), 0);
        assert_eq!(yielder([&lu, &ld], [&lu, &ld]), 1);
        // LU against UD at their crossing, both inside their stretches: the one with more
        // road left to the crossing point yields.
        let c = conflict(Route::LU, Route::UD).expect("LU and UD cross");
        let lu = vehicle(5, c.s_point_m[0] - 1.0, 5.0);
        let ud = vehicle(7, c.s_point_m[1] - 2.0, 5.0);
        assert!(lu.s_m > c.stretch_m[0].0 && ud.s_m > c.stretch_m[1].0);
        assert_eq!(yielder([&lu, &ud], [&lu, &ud]), 1);
        assert_eq!(yielder([&ud, &lu], [&ud, &lu]), 0);
        // LU standing in UD's way while UD, farther from the point at the collision, could
        // still have stopped: UD yields even though it is ahead by the point rule.
        let lu_now = vehicle(5, c.stretch_m[0].0 + 1.0, 0.0);
        let ud_now = vehicle(7, c.stretch_m[1].0 - 3.0, 3.0);
        let lu_hit = vehicle(5, c.s_point_m[0] - 5.0, 0.0);
        let ud_hit = vehicle(7, c.s_point_m[1] + 1.0, 3.0);
        assert_eq!(yielder([&lu_now, &ud_now], [&lu_hit, &ud_hit]), 1);
    }

    /// A policy whose means are all `accel` whatever the observation (zero weights).
    fn constant_policy(accel: f32) -> Mlp {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut p = Mlp::new_orthogonal(&[OBS_DIM, 8, 8, 2 * ACTION_DIM], 1.0, &mut rng)
            .expect("valid sizes");
        for x in p.params_mut() {
            *x = 0.0;
        }
        let last = p.num_layers() - 1;
        for (j, b) in p.layer_bias_mut(last).iter_mut().enumerate() {
            *b = if j < ACTION_DIM { accel } else { 0.0 };
        }
        p
    }

    fn scene(vehicles: &[(usize, f64, f64)]) -> Vec<VehicleState> {
        let mut out: Vec<VehicleState> = (0..SLOT_COUNT)
            .map(|slot| VehicleState {
                in_scene: false,
                ..vehicle(slot, 0.0, 0.0)
            })
            .collect();
        for &(slot, s, v) in vehicles {
            out[slot] = vehicle(slot, s, v);
        }
        out
    }

    #[test]
    fn a_predicted_rear_end_flags_the_rear_vehicle_only() {
        let world = WorldParams::default();
        // LD runs at full throttle, everyone else holds speed (zero command).
        let mut policy = constant_policy(0.0);
        let last = policy.num_layers() - 1;
        policy.layer_bias_mut(last)[4] = 5.0;
        let value = constant_policy(0.0);
        let normalizer = Normalizer::new(OBS_DIM);
        let actor = Actor {
            policy: &policy,
            value: &value,
            normalizer: &normalizer,
        };
        // 0: LD 6 m behind a stopped LU (1.3 m bumper gap); 1: a lone LD; 2: LD 14 m
        // behind LU at 3 m/s (9.3 m gap, closed after about 1.4 s).
        let mut starts = scene(&[(4, 20.0, 8.0), (5, 26.0, 0.0)]);
        starts.extend(scene(&[(4, 20.0, 8.0)]));
        starts.extend(scene(&[(4, 20.0, 8.0), (5, 34.0, 3.0)]));
        let mut ws = vec![
            YieldWorkspace::new(world, 30, 0.0),
            YieldWorkspace::new(world, 30, 0.0),
        ];
        let mut flags = Vec::new();
        predict_yielders(&actor, &starts, 30, &mut ws, &mut flags);
        let mut ld = [false; ACTION_DIM];
        ld[4] = true;
        assert_eq!(flags, vec![ld, [false; ACTION_DIM], ld]);
        // Within 1 s it does not.
        let mut ws = vec![YieldWorkspace::new(world, 10, 0.0)];
        predict_yielders(&actor, &starts, 10, &mut ws, &mut flags);
        assert_eq!(flags, vec![ld, [false; ACTION_DIM], [false; ACTION_DIM]]);
    }

    #[test]
    fn the_anchored_update_brakes_the_flagged_mean_and_keeps_the_others() {
        use crate::nn::AdamConfig;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut policy = Mlp::new_orthogonal(&[OBS_DIM, 32, 32, 2 * ACTION_DIM], 1.0, &mut rng)
            .expect("valid sizes");
        let mut adam = Adam::for_mlp(&policy, AdamConfig::default());
        // Two states; slot 4 of the first must brake, nothing in the second.
        let obs: Vec<f32> = (0..2 * OBS_DIM)
            .map(|i| ((i * 7) % 5) as f32 - 2.0)
            .collect();
        let mut flags = vec![[false; ACTION_DIM]; 2];
        flags[0][4] = true;
        let means = |p: &Mlp| {
            let x = DMatrix::from_row_slice(2, OBS_DIM, &obs);
            let mut out = DMatrix::zeros(0, 0);
            p.forward_batch(&x, &mut BatchScratch::default(), &mut out);
            out
        };
        let before = means(&policy);
        let stats = anchored_braking_update(
            &mut policy,
            &mut adam,
            &obs,
            &flags,
            1.0,
            0.0,
            300,
            2,
            1e-3,
            1.0,
            &mut rng,
        );
        assert_eq!((stats.states, stats.flagged), (1, 1));
        let after = means(&policy);
        assert!(
            after[(0, 4)] < -4.5,
            "{} -> {}",
            before[(0, 4)],
            after[(0, 4)]
        );
        for j in 0..ACTION_DIM {
            assert!(
                (after[(1, j)] - before[(1, j)]).abs() < 0.5,
                "slot {j} moved"
            );
            if j != 4 {
                assert!(
                    (after[(0, j)] - before[(0, j)]).abs() < 0.5,
                    "slot {j} moved"
                );
            }
        }
    }
}

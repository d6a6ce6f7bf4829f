//! The yield guide: an auxiliary supervised loss that teaches the policy to yield wherever
//! its own closed loop, played forward on the prior model, would collide.
//!
//! Why: the following guide (`learn::guide`) removed the same-lane rear-ends of the 72-86%
//! plateau, but collisions at crossings took their place (policies/README.md). This guide
//! generalises its rule to every conflict and uses the model MA-PPO already has: from a
//! real state of the iteration, the policy's *mean* actions are rolled out on the prior
//! model (no noise) for `horizon` steps. If two bodies overlap, the vehicle of the pair
//! that is farther behind its conflict point at that moment (the rear one of a shared lane
//! or of a merge, the one running into the other's side at a crossing) is the one that
//! should have yielded, and its target in the start state is full braking. The targets are
//! regressed like the following guide's (same loss, same update); the reward and the PPO
//! and MA-PPO updates are unchanged. Once the policy yields by itself, its predictions stop
//! colliding and the loss is zero.

use super::rollout::Actor;
use crate::control::policy::{encode_vehicles, ACTION_DIM, OBS_DIM};
use crate::nn::BatchScratch;
use crate::scenario::params::SLOT_COUNT;
use crate::scenario::{conflict, Outcome, Simulator, VehicleState, WorldParams};
use nalgebra::DMatrix;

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
}

impl YieldWorkspace {
    /// Workspace predicting on the prior model of `world` for up to `horizon` steps.
    pub fn new(world: WorldParams, horizon: u32) -> Self {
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
                let report = self.sims[k].step(&self.cmd);
                match report.outcome {
                    Some(Outcome::Collision) => {
                        alive[k] = false;
                        let sim = &self.sims[k];
                        for &(a, b) in sim.collisions() {
                            let y = yielder(&sim.vehicles()[a], &sim.vehicles()[b]);
                            if y.slot < SLOT_COUNT {
                                self.flags[base + k][y.slot] = true;
                            }
                        }
                    }
                    Some(_) => alive[k] = false,
                    None => self.encode_row(k),
                }
            }
            actor.normalizer.normalize_batch(&mut self.obs);
        }
    }
}

/// Of two colliding vehicles, the one that should have yielded: the one farther behind its
/// conflict point with the other (for routes without a tabled conflict, the one farther
/// from its trajectory centre).
pub fn yielder<'v>(a: &'v VehicleState, b: &'v VehicleState) -> &'v VehicleState {
    let (behind_a, behind_b) = match conflict(a.route, b.route) {
        Some(c) => (c.s_point_m[0] - a.s_m, c.s_point_m[1] - b.s_m),
        None => (
            a.route.distance_to_centre_m(a.s_m),
            b.route.distance_to_centre_m(b.s_m),
        ),
    };
    if behind_a >= behind_b {
        a
    } else {
        b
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
    let n = starts.len() / SLOT_COUNT;
    if n == 0 || workspaces.is_empty() {
        return;
    }
    let per = n.div_ceil(workspaces.len()) * SLOT_COUNT;
    let used = n.div_ceil(per / SLOT_COUNT);
    std::thread::scope(|scope| {
        let mut parts = workspaces.iter_mut().zip(starts.chunks(per));
        let first = parts.next();
        let handles: Vec<_> = parts
            .map(|(ws, st)| scope.spawn(move || ws.run(actor, st, horizon)))
            .collect();
        if let Some((ws, st)) = first {
            ws.run(actor, st, horizon);
        }
        for h in handles {
            if let Err(e) = h.join() {
                std::panic::resume_unwind(e);
            }
        }
    });
    for ws in workspaces.iter().take(used) {
        out.extend_from_slice(&ws.flags);
    }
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
        assert_eq!(yielder(&ld, &lu).route, Route::LD);
        assert_eq!(yielder(&lu, &ld).route, Route::LD);
        // LU against UD at their crossing: the one with more road left to it yields.
        let c = conflict(Route::LU, Route::UD).expect("LU and UD cross");
        let lu = vehicle(5, c.s_point_m[0] - 1.0, 5.0);
        let ud = vehicle(7, c.s_point_m[1] - 4.0, 5.0);
        assert_eq!(yielder(&lu, &ud).route, Route::UD);
        assert_eq!(yielder(&ud, &lu).route, Route::UD);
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
            YieldWorkspace::new(world, 30),
            YieldWorkspace::new(world, 30),
        ];
        let mut flags = Vec::new();
        predict_yielders(&actor, &starts, 30, &mut ws, &mut flags);
        let mut ld = [false; ACTION_DIM];
        ld[4] = true;
        assert_eq!(flags, vec![ld, [false; ACTION_DIM], ld]);
        // Within 1 s it does not.
        let mut ws = vec![YieldWorkspace::new(world, 10)];
        predict_yielders(&actor, &starts, 10, &mut ws, &mut flags);
        assert_eq!(flags, vec![ld, [false; ACTION_DIM], [false; ACTION_DIM]]);
    }
}

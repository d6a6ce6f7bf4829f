//! The noisy simulator of the eight-vehicle (or any explicit) episode: dynamics, events,
//! reward and termination (docs/scenario.md). Many instances run side by side in training; after
//! `reset`, `step` does not allocate.

use super::body::bodies_overlap;
use super::dynamics::{applied_accel_mps2, noise_sigma_m};
use super::episode::{EpisodeRng, EpisodeSpec, InitialVehicle};
use super::params::{
    WorldParams, DT_S, MAX_VEHICLES, REWARD_ALL_PASSED, REWARD_COLLISION, REWARD_PASS, REWARD_STEP,
    SPEED_MAX_MPS,
};
use super::route::{Pose, Route};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Noise stream of the episode generator (stream 0 draws the initial state).
pub const NOISE_STREAM: u64 = 1;

/// One vehicle in the simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Slot index (position in the observation).
    pub slot: usize,
    /// Route followed.
    pub route: Route,
    /// Arc length along the route (m).
    pub s_m: f64,
    /// Speed along the route (m/s).
    pub speed_mps: f64,
    /// False once the vehicle has passed (it leaves the scene).
    pub in_scene: bool,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Every vehicle passed within the step limit (good terminal).
    Success,
    /// Two bodies overlapped (bad terminal).
    Collision,
    /// The step limit was reached first.
    Timeout,
}

impl Outcome {
    /// Lower-case name used in traces and messages.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Reward of the step (paper Table II).
    pub reward: f64,
    /// Bit `i` set when vehicle `i` passed in this step.
    pub passed_mask: u64,
    /// Set when the episode ended in this step (or had already ended).
    pub outcome: Option<Outcome>,
}

/// The simulator. Create once, `reset` per episode, `step` every 0.1 s.
#[derive(Debug, Clone)]
pub struct Simulator {
    params: WorldParams,
    vehicles: Vec<VehicleState>,
    poses: Vec<Pose>,
    noise_m: Vec<f64>,
    collisions: Vec<(usize, usize)>,
    rng: EpisodeRng,
    steps: u32,
    outcome: Option<Outcome>,
    seed: u64,
}

impl Simulator {
    /// A simulator of the given world (use `params.prior_model()` for the noise-free model).
    pub fn new(params: WorldParams) -> Self {
        Self {
            params,
            vehicles: Vec::with_capacity(MAX_VEHICLES),
            poses: Vec::with_capacity(MAX_VEHICLES),
            noise_m: Vec::with_capacity(MAX_VEHICLES),
            collisions: Vec::with_capacity(MAX_VEHICLES * (MAX_VEHICLES - 1) / 2),
            rng: EpisodeRng::seed_from_u64(0),
            steps: 0,
            outcome: None,
            seed: 0,
        }
    }

    /// World parameters.
    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    /// Starts the paper's episode of `seed`.
    pub fn reset_seed(&mut self, seed: u64) {
        let spec = EpisodeSpec::generate(seed);
        self.reset(&spec);
    }

    /// Starts an episode from an explicit initial state (`spec.validate()` should hold; out
    /// of range values are clamped rather than trusted). Vehicles beyond 64 are ignored.
    pub fn reset(&mut self, spec: &EpisodeSpec) {
        self.load(
            spec.seed,
            spec.vehicles.iter().map(|v: &InitialVehicle| VehicleState {
                slot: v.slot,
                route: v.route,
                s_m: v.s,
                speed_mps: v.v,
                in_scene: true,
            }),
        );
    }

    /// Starts from arbitrary vehicle states (model rollouts from recorded states). Vehicles
    /// with `in_scene == false` stay out of the scene.
    pub fn reset_states(&mut self, seed: u64, states: &[VehicleState]) {
        self.load(seed, states.iter().copied());
    }

    fn load(&mut self, seed: u64, states: impl Iterator<Item = VehicleState>) {
        self.vehicles.clear();
        for mut v in states.take(MAX_VEHICLES) {
            v.speed_mps = if v.speed_mps.is_finite() {
                v.speed_mps.clamp(0.0, SPEED_MAX_MPS)
            } else {
                0.0
            };
            if !v.s_m.is_finite() {
                v.s_m = 0.0;
            }
            self.vehicles.push(v);
        }
        self.poses.clear();
        self.poses
            .extend(self.vehicles.iter().map(|v| v.route.pose(v.s_m)));
        self.noise_m.clear();
        self.noise_m.resize(self.vehicles.len(), 0.0);
        self.collisions.clear();
        self.rng = EpisodeRng::seed_from_u64(seed);
        self.rng.set_stream(NOISE_STREAM);
        self.steps = 0;
        self.outcome = None;
        self.seed = seed;
    }

    /// Seed of the current episode.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Vehicles in slot order, including those that already left (`in_scene == false`).
    pub fn vehicles(&self) -> &[VehicleState] {
        &self.vehicles
    }

    /// Poses of the vehicles after the last step (or at reset).
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Position noise drawn for each vehicle in the last step (m; 0 for vehicles not in scene).
    pub fn last_noise_m(&self) -> &[f64] {
        &self.noise_m
    }

    /// Colliding pairs found in the last step.
    pub fn collisions(&self) -> &[(usize, usize)] {
        &self.collisions
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Outcome once the episode has ended.
    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    /// Number of vehicles still in the scene.
    pub fn vehicles_in_scene(&self) -> usize {
        self.vehicles.iter().filter(|v| v.in_scene).count()
    }

    /// Advances 0.1 s with one commanded acceleration per vehicle (indexed like `vehicles()`;
    /// missing entries count as 0, entries of vehicles not in the scene are ignored). After the
    /// episode ended, returns the outcome again with zero reward and changes nothing.
    pub fn step(&mut self, accel_cmd_mps2: &[f64]) -> StepReport {
        if let Some(outcome) = self.outcome {
            return StepReport {
                reward: 0.0,
                passed_mask: 0,
                outcome: Some(outcome),
            };
        }
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            self.noise_m[i] = 0.0;
            if !v.in_scene {
                continue;
            }
            let command = accel_cmd_mps2.get(i).copied().unwrap_or(0.0);
            let (psi, _) = advance_vehicle(
                &mut v.s_m,
                &mut v.speed_mps,
                command,
                &self.params,
                &mut self.rng,
            );
            self.noise_m[i] = psi;
            self.poses[i] = v.route.pose(v.s_m);
        }
        let vehicles = &self.vehicles;
        overlapping_pairs(
            &self.poses,
            |i| vehicles[i].in_scene,
            |_, _| true,
            &mut self.collisions,
        );
        let mut passed_mask = 0u64;
        for (i, v) in self.vehicles.iter().enumerate() {
            if v.in_scene && has_passed(v.route, v.s_m) {
                passed_mask |= 1 << i;
            }
        }
        self.steps += 1;
        if !self.collisions.is_empty() {
            self.outcome = Some(Outcome::Collision);
            return StepReport {
                reward: REWARD_STEP + REWARD_COLLISION,
                passed_mask,
                outcome: self.outcome,
            };
        }
        let mut reward = REWARD_STEP + REWARD_PASS * passed_mask.count_ones() as f64;
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            if passed_mask & (1 << i) != 0 {
                v.in_scene = false;
            }
        }
        if self.vehicles.iter().all(|v| !v.in_scene) {
            reward += REWARD_ALL_PASSED;
            self.outcome = Some(Outcome::Success);
        } else if self.steps >= self.params.max_steps {
            self.outcome = Some(Outcome::Timeout);
        }
        StepReport {
            reward,
            passed_mask,
            outcome: self.outcome,
        }
    }
}

/// One step of one vehicle's noisy dynamics (paper eq. 5), shared by the episode simulator and
/// the open-traffic simulator: the command is clipped, the position noise `psi` (drawn from
/// `rng` only when the world is noisy, one standard normal per step) is added to `s`, and the
/// speed is kept in [0, 10] m/s. Returns `(psi, z)`: the noise (m) and the standard normal it
/// was made from (0 in a noise-free world).
#[inline]
pub(crate) fn advance_vehicle(
    s_m: &mut f64,
    speed_mps: &mut f64,
    command_mps2: f64,
    params: &WorldParams,
    rng: &mut EpisodeRng,
) -> (f64, f64) {
    let (c1, c2) = (params.noise_c1, params.noise_c2_m);
    let v0 = *speed_mps;
    let a = applied_accel_mps2(command_mps2, v0);
    let (psi, z) = if c1 != 0.0 || c2 != 0.0 {
        let z: f64 = StandardNormal.sample(rng);
        (z * noise_sigma_m(c1, c2, v0), z)
    } else {
        (0.0, 0.0)
    };
    *s_m += v0 * DT_S + 0.5 * a * DT_S * DT_S + psi;
    *speed_mps = (v0 + a * DT_S).clamp(0.0, SPEED_MAX_MPS);
    (psi, z)
}

/// Collects into `out` (cleared first) every pair `(i, j)`, `i < j`, of poses whose bodies
/// overlap, among the indices `include` accepts and the pairs `tested` accepts (the
/// open-traffic overpass skips pairs of different entrances). Shared collision test of both
/// simulators; pairs come in increasing `(i, j)` order.
#[inline]
pub(crate) fn overlapping_pairs(
    poses: &[Pose],
    include: impl Fn(usize) -> bool,
    tested: impl Fn(usize, usize) -> bool,
    out: &mut Vec<(usize, usize)>,
) {
    out.clear();
    let n = poses.len();
    for i in 0..n {
        if !include(i) {
            continue;
        }
        for j in i + 1..n {
            if include(j) && tested(i, j) && bodies_overlap(&poses[i], &poses[j]) {
                out.push((i, j));
            }
        }
    }
}

/// Whether a vehicle at `s_m` on `route` has passed (rear bumper past the box exit): it leaves
/// the scene. Shared by both simulators.
#[inline]
pub(crate) fn has_passed(route: Route, s_m: f64) -> bool {
    s_m >= route.passed_s_m()
}

#[cfg(test)]
#[path = "sim_tests.rs"]
mod tests;

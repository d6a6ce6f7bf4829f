//! The supervisor: one safety layer behind whichever controller decides. Every cycle it
//! takes the deciding controller's commands and the scene and replaces any command that
//! would break the property it keeps from one cycle to the next (docs/supervisor.md):
//!
//! every vehicle can always stop, braking at 5 m/s^2, a lane gap behind the vehicle ahead in
//! its lane and before every conflict stretch it is not cleared for, whatever the vehicles it
//! yields to do within the limits, as long as each step's position noise stays within
//! `k` standard deviations.
//!
//! Clearance is a per-pair order ([`order`]): the leader of a pair is cleared into the
//! stretch; the follower must be able to stop before its own stretch (or a lane gap behind
//! the leader) until the leader's lower braking envelope ([`envelope`]) is past the leader's
//! stretch, that is until the leader can no longer be inside it whatever it does. Commands
//! are replaced by the largest acceleration not above the proposed one that keeps the
//! property ([`choose`]); full braking always does from a state that has it.
//!
//! For liveness, not safety, a vehicle that must yield somewhere on its route is held
//! before the first stretch it can still stop before (it does not enter the box to wait
//! inside it, blocking others: waits could then form a cycle), whenever full braking can
//! keep that stricter bound.
//!
//! Any number of vehicles on any routes, several per lane, keys unique but arbitrary, new
//! vehicles any cycle. The cost per cycle is quadratic in the vehicles only through a table
//! look-up per pair.

pub mod bound;
pub mod check;
pub mod choose;
pub mod counts;
pub mod envelope;
pub mod order;
pub mod pairs;
pub mod supervised;
#[cfg(test)]
mod tests;

use super::SceneVehicle;
use crate::scenario::params::{NOISE_C1_DEFAULT, NOISE_C2_M};
use crate::scenario::WorldParams;
use counts::{CycleInterventions, Interventions};
use envelope::{braking_envelope, NoiseBound, ENVELOPE_LEN};
use order::{arrival_keys, assign_orders, Candidate, OrderInputs, OrderedPair, PairOrders};

pub use check::Violation;
pub use supervised::Supervised;

/// Default noise bound in standard deviations per step: `P(|z| > 4) = 6.3e-5` per vehicle
/// step, and `k * c1 = 0.27 < 1/2` up to `c1 = 1/15`.
pub const K_SIGMA_DEFAULT: f64 = 4.0;

/// Settings of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// The per-step noise bound protected against.
    pub noise: NoiseBound,
}

impl Default for SupervisorConfig {
    /// `k = 4` at the paper's noise (`c1 = 1/30`, `c2 = 2e-7`).
    fn default() -> Self {
        Self {
            noise: NoiseBound {
                k_sigma: K_SIGMA_DEFAULT,
                noise_c1: NOISE_C1_DEFAULT,
                noise_c2_m: NOISE_C2_M,
            },
        }
    }
}

impl SupervisorConfig {
    /// `k = 4` standard deviations of the noise of `world`.
    pub fn for_world(world: &WorldParams) -> Self {
        Self {
            noise: NoiseBound {
                k_sigma: K_SIGMA_DEFAULT,
                noise_c1: world.noise_c1,
                noise_c2_m: world.noise_c2_m,
            },
        }
    }
}

/// Why a supervisor cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SupervisorError {
    /// The noise bound is not finite, negative, or so wide (`k * c1 >= 1/2`) that a vehicle
    /// going faster could end up behind where braking would leave it.
    #[error("unsound noise bound {0:?}: need finite, non-negative values and k * c1 < 1/2")]
    UnsoundNoise(NoiseBound),
}

/// The supervisor (see the module doc). Create once per session or evaluation worker;
/// `reset` between episodes; `supervise` every cycle.
#[derive(Debug, Clone)]
pub struct Supervisor {
    config: SupervisorConfig,
    /// Orders of the last supervised cycle.
    orders: PairOrders,
    scratch_orders: PairOrders,
    valid: Vec<bool>,
    low: Vec<[f64; ENVELOPE_LEN]>,
    up: Vec<[f64; ENVELOPE_LEN]>,
    keys: Vec<f64>,
    by_s: Vec<usize>,
    candidates: Vec<Candidate>,
    pairs: Vec<OrderedPair>,
    bound: Vec<[f64; ENVELOPE_LEN]>,
    has_leader: Vec<bool>,
    first_lo: Vec<f64>,
    strict: Vec<[f64; ENVELOPE_LEN]>,
    proposed_stop: Vec<f64>,
    interventions: Interventions,
}

impl Supervisor {
    /// A supervisor keeping the property under `config`'s noise bound.
    pub fn new(config: SupervisorConfig) -> Result<Self, SupervisorError> {
        if !config.noise.is_sound() {
            return Err(SupervisorError::UnsoundNoise(config.noise));
        }
        // Build the geometric tables now rather than inside the first timed cycle.
        let _ = pairs::pair_geometry(crate::scenario::Route::DR, crate::scenario::Route::DL);
        Ok(Self {
            config,
            orders: PairOrders::new(),
            scratch_orders: PairOrders::new(),
            valid: Vec::new(),
            low: Vec::new(),
            up: Vec::new(),
            keys: Vec::new(),
            by_s: Vec::new(),
            candidates: Vec::new(),
            pairs: Vec::new(),
            bound: Vec::new(),
            has_leader: Vec::new(),
            first_lo: Vec::new(),
            strict: Vec::new(),
            proposed_stop: Vec::new(),
            interventions: Interventions::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }

    /// Intervention counts so far.
    pub fn interventions(&self) -> &Interventions {
        &self.interventions
    }

    /// Forgets the pair orders and counts (a new episode).
    pub fn reset(&mut self) {
        self.orders.clear();
        self.interventions.clear();
    }

    /// Envelopes, validity and arrival keys of the scene's vehicles.
    fn prepare(&mut self, vehicles: &[SceneVehicle]) {
        let n = vehicles.len();
        let noise = self.config.noise;
        self.valid.clear();
        self.valid.extend(
            vehicles
                .iter()
                .map(|v| v.s_m.is_finite() && v.speed_mps.is_finite()),
        );
        self.low.resize(n, [0.0; ENVELOPE_LEN]);
        self.up.resize(n, [0.0; ENVELOPE_LEN]);
        for (i, v) in vehicles.iter().enumerate() {
            if self.valid[i] {
                braking_envelope(v.s_m, v.speed_mps, &noise, -1.0, &mut self.low[i]);
                braking_envelope(v.s_m, v.speed_mps, &noise, 1.0, &mut self.up[i]);
            }
        }
        arrival_keys(vehicles, &self.valid, &mut self.keys, &mut self.by_s);
    }

    /// Orders the pairs of the prepared scene against the stored orders; the new orders go
    /// to the scratch map (`supervise` then keeps them, `check` does not).
    fn order(&mut self, vehicles: &[SceneVehicle], with_commands: bool) {
        let inputs = OrderInputs {
            vehicles,
            valid: &self.valid,
            upper: &self.up,
            proposed_stop_m: with_commands.then_some(&self.proposed_stop[..]),
        };
        assign_orders(
            &inputs,
            &mut self.keys,
            &self.orders,
            &mut self.candidates,
            &mut self.pairs,
            &mut self.scratch_orders,
        );
    }

    /// Supervises one cycle: replaces, in place, every command of `accel_mps2` (one per
    /// vehicle of `vehicles`, same order) that would break the property. Returns what it did.
    pub fn supervise(
        &mut self,
        vehicles: &[SceneVehicle],
        accel_mps2: &mut [f64],
    ) -> CycleInterventions {
        let n = vehicles.len().min(accel_mps2.len());
        let vehicles = &vehicles[..n];
        self.interventions.begin(n);
        self.prepare(vehicles);
        self.proposed_stop.clear();
        let noise = self.config.noise;
        let mut up = [0.0; envelope::HORIZON_STEPS + 1];
        for (v, &a) in vehicles.iter().zip(accel_mps2.iter()) {
            let a = if a.is_finite() {
                a
            } else {
                -crate::scenario::params::ACCEL_MAX_MPS2
            };
            if v.s_m.is_finite() && v.speed_mps.is_finite() {
                envelope::upper_after_command(v.s_m, v.speed_mps, a, &noise, &mut up);
            }
            self.proposed_stop.push(up[envelope::HORIZON_STEPS]);
        }
        self.order(vehicles, true);
        std::mem::swap(&mut self.orders, &mut self.scratch_orders);
        self.first_lo.clear();
        self.first_lo.resize(n, f64::INFINITY);
        for p in &self.pairs {
            let follower_lo = p.geometry.follower_lo_m;
            let leader_lo =
                pairs::pair_geometry(vehicles[p.leader].route, vehicles[p.follower].route)
                    .map_or(f64::INFINITY, |g| g.follower_lo_m);
            for (k, lo) in [(p.follower, follower_lo), (p.leader, leader_lo)] {
                if lo.is_finite()
                    && self.up[k][envelope::HORIZON_STEPS] + envelope::FLOOR_SLACK_M <= lo
                {
                    self.first_lo[k] = self.first_lo[k].min(lo);
                }
            }
        }
        self.bound.clear();
        self.bound.resize(n, [f64::INFINITY; ENVELOPE_LEN]);
        self.strict.clear();
        self.strict.resize(n, [f64::INFINITY; ENVELOPE_LEN]);
        self.has_leader.clear();
        self.has_leader.resize(n, false);
        for p in &self.pairs {
            let low = &self.low[p.leader];
            bound::tighten(&mut self.bound[p.follower], p, low, f64::INFINITY);
            bound::tighten(
                &mut self.strict[p.follower],
                p,
                low,
                self.first_lo[p.follower],
            );
            self.has_leader[p.follower] = true;
        }
        for (i, v) in vehicles.iter().enumerate() {
            let proposed = accel_mps2[i];
            let decision = if !self.valid[i] {
                choose::Decision::Replace {
                    accel_mps2: -crate::scenario::params::ACCEL_MAX_MPS2,
                    was_unsafe: true,
                }
            } else if !self.has_leader[i] {
                choose::keep_or_brake_if_broken(proposed)
            } else {
                choose::choose_not_blocking(v, proposed, &self.strict[i], &self.bound[i], &noise)
            };
            if let choose::Decision::Replace {
                accel_mps2: a,
                was_unsafe,
            } = decision
            {
                accel_mps2[i] = a;
                self.interventions.replaced(v.key, was_unsafe);
            }
        }
        self.interventions
            .end(|k| vehicles.iter().any(|v| v.key == k));
        self.interventions.last
    }
}

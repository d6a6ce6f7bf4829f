//! The supervisor: one safety layer behind whichever controller decides. Every cycle it
//! takes the deciding controller's commands and the scene and replaces any command that
//! would break the property it keeps from one cycle to the next (docs/supervisor.md):
//!
//! every vehicle can always stop, braking at 5 m/s^2, a lane gap behind the vehicle ahead in
//! its lane and before every conflict stretch it is not cleared for, whatever the vehicles it
//! yields to do within the limits, as long as each step's position noise stays within
//! `k` standard deviations.
//!
//! Clearance comes from one priority list of the vehicles ([`order`]): in a pair whose
//! bodies can meet, the one earlier in the list is cleared into the stretch; the follower
//! must be able to stop before its own stretch (or a lane gap behind the leader) until the
//! leader's lower braking envelope ([`envelope`]) is past the leader's stretch, that is
//! until the leader can no longer be inside it whatever it does. One strict total order
//! means waits never form a cycle (no deadlock); the list changes only by moves that keep
//! the property. Commands are replaced by the largest acceleration not above the proposed
//! one that keeps the property ([`choose`]); full braking always does from a state that has
//! it.
//!
//! Any number of vehicles on any routes, several per lane, keys unique (a repeated key is
//! treated as a broken state and braked), new vehicles any cycle. The cost per cycle is
//! quadratic in the vehicles only through a table look-up per pair; pairs a follower cannot
//! reach this cycle even at full acceleration are skipped.

pub mod bound;
pub mod check;
pub mod choose;
pub mod counts;
pub mod envelope;
pub mod order;
pub mod pairs;
pub mod supervised;
#[cfg(test)]
pub(crate) mod tests;

use super::SceneVehicle;
use crate::control::key_map::KeyMap;
use crate::scenario::params::{ACCEL_MAX_MPS2, NOISE_C1_DEFAULT, NOISE_C2_M};
use crate::scenario::WorldParams;
use counts::{CycleInterventions, Interventions};
use envelope::{NoiseBound, ENVELOPE_LEN, FLOOR_SLACK_M, HORIZON_STEPS};
use order::{assign_orders, update_list, OrderInputs, OrderScratch, PriorityList};
use pairs::OrderedPair;

pub use check::Violation;
pub use supervised::Supervised;

/// Default noise bound in standard deviations per step: `P(|z| > 3) = 2.7e-3` per vehicle
/// step, and `k * c1 = 0.2 < 1/2` up to `c1 = 1/15`. The margins add one step's bound per
/// step ahead, so over an `n`-step braking horizon they are `3 sqrt(n)` standard deviations
/// of the accumulated noise (docs/supervisor.md says why 3, and what 4 costs).
pub const K_SIGMA_DEFAULT: f64 = 3.0;

/// Default of [`SupervisorConfig::progress_after_cycles`]: 1 s of crawling (3 s until
/// 2026-12-17: on validation the set policy's stalls at high flow cost a 4200 veh/h run
/// 2.34 s of mean delay at 3 s and 1.30 s at 1 s; no other controller's figures moved,
/// docs/supervisor.md "Progress").
pub const PROGRESS_AFTER_CYCLES_DEFAULT: u32 = 10;
/// Below this speed (m/s) the head of the priority list counts as crawling: held by its
/// controller. A learned policy that creeps at 0.5-1 m/s holds the list as surely as one
/// that stops (a first rule at 0.5 m/s let such a run stand 60 s without a vehicle passing).
pub const CRAWLING_SPEED_MPS: f64 = 2.0;
/// Least command (m/s^2) proposed for a head of the list the progress rule moves.
pub const PROGRESS_ACCEL_MPS2: f64 = 2.0;

/// Settings of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// The per-step noise bound protected against.
    pub noise: NoiseBound,
    /// The progress rule: once the first vehicle of the priority list still short of its
    /// exit has crawled (below [`CRAWLING_SPEED_MPS`]) this many cycles, its proposed command is
    /// raised to at least [`PROGRESS_ACCEL_MPS2`] until it leaves the head (it passes, or the
    /// list changes), and then checked like any other. Nobody yields to a vehicle that is
    /// first in the list, so it can always go; a controller that holds it (a learned one that
    /// creeps) would otherwise hold everyone behind it. A command of exactly full braking
    /// (-5 m/s^2, what the coordinator's last resort sends everyone) is taken as a deliberate
    /// hold and left alone, as are commands that are not numbers; a raw command below -5 (a
    /// policy's output before the clamp) is not a hold. `None`: off.
    pub progress_after_cycles: Option<u32>,
    /// The box-stall rule (off in this default; the CLI turns it on at 1 s, scoped to the
    /// set policy, `--supervisor-box-stall-s`): a vehicle inside the box (between its box entry
    /// and the point where it has passed) that has crawled (below [`CRAWLING_SPEED_MPS`])
    /// this many cycles in a row is moved ahead in the priority list as far as that is free
    /// (every vehicle it passes can still keep its bound behind it by braking, as any move
    /// of the list), and its proposed command is raised to at least
    /// [`PROGRESS_ACCEL_MPS2`] as the progress rule raises the head's, then checked like any
    /// other. Near capacity a controller that holds vehicles in the box, while the vehicles
    /// it yields to keep arriving and passing it in the list, jams the box for tens of
    /// seconds; the progress rule moves only the list's head. `None`: off.
    pub box_stall_after_cycles: Option<u32>,
    /// Whose decisions the box-stall rule applies to.
    pub box_stall_scope: BoxStallScope,
}

/// Whose decisions the box-stall rule ([`SupervisorConfig::box_stall_after_cycles`])
/// applies to. The stall watch counts every cycle either way, so a vehicle that has stood
/// in the box under one controller is stalled the cycle another that the rule applies to
/// takes over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum BoxStallScope {
    /// Only while the deciding controller may hold vehicles in the box (the set policy).
    ///
    /// Decided by [`crate::control::Controller::may_stall_in_box`]. Near capacity the rule
    /// cut the supervised network's delay by a fifth, while for VICS, which plans its own
    /// box departures, it added a quarter at 4800 veh/h (docs/supervisor.md).
    #[default]
    Holders,
    /// Whoever decides.
    Every,
}

impl Default for SupervisorConfig {
    /// `k = K_SIGMA_DEFAULT` at the paper's noise (`c1 = 1/30`, `c2 = 2e-7`).
    fn default() -> Self {
        Self {
            noise: NoiseBound {
                k_sigma: K_SIGMA_DEFAULT,
                noise_c1: NOISE_C1_DEFAULT,
                noise_c2_m: NOISE_C2_M,
            },
            progress_after_cycles: Some(PROGRESS_AFTER_CYCLES_DEFAULT),
            box_stall_after_cycles: None,
            box_stall_scope: BoxStallScope::Holders,
        }
    }
}

impl SupervisorConfig {
    /// `K_SIGMA_DEFAULT` standard deviations of the noise of `world`.
    pub fn for_world(world: &WorldParams) -> Self {
        Self {
            noise: NoiseBound {
                k_sigma: K_SIGMA_DEFAULT,
                noise_c1: world.noise_c1,
                noise_c2_m: world.noise_c2_m,
            },
            ..Self::default()
        }
    }
}

/// What an order pass is for: it sets whether the commands are known, whether the stored
/// list is updated, and whether the ordered pairs are built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OrderPass {
    /// The checker: no commands, a copy of the list, the pairs.
    Check,
    /// `supervise`: the commands, the stored list, the pairs.
    Supervise,
    /// `follow` (the shadow): the commands, the stored list, no pairs.
    Follow,
}

/// The progress rule's memory: which vehicle heads the list and how long it has crawled.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct HeadWatch {
    /// Key of the first vehicle of the list still short of its exit, last cycle.
    key: Option<usize>,
    /// Cycles it has crawled in a row.
    slow_cycles: u32,
    /// The rule moves it (set once it has crawled long enough, kept while it heads the list).
    moving_it: bool,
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
    /// The priority list after the last supervised cycle (keys, first = highest priority).
    orders: PriorityList,
    scratch_orders: PriorityList,
    order_scratch: OrderScratch,
    valid: Vec<bool>,
    low: Vec<[f64; ENVELOPE_LEN]>,
    up: Vec<[f64; ENVELOPE_LEN]>,
    pairs: Vec<OrderedPair>,
    /// First entry of each follower's pairs in `pairs` (sorted by follower), and the end.
    pair_start: Vec<usize>,
    grouped: Vec<OrderedPair>,
    fill: Vec<usize>,
    /// Lower envelope of each supervised vehicle one cycle on, after its sent command.
    low_after: Vec<[f64; ENVELOPE_LEN]>,
    bound: [f64; ENVELOPE_LEN],
    /// Vehicles with a follower outside the property behind them: they pull away.
    pull_away: Vec<bool>,
    /// Proposed commands, finite and within the limits (the controller's intent).
    proposed: Vec<f64>,
    /// Upper stopping point of each vehicle one cycle on at full acceleration: a pair whose
    /// stretch starts beyond it cannot constrain the follower this cycle.
    reach_stop: Vec<f64>,
    interventions: Interventions,
    head: HeadWatch,
    /// Cycles each key has crawled in the box in a row (the box-stall rule), and its
    /// next cycle's map.
    stall_cycles: KeyMap<u32>,
    stall_next: KeyMap<u32>,
    /// Whether each vehicle of the scene is stalled in the box (the box-stall rule).
    stalled: Vec<bool>,
    /// Whether the controller deciding this cycle may hold vehicles in the box (set by
    /// whoever runs the supervisor behind it; `true` until told otherwise).
    decider_may_stall: bool,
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
            orders: PriorityList::new(),
            scratch_orders: PriorityList::new(),
            order_scratch: OrderScratch::default(),
            valid: Vec::new(),
            low: Vec::new(),
            up: Vec::new(),
            pairs: Vec::new(),
            pair_start: Vec::new(),
            grouped: Vec::new(),
            fill: Vec::new(),
            low_after: Vec::new(),
            bound: [f64::INFINITY; ENVELOPE_LEN],
            pull_away: Vec::new(),
            proposed: Vec::new(),
            reach_stop: Vec::new(),
            interventions: Interventions::default(),
            head: HeadWatch::default(),
            stall_cycles: KeyMap::default(),
            stall_next: KeyMap::default(),
            stalled: Vec::new(),
            decider_may_stall: true,
        })
    }

    /// Says whether the controller whose commands the next cycles check may hold vehicles
    /// standing in the box ([`crate::control::Controller::may_stall_in_box`]); with the
    /// default scope the box-stall rule moves stalled vehicles only while it may. A
    /// supervisor that is never told assumes it may (the rule then applies as configured).
    pub fn set_decider_may_stall(&mut self, may_stall: bool) {
        self.decider_may_stall = may_stall;
    }

    /// Whether the box-stall rule moves stalled vehicles this cycle.
    fn box_stall_applies(&self) -> bool {
        self.config.box_stall_after_cycles.is_some()
            && (self.config.box_stall_scope == BoxStallScope::Every || self.decider_may_stall)
    }

    /// The settings.
    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }

    /// Intervention counts so far.
    pub fn interventions(&self) -> &Interventions {
        &self.interventions
    }

    /// Keys in priority order after the last supervised cycle (first = cleared first).
    pub fn priority_keys(&self) -> &[usize] {
        &self.orders
    }

    /// Forgets the priority list and counts (a new episode).
    pub fn reset(&mut self) {
        self.orders.clear();
        self.interventions.clear();
        self.head = HeadWatch::default();
        self.stall_cycles.clear();
    }

    /// The box-stall rule's watch (see [`SupervisorConfig::box_stall_after_cycles`]): counts
    /// each valid vehicle's crawling cycles in the box and marks those stalled long enough.
    fn update_stalls(&mut self, vehicles: &[SceneVehicle]) {
        self.stalled.clear();
        self.stalled.resize(vehicles.len(), false);
        let Some(after) = self.config.box_stall_after_cycles else {
            return;
        };
        let applies = self.box_stall_applies();
        self.stall_next.clear();
        for (i, v) in vehicles.iter().enumerate() {
            let in_box = v.s_m >= v.route.box_entry_s_m() && v.s_m < v.route.passed_s_m();
            if !self.valid[i] || !in_box || v.speed_mps >= CRAWLING_SPEED_MPS {
                continue;
            }
            let cycles = self.stall_cycles.get(&v.key).copied().unwrap_or(0) + 1;
            self.stall_next.insert(v.key, cycles);
            self.stalled[i] = applies && cycles >= after;
        }
        std::mem::swap(&mut self.stall_cycles, &mut self.stall_next);
    }

    /// The progress rule (see [`SupervisorConfig::progress_after_cycles`]): the index of the
    /// head of the list to move this cycle, if any. Updates the watch.
    fn head_to_move(&mut self, vehicles: &[SceneVehicle]) -> Option<usize> {
        let after = self.config.progress_after_cycles?;
        let head = self
            .order_scratch
            .in_priority_order()
            .iter()
            .copied()
            .find(|&i| self.valid[i] && vehicles[i].s_m < vehicles[i].route.passed_s_m());
        let Some(i) = head else {
            self.head = HeadWatch::default();
            return None;
        };
        let v = &vehicles[i];
        let slow = v.speed_mps < CRAWLING_SPEED_MPS;
        if self.head.key != Some(v.key) {
            self.head = HeadWatch {
                key: Some(v.key),
                slow_cycles: 0,
                moving_it: false,
            };
        }
        self.head.slow_cycles = if slow { self.head.slow_cycles + 1 } else { 0 };
        if self.head.slow_cycles >= after {
            self.head.moving_it = true;
        }
        self.head.moving_it.then_some(i)
    }

    /// Envelopes and validity of the scene's vehicles.
    fn prepare(&mut self, vehicles: &[SceneVehicle]) {
        let n = vehicles.len();
        let noise = self.config.noise;
        self.valid.clear();
        self.valid.extend(
            vehicles
                .iter()
                .map(|v| v.s_m.is_finite() && v.speed_mps.is_finite()),
        );
        self.order_scratch
            .mark_repeated_keys(vehicles, &mut self.valid);
        self.low.resize(n, [0.0; ENVELOPE_LEN]);
        self.up.resize(n, [0.0; ENVELOPE_LEN]);
        for (i, v) in vehicles.iter().enumerate() {
            if self.valid[i] {
                envelope::braking_envelopes(
                    v.s_m,
                    v.speed_mps,
                    &noise,
                    &mut self.low[i],
                    &mut self.up[i],
                );
            }
        }
    }

    /// Orders the pairs of the prepared scene for `pass` (see [`OrderPass`]).
    fn order(&mut self, vehicles: &[SceneVehicle], pass: OrderPass) {
        let with_commands = pass != OrderPass::Check;
        let stall_rule = with_commands && self.box_stall_applies();
        let inputs = OrderInputs {
            vehicles,
            valid: &self.valid,
            upper: &self.up,
            lower: &self.low,
            proposed_mps2: with_commands.then_some(&self.proposed[..]),
            stalled: stall_rule.then_some(&self.stalled[..]),
        };
        let list = if pass == OrderPass::Check {
            self.scratch_orders.clone_from(&self.orders);
            &mut self.scratch_orders
        } else {
            &mut self.orders
        };
        if pass == OrderPass::Follow {
            update_list(&inputs, list, &mut self.order_scratch);
        } else {
            assign_orders(&inputs, list, &mut self.order_scratch, &mut self.pairs);
        }
    }

    /// The proposed commands within the limits (the controller's intent the list follows).
    fn propose(&mut self, accel_mps2: &[f64]) {
        self.proposed.clear();
        self.proposed.extend(accel_mps2.iter().map(|&a| {
            if a.is_finite() {
                a.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
            } else {
                -ACCEL_MAX_MPS2
            }
        }));
    }

    /// The proposed commands within the limits, and each vehicle's upper stopping point
    /// one cycle on at full acceleration.
    fn reach(&mut self, vehicles: &[SceneVehicle], accel_mps2: &[f64]) {
        let noise = self.config.noise;
        let mut up = [0.0; HORIZON_STEPS + 1];
        self.propose(accel_mps2);
        self.reach_stop.clear();
        for (i, v) in vehicles.iter().enumerate() {
            if self.valid[i] {
                envelope::upper_after_command(v.s_m, v.speed_mps, ACCEL_MAX_MPS2, &noise, &mut up);
                self.reach_stop.push(up[HORIZON_STEPS]);
            } else {
                self.reach_stop.push(f64::INFINITY);
            }
        }
    }

    /// Marks the leaders of followers whose state is outside the property for their pair
    /// (braking cannot keep their bound): they are sent the largest command their own
    /// bound allows, so that the follower gets back into the property as soon as it can.
    fn mark_recovery(&mut self, n: usize) {
        self.pull_away.clear();
        self.pull_away.resize(n, false);
        for p in &self.pairs {
            if !p.follower_keeps {
                self.pull_away[p.leader] = true;
            }
        }
    }

    /// Sorts the pairs by follower and records where each follower's start.
    fn group_pairs(&mut self, n: usize) {
        // Counting sort: the followers are scene indices below n.
        self.pair_start.clear();
        self.pair_start.resize(n + 1, 0);
        for p in &self.pairs {
            self.pair_start[p.follower + 1] += 1;
        }
        for i in 0..n {
            self.pair_start[i + 1] += self.pair_start[i];
        }
        self.grouped.clear();
        self.grouped.extend_from_slice(&self.pairs);
        let mut next = std::mem::take(&mut self.fill);
        next.clear();
        next.extend_from_slice(&self.pair_start[..n]);
        for p in &self.pairs {
            self.grouped[next[p.follower]] = *p;
            next[p.follower] += 1;
        }
        self.fill = next;
        std::mem::swap(&mut self.pairs, &mut self.grouped);
    }

    /// The decision for vehicle `i`, whose leaders' commands of this cycle are sent: its
    /// bound one cycle on reads each leader's lower envelope after its sent command.
    fn decide(&mut self, vehicles: &[SceneVehicle], i: usize, proposed: f64) -> choose::Decision {
        self.bound = [f64::INFINITY; ENVELOPE_LEN];
        let mut has_leader = false;
        for p in &self.pairs[self.pair_start[i]..self.pair_start[i + 1]] {
            // A stretch beyond where the follower can stop even after full acceleration
            // cannot bind this cycle (the envelope is monotone in the command and in time).
            if self.reach_stop[i] + FLOOR_SLACK_M <= p.geometry.follower_lo_m {
                continue;
            }
            bound::tighten_after(&mut self.bound, p, &self.low_after[p.leader]);
            has_leader = true;
        }
        if has_leader {
            choose::choose(
                &vehicles[i],
                proposed,
                &self.bound,
                &self.up[i],
                &self.config.noise,
            )
        } else {
            choose::keep_or_brake_if_broken(proposed)
        }
    }

    /// Updates the priority list as [`Supervisor::supervise`] would for `vehicles` and the
    /// proposed `accel_mps2`, without deciding anything: a shadow that keeps the list a
    /// supervisor behind the same controller would hold (the set policy's list input; the
    /// list is assigned before any command is replaced, so it is the same list).
    pub fn follow(&mut self, vehicles: &[SceneVehicle], accel_mps2: &[f64]) {
        let n = vehicles.len().min(accel_mps2.len());
        let vehicles = &vehicles[..n];
        self.prepare(vehicles);
        self.propose(&accel_mps2[..n]);
        self.update_stalls(vehicles);
        self.order(vehicles, OrderPass::Follow);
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
        self.reach(vehicles, accel_mps2);
        self.update_stalls(vehicles);
        self.order(vehicles, OrderPass::Supervise);
        self.group_pairs(n);
        self.low_after.resize(n, [0.0; ENVELOPE_LEN]);
        for i in 0..n {
            if !self.valid[i] {
                accel_mps2[i] = -ACCEL_MAX_MPS2;
                self.interventions.replaced(vehicles[i].key, true);
            }
        }
        self.mark_recovery(n);
        let move_head = self.head_to_move(vehicles);
        // Leaders come first in the list: each follower's bound reads its leaders' sent
        // commands of this cycle.
        for m in 0..self.order_scratch.in_priority_order().len() {
            let i = self.order_scratch.in_priority_order()[m];
            let decision = if self.pull_away[i] {
                // Recovery: the best a leader can do for a follower outside the property
                // is to get away from it as fast as its own bound allows.
                match self.decide(vehicles, i, ACCEL_MAX_MPS2) {
                    choose::Decision::Keep if accel_mps2[i] == ACCEL_MAX_MPS2 => {
                        choose::Decision::Keep
                    }
                    choose::Decision::Keep => choose::Decision::Replace {
                        accel_mps2: ACCEL_MAX_MPS2,
                        was_unsafe: false,
                    },
                    replaced => replaced,
                }
            } else if (move_head == Some(i) || self.stalled[i])
                && accel_mps2[i] < PROGRESS_ACCEL_MPS2
                && accel_mps2[i] != -ACCEL_MAX_MPS2
            {
                // Progress: the head goes at least this hard, if the property allows.
                match self.decide(vehicles, i, PROGRESS_ACCEL_MPS2) {
                    choose::Decision::Keep => choose::Decision::Replace {
                        accel_mps2: PROGRESS_ACCEL_MPS2,
                        was_unsafe: false,
                    },
                    replaced => replaced,
                }
            } else {
                self.decide(vehicles, i, accel_mps2[i])
            };
            if let choose::Decision::Replace {
                accel_mps2: a,
                was_unsafe,
            } = decision
            {
                accel_mps2[i] = a;
                self.interventions.replaced(vehicles[i].key, was_unsafe);
            }
            let v = &vehicles[i];
            envelope::lower_after_command(
                v.s_m,
                v.speed_mps,
                accel_mps2[i],
                &self.config.noise,
                &mut self.low_after[i],
            );
        }
        self.interventions
            .end(|k| vehicles.iter().any(|v| v.key == k));
        self.interventions.last
    }
}

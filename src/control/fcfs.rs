//! `fcfs`: a reservation controller in the spirit of AIM (Dresner & Stone).
//!
//! Vehicles are served in a priority order: first come (earliest possible arrival at the
//! box when first seen, committed vehicles first), first served. Every step, from the
//! measured state, each vehicle in turn
//! - books the time its body occupies each conflict stretch it shares with vehicles ahead of
//!   it in the order (`scenario::conflict(a, b).stretch_m`, widened by a space margin): its
//!   occupancy must not meet theirs, with a time margin, so it goes through either after
//!   the other has left (the usual case) or, if it can, entirely before the other arrives;
//! - keeps a safe gap to the vehicle ahead in its lane: on the shared approach lane, and on
//!   the shared exit lane when merging, its position and its stopping point stay a
//!   geometric gap (see [`crate::scenario::lanes`]) plus a margin behind the leader's;
//! - leaves the vehicles behind it in its lane room to stop (it never brakes so hard that
//!   a follower braking at full rate would hit it);
//! - drives the earliest profile of the delayed full-acceleration family (see [`profile`],
//!   [`search`]) that keeps all this over the planning horizon, and applies its first step.
//!
//! Plans use the prior model; the margins absorb the noise between two re-plans. The order
//! changes only in two ways, both keeping every current plan valid: a vehicle that went
//! through before a vehicle ahead of it moves ahead of it, and a vehicle that can no
//! longer keep a booking (it cannot stop before the stretch any more) hands it over and
//! moves ahead of the other vehicle, which then yields (the step is re-planned at once).

pub mod profile;
pub mod search;

use super::{ControlError, Controller, DecisionInfo, Scene};
use crate::scenario::lanes::follow_gap_m;
use crate::scenario::params::{ACCEL_MAX_MPS2, APPROACH_M, DT_S, SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use crate::scenario::{conflict, share_approach, share_exit, Arm, Route};
use profile::{stopping_distance_m, Bounds, PlanBuffers};
use search::{earliest_plan, kept, Booking, Kept, Search};

/// Tuning of [`Fcfs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FcfsConfig {
    /// Widening of every conflict stretch, on both ends and both routes (m).
    pub space_margin_m: f64,
    /// Steps a vehicle waits after the vehicle ahead left the shared stretch.
    pub time_margin_steps: usize,
    /// Extra gap to the leader in the lane beyond the geometric gap (m).
    pub gap_margin_m: f64,
    /// Planning horizon (steps).
    pub horizon_steps: usize,
}

impl Default for FcfsConfig {
    fn default() -> Self {
        Self {
            space_margin_m: 0.4,
            time_margin_steps: 1,
            gap_margin_m: 0.8,
            horizon_steps: 600,
        }
    }
}

/// One merge of a vehicle behind the vehicle at scene index `holder`: until `end_step`,
/// stay at or before `free_below_m` (off the stretch) or at or before the holder's position
/// plus `offset_m` (and likewise for the stopping points).
#[derive(Debug, Clone, Copy)]
struct Trail {
    holder: usize,
    free_below_m: f64,
    offset_m: f64,
    end_step: usize,
}

/// The reservation controller (see the module doc).
#[derive(Debug, Clone)]
pub struct Fcfs {
    config: FcfsConfig,
    /// Priority order as vehicle keys (persistent across steps).
    order_keys: Vec<usize>,
    /// Priority order of this step as scene indices.
    order: Vec<usize>,
    /// Planned positions, `horizon + 1` per scene index.
    plan_s: Vec<f64>,
    /// Planned speeds, `horizon + 1` per scene index.
    plan_v: Vec<f64>,
    /// Last planned step of each scene index (passing step or horizon).
    plan_last: Vec<usize>,
    s_max: Vec<f64>,
    stop_max: Vec<f64>,
    s_min: Vec<f64>,
    slow_s: Vec<f64>,
    slow_v: Vec<f64>,
    bookings: Vec<Booking>,
    trails: Vec<Trail>,
    new_keys: Vec<(f64, usize)>,
    promotions: Vec<(usize, usize)>,
    sneaks: Vec<(usize, usize)>,
    /// Places in the order held by one entrance's vehicles (scratch of `update_order`).
    lane_slots: Vec<usize>,
    /// Those vehicles as (scene index, key) (scratch of `update_order`).
    lane_members: Vec<(usize, usize)>,
    handovers: u64,
}

impl Default for Fcfs {
    fn default() -> Self {
        Self::new(FcfsConfig::default())
    }
}

impl Fcfs {
    /// A controller with the given tuning.
    pub fn new(config: FcfsConfig) -> Self {
        // Build the geometric tables now rather than inside the first timed decision.
        let _ = conflict(Route::DR, Route::DL);
        let _ = follow_gap_m(Route::DR, Route::DL);
        Self {
            config,
            order_keys: Vec::new(),
            order: Vec::new(),
            plan_s: Vec::new(),
            plan_v: Vec::new(),
            plan_last: Vec::new(),
            s_max: vec![0.0; config.horizon_steps + 1],
            stop_max: vec![0.0; config.horizon_steps + 1],
            s_min: vec![0.0; config.horizon_steps + 1],
            slow_s: vec![0.0; config.horizon_steps + 1],
            slow_v: vec![0.0; config.horizon_steps + 1],
            bookings: Vec::new(),
            trails: Vec::new(),
            new_keys: Vec::new(),
            promotions: Vec::new(),
            sneaks: Vec::new(),
            lane_slots: Vec::new(),
            lane_members: Vec::new(),
            handovers: 0,
        }
    }

    /// Priority hand-overs since creation: bookings or merges a vehicle could no longer
    /// keep (it could not stop in time), after which the other vehicle yielded.
    pub fn handovers(&self) -> u64 {
        self.handovers
    }

    /// Brings the persistent order up to date with the scene and maps it to scene indices.
    fn update_order(&mut self, scene: &Scene<'_>) {
        let vehicles = scene.vehicles;
        self.order_keys
            .retain(|k| vehicles.iter().any(|v| v.key == *k));
        self.new_keys.clear();
        for v in vehicles {
            if !self.order_keys.contains(&v.key) {
                self.new_keys
                    .push((arrival_key_s(v.route, v.s_m, v.speed_mps), v.key));
            }
        }
        self.new_keys
            .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        self.order_keys
            .extend(self.new_keys.iter().map(|&(_, k)| k));
        self.order.clear();
        for k in &self.order_keys {
            if let Some(i) = vehicles.iter().position(|v| v.key == *k) {
                self.order.push(i);
            }
        }
        // Lane order: within one entrance, the vehicle further along goes first. Each
        // entrance keeps the places it holds in the order, and its vehicles are sorted
        // into them by position (stable; O(n log n) for any number per lane).
        debug_assert_eq!(self.order.len(), self.order_keys.len());
        for arm in Arm::ALL {
            self.lane_slots.clear();
            self.lane_slots.extend(
                (0..self.order.len()).filter(|&a| vehicles[self.order[a]].route.entrance() == arm),
            );
            if self.lane_slots.len() < 2 {
                continue;
            }
            self.lane_members.clear();
            self.lane_members.extend(
                self.lane_slots
                    .iter()
                    .map(|&a| (self.order[a], self.order_keys[a])),
            );
            self.lane_members
                .sort_by(|x, y| vehicles[y.0].s_m.total_cmp(&vehicles[x.0].s_m));
            for (&a, &(i, k)) in self.lane_slots.iter().zip(&self.lane_members) {
                self.order[a] = i;
                self.order_keys[a] = k;
            }
        }
    }

    /// Plans the vehicle at scene index `i` against those planned before it.
    fn plan_one(&mut self, scene: &Scene<'_>, rank: usize) -> u32 {
        let h = self.config.horizon_steps;
        let ms = self.config.space_margin_m;
        let i = self.order[rank];
        let me = scene.vehicles[i];
        self.s_max.iter_mut().for_each(|x| *x = f64::INFINITY);
        self.stop_max.iter_mut().for_each(|x| *x = f64::INFINITY);
        self.bookings.clear();
        self.trails.clear();
        for &j in &self.order[..rank] {
            let other = scene.vehicles[j];
            let js = &self.plan_s[j * (h + 1)..(j + 1) * (h + 1)];
            let jv = &self.plan_v[j * (h + 1)..(j + 1) * (h + 1)];
            let j_last = self.plan_last[j];
            let j_passes = js[j_last] >= other.route.passed_s_m();
            if share_approach(me.route, other.route) {
                if other.s_m <= me.s_m {
                    continue;
                }
                // Car following while the leader can still touch us.
                let gap = follow_gap_m(other.route, me.route) + self.config.gap_margin_m;
                let reach = conflict(me.route, other.route)
                    .map(|c| c.stretch_m[1].1)
                    .unwrap_or_else(|| other.route.passed_s_m());
                for k in 0..=h {
                    let gone = k >= j_last && j_passes;
                    let (sk, vk) = if k <= j_last {
                        (js[k], jv[k])
                    } else {
                        (js[j_last], jv[j_last])
                    };
                    if gone || sk > reach {
                        break;
                    }
                    self.s_max[k] = self.s_max[k].min(sk - gap);
                    self.stop_max[k] = self.stop_max[k].min(sk + stopping_distance_m(vk) - gap);
                }
                continue;
            }
            let Some(c) = conflict(me.route, other.route) else {
                continue;
            };
            let (my_lo, my_hi) = (c.stretch_m[0].0 - ms, c.stretch_m[0].1 + ms);
            let their_hi = c.stretch_m[1].1 + ms;
            if me.s_m > my_hi || other.s_m > their_hi {
                continue; // one of us is past the stretch already
            }
            // The first step at which the other vehicle is out of its stretch for good.
            let out_step = (0..=j_last)
                .find(|&k| js[k] > their_hi || (j_passes && k == j_last))
                .unwrap_or(h + 1);
            if share_exit(me.route, other.route) {
                // Merging: trail the leader into the exit lane, by a geometric gap in the
                // lane's coordinate, once on the stretch.
                let gap = follow_gap_m(other.route, me.route) + self.config.gap_margin_m;
                let offset_m = me.route.box_exit_s_m() - other.route.box_exit_s_m() - gap;
                if me.s_m > my_lo && me.s_m > other.s_m + offset_m {
                    // Already merging ahead of it: it has to trail us instead.
                    self.promotions.push((i, j));
                    continue;
                }
                self.trails.push(Trail {
                    holder: j,
                    free_below_m: my_lo,
                    offset_m,
                    end_step: out_step.min(h + 1),
                });
                continue;
            }
            // The first step at which the other vehicle is on its stretch.
            let their_lo = c.stretch_m[1].0 - ms;
            let in_step = (0..=j_last).find(|&k| js[k] >= their_lo).unwrap_or(h + 1);
            let mt = self.config.time_margin_steps;
            self.bookings.push(Booking {
                holder: j,
                lo_m: my_lo,
                hi_m: my_hi,
                before_step: in_step.checked_sub(mt + 1).filter(|&k| k >= 1 && k <= h),
                after_step: (out_step + mt).min(h),
                enabled: true,
            });
        }
        // Least progress that lets the vehicles behind in the lane still stop behind us.
        let lambda_cap = self.lower_bound_delay(scene, i);
        let mut slowest = PlanBuffers {
            s_m: &mut self.slow_s,
            speed_mps: &mut self.slow_v,
        };
        let slow_last = profile::finish(
            me.s_m,
            me.speed_mps,
            lambda_cap,
            me.route.passed_s_m(),
            &mut slowest,
        );
        // Trails the slowest allowed profile cannot keep are handed over.
        for tr in &self.trails {
            let j = tr.holder;
            let js = &self.plan_s[j * (h + 1)..(j + 1) * (h + 1)];
            let jv = &self.plan_v[j * (h + 1)..(j + 1) * (h + 1)];
            let j_last = self.plan_last[j];
            let at = |k: usize| k.min(j_last);
            let keepable = (1..tr.end_step.min(slow_last + 1))
                .all(|k| self.slow_s[k] <= tr.free_below_m.max(js[at(k)] + tr.offset_m));
            if !keepable {
                self.handovers += 1;
                self.promotions.push((i, j));
                continue;
            }
            for k in 0..tr.end_step.min(h + 1) {
                let (sk, vk) = (js[at(k)], jv[at(k)]);
                let s_cap = tr.free_below_m.max(sk + tr.offset_m);
                let stop_cap = tr
                    .free_below_m
                    .max(sk + stopping_distance_m(vk) + tr.offset_m);
                self.s_max[k] = self.s_max[k].min(s_cap);
                self.stop_max[k] = self.stop_max[k].min(stop_cap);
            }
        }
        let bounds = Bounds {
            s_max_m: &self.s_max,
            stop_max_m: &self.stop_max,
        };
        let mut out = PlanBuffers {
            s_m: &mut self.plan_s[i * (h + 1)..(i + 1) * (h + 1)],
            speed_mps: &mut self.plan_v[i * (h + 1)..(i + 1) * (h + 1)],
        };
        let (passed, mut rollouts) = (me.route.passed_s_m(), 0);
        // Search; a booking that can be kept neither way is handed over and the search
        // repeated without it.
        let lambda = loop {
            let r = earliest_plan(
                me.s_m,
                me.speed_mps,
                passed,
                lambda_cap,
                &bounds,
                &self.bookings,
                &mut out,
                &mut self.plan_last[i],
                &mut rollouts,
            );
            match r {
                Search::Found { lambda_s } => break Some(lambda_s),
                Search::Infeasible => break None,
                Search::Blocked(k) => {
                    self.bookings[k].enabled = false;
                    self.handovers += 1;
                    self.promotions.push((i, self.bookings[k].holder));
                    tracing::debug!(
                        cycle = scene.cycle,
                        vehicle = me.key,
                        "fcfs: booking handed over"
                    );
                }
            }
        };
        // Going through before a vehicle ahead in the order puts us ahead of it.
        if let Some(l) = lambda {
            for b in self.bookings.iter().filter(|b| b.enabled) {
                if kept(me.s_m, me.speed_mps, l, passed, b) == Some(Kept::Before) {
                    self.sneaks.push((i, b.holder));
                }
            }
        }
        rollouts
    }

    /// The largest delay of vehicle `i` that still lets every vehicle behind it in its lane
    /// stop behind it (braking at full rate), while it is within their reach.
    fn lower_bound_delay(&mut self, scene: &Scene<'_>, i: usize) -> f64 {
        let me = scene.vehicles[i];
        let h = self.config.horizon_steps;
        let mut any = false;
        let mut last_k = 0;
        self.s_min.iter_mut().for_each(|x| *x = f64::NEG_INFINITY);
        for f in scene.vehicles {
            if !share_approach(me.route, f.route) || f.s_m >= me.s_m {
                continue;
            }
            let reach = conflict(f.route, me.route)
                .map(|c| c.stretch_m[1].1)
                .unwrap_or_else(|| me.route.passed_s_m());
            if me.s_m > reach {
                continue;
            }
            let gap = follow_gap_m(me.route, f.route) + LOWER_BOUND_MARGIN_M;
            any = true;
            let (mut s, mut v) = (f.s_m, f.speed_mps);
            for k in 1..=h {
                let v_next = (v - ACCEL_MAX_MPS2 * DT_S).max(0.0);
                s += 0.5 * (v + v_next) * DT_S;
                v = v_next;
                self.s_min[k] = self.s_min[k].max((s + gap).min(reach));
                if v == 0.0 {
                    last_k = last_k.max(k);
                    break;
                }
            }
        }
        if !any {
            return f64::INFINITY;
        }
        // Stopped followers bound us by a constant: one step beyond the last stop suffices.
        let end = (last_k + 2).min(h + 1);
        for k in last_k + 1..end {
            self.s_min[k] = self.s_min[last_k];
        }
        profile::latest_delay_s(me.s_m, me.speed_mps, &self.s_min[..end])
    }

    /// Moves vehicle `i` just ahead of vehicle `holder` in the order (if behind it).
    fn promote(&mut self, scene: &Scene<'_>, i: usize, holder: usize) {
        let (ki, kh) = (scene.vehicles[i].key, scene.vehicles[holder].key);
        let (Some(pi), Some(ph)) = (
            self.order_keys.iter().position(|k| *k == ki),
            self.order_keys.iter().position(|k| *k == kh),
        ) else {
            return;
        };
        if pi > ph {
            let k = self.order_keys.remove(pi);
            self.order_keys.insert(ph, k);
        }
    }

    /// Applies and clears a list of promotions.
    fn apply(&mut self, scene: &Scene<'_>, sneaks: bool) {
        let list = std::mem::take(if sneaks {
            &mut self.sneaks
        } else {
            &mut self.promotions
        });
        for &(i, holder) in &list {
            self.promote(scene, i, holder);
        }
        let back = if sneaks {
            &mut self.sneaks
        } else {
            &mut self.promotions
        };
        *back = list;
        back.clear();
    }
}

/// Margin of the least progress a leader keeps ahead of a follower's full-braking path (m).
const LOWER_BOUND_MARGIN_M: f64 = 0.3;
/// Re-plans within one step after priority hand-overs.
const MAX_REPLANS: usize = 3;

/// Sort key of a new vehicle: its earliest possible arrival of the front bumper at the box
/// (s), negative (how far in, in metres) for vehicles already in, and committed vehicles
/// (that cannot stop before the box) ahead of all others.
fn arrival_key_s(route: Route, s_m: f64, speed_mps: f64) -> f64 {
    let _ = route;
    let to_box = APPROACH_M - (s_m + VEHICLE_LENGTH_M / 2.0);
    if to_box <= 0.0 {
        return -1e6 + to_box;
    }
    let t = time_to_cover_s(to_box, speed_mps);
    if stopping_distance_m(speed_mps) > to_box {
        t - 1e3
    } else {
        t
    }
}

/// Time to cover `d_m` from `v_mps` at full acceleration up to 10 m/s (s).
fn time_to_cover_s(d_m: f64, v_mps: f64) -> f64 {
    let a = ACCEL_MAX_MPS2;
    let t1 = (SPEED_MAX_MPS - v_mps) / a;
    let d1 = 0.5 * (v_mps + SPEED_MAX_MPS) * t1;
    if d_m <= d1 {
        (-v_mps + (v_mps * v_mps + 2.0 * a * d_m).sqrt()) / a
    } else {
        t1 + (d_m - d1) / SPEED_MAX_MPS
    }
}

impl Controller for Fcfs {
    fn name(&self) -> &str {
        "fcfs"
    }

    fn reset(&mut self) {
        self.order_keys.clear();
        self.promotions.clear();
        self.sneaks.clear();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        let n = scene.vehicles.len();
        if accel_mps2.len() != n {
            return Err(ControlError::Failed(format!(
                "{} commands for {n} vehicles",
                accel_mps2.len()
            )));
        }
        let h = self.config.horizon_steps;
        if self.plan_s.len() < n * (h + 1) {
            self.plan_s.resize(n * (h + 1), 0.0);
            self.plan_v.resize(n * (h + 1), 0.0);
        }
        self.plan_last.clear();
        self.plan_last.resize(n, 0);
        let mut iterations = 0;
        for attempt in 0..=MAX_REPLANS {
            self.update_order(scene);
            for rank in 0..self.order.len() {
                iterations += self.plan_one(scene, rank);
            }
            if self.promotions.is_empty() || attempt == MAX_REPLANS {
                break;
            }
            self.apply(scene, false);
            self.sneaks.clear();
        }
        for (i, a) in accel_mps2.iter_mut().enumerate() {
            let v = &self.plan_v[i * (h + 1)..];
            *a = if self.plan_last[i] >= 1 {
                ((v[1] - v[0]) / DT_S).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
            } else {
                ACCEL_MAX_MPS2
            };
        }
        self.apply(scene, false);
        self.apply(scene, true);
        Ok(DecisionInfo {
            budget_exhausted: false,
            iterations,
        })
    }
}

#[cfg(test)]
#[path = "fcfs/tests.rs"]
mod tests;

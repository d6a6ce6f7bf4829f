//! Who yields to whom: for every pair of vehicles whose bodies can meet, one is the leader
//! (cleared into the shared stretch) and the other the follower (it must be able to stop
//! before the stretch, or a lane gap behind the leader, until the leader is past it).
//!
//! The order of a pair only changes where that is free: a vehicle that can no longer stop
//! before its stretch leads; when both can still stop, the one that can arrive first leads
//! (with hysteresis); when neither can, the previous order stands.

use super::envelope::{FLOOR_SLACK_M, HORIZON_STEPS};
use super::pairs::{pair_geometry, PairGeometry};
use crate::control::SceneVehicle;
use crate::scenario::params::{ACCEL_MAX_MPS2, APPROACH_M, SPEED_MAX_MPS};
use std::collections::HashMap;

/// A new leader must be able to arrive this much earlier than the current one (s).
pub const ORDER_HYSTERESIS_S: f64 = 0.3;
/// Lane order: a vehicle's arrival key is at least its lane leader's plus this (s).
const LANE_KEY_STEP_S: f64 = 1e-3;

/// A follower (scene index) and its leader, with their geometry.
#[derive(Debug, Clone, Copy)]
pub struct OrderedPair {
    /// Scene index of the follower.
    pub follower: usize,
    /// Scene index of the leader.
    pub leader: usize,
    /// Geometry of the follower's route against the leader's.
    pub geometry: &'static PairGeometry,
}

/// Unordered pair of vehicle keys (smaller first) to the key of its leader.
pub type PairOrders = HashMap<(usize, usize), usize>;

/// Earliest time (s) at which a vehicle at `(s, v)` can reach the box entry accelerating at
/// 5 m/s^2 up to 10 m/s; vehicles past the entry get minus the distance past it (so the
/// one deepest in the box comes first).
pub fn arrival_key_s(s_m: f64, speed_mps: f64) -> f64 {
    let d = APPROACH_M - s_m;
    if d <= 0.0 {
        return d;
    }
    let v = speed_mps.clamp(0.0, SPEED_MAX_MPS);
    let t_top = (SPEED_MAX_MPS - v) / ACCEL_MAX_MPS2;
    let d_top = v * t_top + 0.5 * ACCEL_MAX_MPS2 * t_top * t_top;
    if d <= d_top {
        ((v * v + 2.0 * ACCEL_MAX_MPS2 * d).sqrt() - v) / ACCEL_MAX_MPS2
    } else {
        t_top + (d - d_top) / SPEED_MAX_MPS
    }
}

/// Fills `keys` with the vehicles' arrival keys, raised so that within one approach lane a
/// vehicle never comes before the one ahead of it. `by_s` is scratch.
pub fn arrival_keys(
    vehicles: &[SceneVehicle],
    valid: &[bool],
    keys: &mut Vec<f64>,
    by_s: &mut Vec<usize>,
) {
    keys.clear();
    keys.extend(vehicles.iter().map(|v| arrival_key_s(v.s_m, v.speed_mps)));
    by_s.clear();
    by_s.extend((0..vehicles.len()).filter(|&i| valid[i]));
    by_s.sort_by(|&a, &b| vehicles[b].s_m.total_cmp(&vehicles[a].s_m));
    for (n, &i) in by_s.iter().enumerate() {
        for &j in &by_s[..n] {
            if vehicles[j].route.entrance() == vehicles[i].route.entrance() {
                keys[i] = keys[i].max(keys[j] + LANE_KEY_STEP_S);
            }
        }
    }
}

/// Inputs of the order assignment for one scene.
pub struct OrderInputs<'a> {
    /// The vehicles.
    pub vehicles: &'a [SceneVehicle],
    /// Whether each vehicle's state is usable (finite).
    pub valid: &'a [bool],
    /// Upper braking envelopes, one per vehicle.
    pub upper: &'a [[f64; super::envelope::ENVELOPE_LEN]],
    /// Upper stopping point of each vehicle one cycle on under its proposed command, when
    /// the commands are known: a vehicle its controller keeps able to stop before the
    /// stretch while the other's goes in yields, whatever the arrival keys say (the
    /// supervisor follows the deciding controller's order wherever that is safe).
    pub proposed_stop_m: Option<&'a [f64]>,
}

/// A pair of scene indices whose bodies can still meet, before it is ordered.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    i: usize,
    j: usize,
    /// Geometry with `i` following `j`, and with `j` following `i`.
    gi: &'static PairGeometry,
    gj: &'static PairGeometry,
    /// Whether `i` leads, when the states alone decide it (one cannot stop before its
    /// stretch, or neither can and the order is known).
    fixed_i_leads: Option<bool>,
}

/// Orders every pair of `inputs` whose bodies can still meet: appends to `pairs`, records
/// each order in `next` (cleared first), reading the previous cycle's orders from `prev`.
/// `keys` (arrival keys) are first lowered so that a vehicle the states make lead another
/// also comes before it in key order: the free choices then never close a cycle of waits.
pub fn assign_orders(
    inputs: &OrderInputs<'_>,
    keys: &mut [f64],
    prev: &PairOrders,
    candidates: &mut Vec<Candidate>,
    pairs: &mut Vec<OrderedPair>,
    next: &mut PairOrders,
) {
    let vs = inputs.vehicles;
    collect_candidates(inputs, prev, candidates);
    for _ in 0..4 {
        let mut changed = false;
        for c in candidates.iter() {
            let (l, f) = match c.fixed_i_leads {
                Some(true) => (c.i, c.j),
                Some(false) => (c.j, c.i),
                None => continue,
            };
            if keys[l] > keys[f] - LANE_KEY_STEP_S {
                keys[l] = keys[f] - LANE_KEY_STEP_S;
                changed = true;
            }
        }
        for c in candidates.iter() {
            if vs[c.i].route.entrance() != vs[c.j].route.entrance() {
                continue;
            }
            let (front, behind) = if vs[c.i].s_m >= vs[c.j].s_m {
                (c.i, c.j)
            } else {
                (c.j, c.i)
            };
            if keys[behind] < keys[front] + LANE_KEY_STEP_S {
                keys[behind] = keys[front] + LANE_KEY_STEP_S;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    pairs.clear();
    next.clear();
    for c in candidates.iter() {
        let (a, b) = (&vs[c.i], &vs[c.j]);
        let i_leads = c.fixed_i_leads.unwrap_or_else(|| {
            let (ki, kj) = (keys[c.i], keys[c.j]);
            let stays_out =
                |k: usize, lo: f64| inputs.proposed_stop_m.map(|p| p[k] + FLOOR_SLACK_M <= lo);
            match (
                stays_out(c.i, c.gi.follower_lo_m),
                stays_out(c.j, c.gj.follower_lo_m),
            ) {
                (Some(true), Some(false)) => false,
                (Some(false), Some(true)) => true,
                // The controller sends both in (or keeps both out): first come, first
                // served, with no memory, so that waits never form a cycle.
                _ => ki < kj || (ki == kj && a.key < b.key),
            }
        });
        let (follower, leader, geometry) = if i_leads {
            (c.j, c.i, c.gj)
        } else {
            (c.i, c.j, c.gi)
        };
        let id = if a.key < b.key {
            (a.key, b.key)
        } else {
            (b.key, a.key)
        };
        next.insert(id, vs[leader].key);
        pairs.push(OrderedPair {
            follower,
            leader,
            geometry,
        });
    }
}

/// Every pair whose bodies can still meet, with its order where the states fix it.
fn collect_candidates(inputs: &OrderInputs<'_>, prev: &PairOrders, out: &mut Vec<Candidate>) {
    out.clear();
    let vs = inputs.vehicles;
    for i in 0..vs.len() {
        if !inputs.valid[i] {
            continue;
        }
        for j in i + 1..vs.len() {
            if !inputs.valid[j] {
                continue;
            }
            let (a, b) = (&vs[i], &vs[j]);
            let (Some(gi), Some(gj)) = (
                pair_geometry(a.route, b.route),
                pair_geometry(b.route, a.route),
            ) else {
                continue;
            };
            // Past its stretch, a vehicle can never meet the other again.
            if a.s_m > gj.leader_hi_m || b.s_m > gi.leader_hi_m {
                continue;
            }
            let can_i = inputs.upper[i][HORIZON_STEPS] + FLOOR_SLACK_M <= gi.follower_lo_m;
            let can_j = inputs.upper[j][HORIZON_STEPS] + FLOOR_SLACK_M <= gj.follower_lo_m;
            let id = if a.key < b.key {
                (a.key, b.key)
            } else {
                (b.key, a.key)
            };
            let previous = prev.get(&id).copied().filter(|&k| k == a.key || k == b.key);
            let fixed_i_leads = match (can_i, can_j) {
                (true, false) => Some(false),
                (false, true) => Some(true),
                (false, false) => Some(match previous {
                    Some(k) => k == a.key,
                    None => deeper(a, b, gi, gj),
                }),
                (true, true) => None,
            };
            out.push(Candidate {
                i,
                j,
                gi,
                gj,
                fixed_i_leads,
            });
        }
    }
}

/// For a new pair neither of which can stop before its stretch: whether `a` is the one
/// further in (lane coordinates for lane pairs, else distance past the stretch start).
/// `ga` is the geometry with `a` following `b`, `gb` with `b` following `a`.
fn deeper(a: &SceneVehicle, b: &SceneVehicle, ga: &PairGeometry, gb: &PairGeometry) -> bool {
    match ga.lane {
        Some(lane) => a.s_m - lane.follower_offset_m > b.s_m - lane.leader_offset_m,
        None => a.s_m - ga.follower_lo_m > b.s_m - gb.follower_lo_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrival_key_is_monotone_and_zero_at_the_entry() {
        assert!(arrival_key_s(APPROACH_M, 3.0).abs() < 1e-12);
        assert!(arrival_key_s(APPROACH_M + 2.0, 3.0) < 0.0);
        let mut last = f64::INFINITY;
        for s10 in 0..440 {
            let k = arrival_key_s(f64::from(s10) / 10.0, 5.0);
            assert!(k < last);
            last = k;
        }
        // 44 m from rest: 2 s to 10 m/s (10 m), then 34 m at 10 m/s.
        assert!((arrival_key_s(0.0, 0.0) - 5.4).abs() < 1e-9);
    }
}

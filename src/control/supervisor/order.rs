//! Who yields to whom: one priority list of all vehicles, kept from cycle to cycle. In every
//! pair of vehicles whose bodies can meet, the one earlier in the list is the leader
//! (cleared into the shared stretch) and the other the follower (it must be able to stop
//! before the stretch, or a lane gap behind the leader, until the leader is past it).
//!
//! Because every pair order comes from one strict total order, the waits can never form a
//! cycle: a vehicle only ever waits for vehicles earlier in the list, and the first vehicle
//! waits for nobody. The list changes only by moves that are free (docs/supervisor.md):
//! - new vehicles join at the end, in order of arrival;
//! - a vehicle moves ahead of others only if every vehicle it passes, and that it can meet,
//!   can still keep its bound behind it by braking (so the property survives the move);
//! - such a move is made to repair a vehicle that cannot keep its bound behind its leader
//!   (a new vehicle, or noise beyond the bound), or to follow the deciding controller: a
//!   follower that would reach its stretch clearly earlier than its leader reaches its own,
//!   both holding their proposed commands, passes it.

use super::envelope::{ENVELOPE_LEN, FLOOR_SLACK_M};
use super::pairs::{geometry_table, OrderedPair, PairGeometry};
use crate::control::key_map::KeyMap;
use crate::control::SceneVehicle;
use crate::scenario::params::{ACCEL_MAX_MPS2, APPROACH_M, SPEED_MAX_MPS};

/// A follower passes its leader on the controller's intent only if it would reach its
/// stretch this much earlier under the proposed commands (s): a margin against passing
/// back and forth.
pub const PASS_MARGIN_S: f64 = 0.3;
/// Lane order: a vehicle's arrival key is at least its lane leader's plus this (s).
const LANE_KEY_STEP_S: f64 = 1e-3;
/// Moves of the list in one cycle, per vehicle, at most, for repairs and again for the
/// controller's intent (bounds the compute).
const MOVES_PER_VEHICLE: usize = 2;

/// The priority list: vehicle keys, first = highest priority.
pub type PriorityList = Vec<usize>;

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

/// Inputs of the order assignment for one scene.
pub struct OrderInputs<'a> {
    /// The vehicles.
    pub vehicles: &'a [SceneVehicle],
    /// Whether each vehicle's state is usable (finite, key not repeated).
    pub valid: &'a [bool],
    /// Upper braking envelopes, one per vehicle.
    pub upper: &'a [[f64; ENVELOPE_LEN]],
    /// Lower braking envelopes, one per vehicle.
    pub lower: &'a [[f64; ENVELOPE_LEN]],
    /// Proposed command of each vehicle (finite, within the limits), when the commands are
    /// known: the controller's intent, followed where that is free.
    pub proposed_mps2: Option<&'a [f64]>,
    /// Vehicles stalled in the box (the supervisor's box-stall rule), when the commands are
    /// known: each moves ahead in the list as far as that is free.
    pub stalled: Option<&'a [bool]>,
}

/// A pair of scene indices whose bodies can still meet.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    i: usize,
    j: usize,
    /// Geometry with `i` following `j`, and with `j` following `i`.
    gi: &'static PairGeometry,
    gj: &'static PairGeometry,
    /// The last [`keeps_by_braking`] result for this pair: (follower, result).
    keeps: Option<(usize, bool)>,
}

impl Candidate {
    /// Geometry with `f` (one of the pair) following the other.
    fn following(&self, f: usize) -> &'static PairGeometry {
        if f == self.i {
            self.gi
        } else {
            self.gj
        }
    }
}

/// Reused buffers of the order assignment (no allocation per cycle once warm).
#[derive(Debug, Clone, Default)]
pub struct OrderScratch {
    index_of_key: KeyMap<usize>,
    /// Position in the list of each scene index (`usize::MAX`: not in it).
    rank: Vec<usize>,
    /// Scene index of each list position.
    at: Vec<usize>,
    fresh: Vec<usize>,
    keys: Vec<f64>,
    candidates: Vec<Candidate>,
    /// Candidate index of each scene pair (`n * i + j`), `u32::MAX` if none.
    pair_of: Vec<u32>,
    /// The stalled vehicles of the box-stall rule, in list order.
    movers: Vec<usize>,
}

impl OrderScratch {
    /// Scene indices of the valid vehicles in priority order, as last assigned.
    pub fn in_priority_order(&self) -> &[usize] {
        &self.at
    }

    /// Marks repeated keys invalid (the later vehicle): the list needs unique keys.
    pub fn mark_repeated_keys(&mut self, vehicles: &[SceneVehicle], valid: &mut [bool]) {
        self.index_of_key.clear();
        for (i, v) in vehicles.iter().enumerate() {
            if valid[i] && self.index_of_key.insert(v.key, i).is_some() {
                valid[i] = false;
            }
        }
        // Keep the first of repeated keys in the map.
        for (i, v) in vehicles.iter().enumerate() {
            if valid[i] {
                self.index_of_key.insert(v.key, i);
            }
        }
    }
}

/// Whether follower `f` keeps its bound behind leader `l` (pair geometry `g`) by braking
/// from now, with the floor slack: the state has the property for this pair, with room for
/// the next step (Lemma 1 of docs/supervisor.md: braking's envelope is `upper[f][t + 1]`).
pub fn keeps_by_braking(
    upper_f: &[f64; ENVELOPE_LEN],
    lower_l: &[f64; ENVELOPE_LEN],
    g: &PairGeometry,
) -> bool {
    // The bound never lies before the stretch start, and the envelope never decreases.
    if upper_f[ENVELOPE_LEN - 1] + FLOOR_SLACK_M <= g.follower_lo_m {
        return true;
    }
    (1..ENVELOPE_LEN).all(|t| {
        upper_f[t] + FLOOR_SLACK_M <= super::bound::geometry_bound_m(g, lower_l[t], g.follower_lo_m)
    })
}

/// Updates `list` for the scene of `inputs` (drops vehicles gone, appends new ones in order
/// of arrival, makes the free moves of the module doc) and appends every ordered pair whose
/// bodies can still meet to `pairs` (cleared first).
pub fn assign_orders(
    inputs: &OrderInputs<'_>,
    list: &mut PriorityList,
    s: &mut OrderScratch,
    pairs: &mut Vec<OrderedPair>,
) {
    update_list(inputs, list, s);
    ordered_pairs(inputs, s, pairs);
}

/// Updates `list` as [`assign_orders`] does, without the ordered pairs (the shadow that only
/// keeps the list, [`super::Supervisor::follow`]).
pub fn update_list(inputs: &OrderInputs<'_>, list: &mut PriorityList, s: &mut OrderScratch) {
    let vs = inputs.vehicles;
    let n = vs.len();
    list.retain(|k| s.index_of_key.contains_key(k));
    s.rank.clear();
    s.rank.resize(n, usize::MAX);
    for (p, k) in list.iter().enumerate() {
        if let Some(&i) = s.index_of_key.get(k) {
            s.rank[i] = p;
        }
    }
    append_new(inputs, list, s);
    s.at.clear();
    s.at.extend(list.iter().filter_map(|k| s.index_of_key.get(k).copied()));
    for (p, &i) in s.at.iter().enumerate() {
        s.rank[i] = p;
    }
    collect_candidates(inputs, s);
    // Repairs first, then the controller's intent. A move on intent is free for every
    // vehicle it passes, so it keeps whatever the repairs reached (and the checker, which
    // has no commands, finds the same repaired order).
    for repair in [true, false] {
        if !repair && inputs.proposed_mps2.is_none() {
            break;
        }
        let mut moves_left = MOVES_PER_VEHICLE * n;
        for c in 0..s.candidates.len() {
            if moves_left == 0 {
                break;
            }
            let cand = s.candidates[c];
            let (leader, follower) = if s.rank[cand.i] < s.rank[cand.j] {
                (cand.i, cand.j)
            } else {
                (cand.j, cand.i)
            };
            let keeps = match cand.keeps {
                Some((f, k)) if f == follower => k,
                _ => keeps_by_braking(
                    &inputs.upper[follower],
                    &inputs.lower[leader],
                    cand.following(follower),
                ),
            };
            s.candidates[c].keeps = Some((follower, keeps));
            let pass = if repair {
                !keeps
            } else {
                keeps && intends_to_pass(inputs, &cand, follower, leader)
            };
            if pass && try_pass(inputs, s, list, follower, leader) {
                moves_left -= 1;
            }
        }
    }
    if let Some(stalled) = inputs.stalled {
        move_stalled_ahead(inputs, s, list, stalled);
    }
}

/// The box-stall rule's moves: each stalled vehicle, taken in list order, moves just ahead
/// of the earliest vehicle before it in the list that it can meet if that is free
/// ([`try_pass`] checks every vehicle it passes), else just ahead of the nearest such
/// vehicle if that is. At most two tries per stalled vehicle (bounds the compute).
fn move_stalled_ahead(
    inputs: &OrderInputs<'_>,
    s: &mut OrderScratch,
    list: &mut PriorityList,
    stalled: &[bool],
) {
    let n = inputs.vehicles.len();
    let mut movers = std::mem::take(&mut s.movers);
    movers.clear();
    movers.extend(
        (0..n).filter(|&i| stalled.get(i).copied().unwrap_or(false) && s.rank[i] != usize::MAX),
    );
    movers.sort_by_key(|&i| s.rank[i]);
    for &mover in &movers {
        let meets = |p: &usize| s.pair_of[n * s.at[*p] + mover] != u32::MAX;
        let earliest = (0..s.rank[mover]).find(meets);
        let nearest = (0..s.rank[mover]).rev().find(meets);
        let Some(first) = earliest else {
            continue;
        };
        let (first, last) = (s.at[first], nearest.map(|p| s.at[p]));
        if !try_pass(inputs, s, list, mover, first) {
            if let Some(last) = last.filter(|&l| l != first) {
                try_pass(inputs, s, list, mover, last);
            }
        }
    }
    s.movers = movers;
}

/// Every ordered pair of the candidates of the last [`update_list`], into `pairs` (cleared
/// first): the earlier in the list leads.
fn ordered_pairs(inputs: &OrderInputs<'_>, s: &OrderScratch, pairs: &mut Vec<OrderedPair>) {
    pairs.clear();
    for c in &s.candidates {
        let (follower, leader) = if s.rank[c.i] < s.rank[c.j] {
            (c.j, c.i)
        } else {
            (c.i, c.j)
        };
        let geometry = c.following(follower);
        let follower_keeps = match c.keeps {
            Some((f, k)) if f == follower => k,
            _ => keeps_by_braking(&inputs.upper[follower], &inputs.lower[leader], geometry),
        };
        pairs.push(OrderedPair {
            follower,
            leader,
            geometry,
            follower_keeps,
        });
    }
}

/// Appends the valid vehicles not yet in the list, in order of arrival key (raised so that
/// within one approach lane a vehicle never comes before the one ahead of it).
fn append_new(inputs: &OrderInputs<'_>, list: &mut PriorityList, s: &mut OrderScratch) {
    let vs = inputs.vehicles;
    s.fresh.clear();
    s.fresh
        .extend((0..vs.len()).filter(|&i| inputs.valid[i] && s.rank[i] == usize::MAX));
    if s.fresh.is_empty() {
        return;
    }
    s.keys.clear();
    s.keys.resize(vs.len(), 0.0);
    for &i in &s.fresh {
        s.keys[i] = arrival_key_s(vs[i].s_m, vs[i].speed_mps);
    }
    // Furthest along first, then each raised to its lane leaders' keys.
    s.fresh.sort_by(|&a, &b| vs[b].s_m.total_cmp(&vs[a].s_m));
    for m in 0..s.fresh.len() {
        let i = s.fresh[m];
        for q in 0..m {
            let j = s.fresh[q];
            if vs[j].route.entrance() == vs[i].route.entrance() {
                s.keys[i] = s.keys[i].max(s.keys[j] + LANE_KEY_STEP_S);
            }
        }
    }
    let keys = &s.keys;
    s.fresh
        .sort_by(|&a, &b| keys[a].total_cmp(&keys[b]).then(vs[a].key.cmp(&vs[b].key)));
    list.extend(s.fresh.iter().map(|&i| vs[i].key));
}

/// Every pair of valid vehicles whose bodies can still meet.
fn collect_candidates(inputs: &OrderInputs<'_>, s: &mut OrderScratch) {
    let vs = inputs.vehicles;
    let n = vs.len();
    s.candidates.clear();
    s.pair_of.clear();
    s.pair_of.resize(n * n, u32::MAX);
    let table = geometry_table();
    for i in 0..n {
        if !inputs.valid[i] {
            continue;
        }
        let ri = vs[i].route.index();
        for j in i + 1..n {
            if !inputs.valid[j] {
                continue;
            }
            let (a, b) = (&vs[i], &vs[j]);
            let rj = b.route.index();
            let (Some(gi), Some(gj)) = (table[12 * ri + rj].as_ref(), table[12 * rj + ri].as_ref())
            else {
                continue;
            };
            // Past its stretch, a vehicle can never meet the other again.
            if a.s_m > gj.leader_hi_m || b.s_m > gi.leader_hi_m {
                continue;
            }
            let id = u32::try_from(s.candidates.len()).unwrap_or(u32::MAX);
            s.pair_of[n * i + j] = id;
            s.pair_of[n * j + i] = id;
            s.candidates.push(Candidate {
                i,
                j,
                gi,
                gj,
                keeps: None,
            });
        }
    }
}

/// Whether the controller's commands ask `follower` to pass `leader` (it is behind it in
/// the list): holding them, it would reach its stretch clearly before the leader reaches
/// its own.
fn intends_to_pass(
    inputs: &OrderInputs<'_>,
    c: &Candidate,
    follower: usize,
    leader: usize,
) -> bool {
    let gf = c.following(follower);
    let Some(accel) = inputs.proposed_mps2 else {
        return false;
    };
    let gl = c.following(leader);
    if !gf.follower_lo_m.is_finite() || !gl.follower_lo_m.is_finite() {
        return false;
    }
    let (f, l) = (&inputs.vehicles[follower], &inputs.vehicles[leader]);
    let t_follower = time_to_reach_s(gf.follower_lo_m - f.s_m, f.speed_mps, accel[follower]);
    let t_leader = time_to_reach_s(gl.follower_lo_m - l.s_m, l.speed_mps, accel[leader]);
    t_follower + PASS_MARGIN_S < t_leader
}

/// Time (s) to cover `distance_m` from speed `speed_mps` holding acceleration `accel_mps2`
/// (within the limits, speed kept within [0, 10] m/s); infinite if it stops first.
pub fn time_to_reach_s(distance_m: f64, speed_mps: f64, accel_mps2: f64) -> f64 {
    if distance_m <= 0.0 {
        return 0.0;
    }
    let v = speed_mps.clamp(0.0, SPEED_MAX_MPS);
    let a = accel_mps2.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2);
    if a < 0.0 {
        let disc = v * v + 2.0 * a * distance_m;
        return if disc < 0.0 {
            f64::INFINITY
        } else {
            (v - disc.sqrt()) / -a
        };
    }
    let (t_top, d_top) = if a > 0.0 {
        let t = (SPEED_MAX_MPS - v) / a;
        (t, v * t + 0.5 * a * t * t)
    } else {
        (0.0, 0.0)
    };
    if a > 0.0 && distance_m <= d_top {
        ((v * v + 2.0 * a * distance_m).sqrt() - v) / a
    } else {
        let cruise = if a > 0.0 { SPEED_MAX_MPS } else { v };
        if cruise <= 0.0 {
            f64::INFINITY
        } else {
            t_top + (distance_m - d_top) / cruise
        }
    }
}

/// Moves `mover` just ahead of `target` in the list if every vehicle it passes and can
/// meet keeps its bound behind it by braking. Returns whether it moved.
fn try_pass(
    inputs: &OrderInputs<'_>,
    s: &mut OrderScratch,
    list: &mut PriorityList,
    mover: usize,
    target: usize,
) -> bool {
    let n = inputs.vehicles.len();
    let (from, to) = (s.rank[mover], s.rank[target]);
    if to >= from {
        return false;
    }
    for p in to..from {
        let other = s.at[p];
        let id = s.pair_of[n * other + mover];
        if id == u32::MAX {
            continue;
        }
        let g = s.candidates[id as usize].following(other);
        if !keeps_by_braking(&inputs.upper[other], &inputs.lower[mover], g) {
            return false;
        }
    }
    let key = list.remove(from);
    list.insert(to, key);
    s.at.remove(from);
    s.at.insert(to, mover);
    for p in to..=from {
        s.rank[s.at[p]] = p;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_to_reach_under_constant_acceleration() {
        assert!((time_to_reach_s(10.0, 10.0, 0.0) - 1.0).abs() < 1e-12);
        assert!((time_to_reach_s(10.0, 0.0, 5.0) - 2.0).abs() < 1e-12);
        // 10 m to top speed in 2 s, then 10 m at 10 m/s.
        assert!((time_to_reach_s(20.0, 0.0, 5.0) - 3.0).abs() < 1e-12);
        // Braking from 10 m/s stops after 10 m.
        assert!(time_to_reach_s(10.5, 10.0, -5.0).is_infinite());
        assert!((time_to_reach_s(7.5, 10.0, -5.0) - 1.0).abs() < 1e-12);
        assert!(time_to_reach_s(1.0, 0.0, 0.0).is_infinite());
        assert_eq!(time_to_reach_s(-1.0, 0.0, -5.0), 0.0);
    }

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

//! The set observation: per vehicle its own features and, for the at most
//! [`NEIGHBOURS_MAX`] other vehicles that matter most to it, relative features
//! (docs/set-policy.md has the table and the reasons).
//!
//! Own features (`OWN_DIM`): turn one-hot (left, straight, right); distance to the box
//! entry and to the box exit along the route; speed; whether it has a leader in its lane,
//! the gap it can still close to it and the leader's speed ([`LaneLeaders`]); its number of
//! neighbours over [`NEIGHBOURS_MAX`].
//!
//! Pair features (`PAIR_DIM`), for another vehicle `j` whose route conflicts with `i`'s
//! (`scenario::conflict`; same-route vehicles are only car following, carried by the leader
//! features, and so are routes of one entrance, which diverge: they share the approach lane)
//! and that neither has cleared (both still at or before the end of their
//! stretch): conflict kind one-hot; the distances of `i` and of `j` to the start and the end
//! of their stretches; both speeds; the times both need at their current speed to reach and
//! to leave their stretch (capped); the difference of their *priority times* (below); and,
//! when the observation keeps the supervisor's list ([`SetFeatures::keep_list`]), whether
//! `j` is ahead of `i` in it (+1), behind (-1) or either is not in it yet (0).
//! The `K` kept are those whose later arrival at the
//! stretch is soonest (ties by key), so the cost per vehicle is bounded.
//!
//! A vehicle's priority time is fixed when it is first seen: the time then plus the time it
//! would need alone to pass (full acceleration, [`free_flow_steps`]). It says who came first
//! (what a reservation order uses), which the present state alone does not show; it is the
//! only state the observation keeps between cycles (per key, dropped once a key is gone).
//!
//! The list is the one a supervisor behind the same controller holds after the last cycle
//! (a shadow [`Supervisor`] follows the proposed commands, [`SetFeatures::follow`]; the list
//! is assigned before any command is replaced, so it is the real supervisor's list whether
//! one is there or not). It tells the network which of two vehicles the supervisor lets
//! through first, which the state alone does not show. Without it every such entry is 0,
//! which is how files made before it (15 pair features) run: their network gets a zero
//! weight for it on load ([`LEGACY_PAIR_DIM`]).
//!
//! Everything is scaled by hand to about unit range (distances /10 m, speeds /10 m/s, times
//! /10 s), so the network needs no running normaliser. Nothing depends on the order the
//! scene lists its vehicles in; the neighbour list of each vehicle is in a canonical order.

use crate::control::key_map::KeyMap;
use crate::control::supervisor::{Supervisor, SupervisorConfig, SupervisorError};
use crate::control::SceneVehicle;
use crate::scenario::lanes::{LaneLeaders, LanePlace};
use crate::scenario::params::BOX_HALF_M;
use crate::scenario::params::DT_S;
use crate::scenario::{conflict, free_flow_steps, ConflictKind, Route};

/// Own features per vehicle.
pub const OWN_DIM: usize = 10;
/// Relative features per (vehicle, neighbour) pair.
pub const PAIR_DIM: usize = 16;
/// Pair features of files made before the list input (all but the last of [`PAIR_FEATURES`]).
pub const LEGACY_PAIR_DIM: usize = 15;
/// Most neighbours a vehicle sees (the soonest conflicts).
pub const NEIGHBOURS_MAX: usize = 8;
/// Scale of distances (m).
const DIST_SCALE_M: f32 = 10.0;
/// Scale of speeds (m/s).
const SPEED_SCALE_MPS: f32 = 10.0;
/// Cap and scale of times (s).
const TIME_CAP_S: f64 = 10.0;
/// Gap written when a vehicle has no leader (m).
const NO_LEADER_GAP_M: f32 = 50.0;
/// Speed under which time-to-conflict uses this floor (m/s).
const SPEED_FLOOR_MPS: f64 = 0.5;

/// Names of the own features, in order (recorded in the policy file).
pub const OWN_FEATURES: [&str; OWN_DIM] = [
    "turn_left",
    "turn_straight",
    "turn_right",
    "to_box_entry_10m",
    "to_box_exit_10m",
    "speed_10mps",
    "has_leader",
    "leader_gap_10m",
    "leader_speed_10mps",
    "neighbours_over_k",
];

/// Names of the pair features, in order (recorded in the policy file).
pub const PAIR_FEATURES: [&str; PAIR_DIM] = [
    "crossing",
    "merging",
    "diverging",
    "touching",
    "own_to_stretch_start_10m",
    "own_to_stretch_end_10m",
    "other_to_stretch_start_10m",
    "other_to_stretch_end_10m",
    "own_speed_10mps",
    "other_speed_10mps",
    "own_time_to_stretch_10s",
    "other_time_to_stretch_10s",
    "own_time_to_clear_10s",
    "other_time_to_clear_10s",
    "other_priority_minus_own_10s",
    "other_ahead_in_list",
];

/// The set observation of one scene (or of many, appended: see [`SetFeatures::append`]).
#[derive(Debug, Clone, Default)]
pub struct SetFeatures {
    /// Own features, row-major `vehicles x OWN_DIM`.
    pub own: Vec<f32>,
    /// Pair features, row-major `pairs x PAIR_DIM`.
    pub pairs: Vec<f32>,
    /// Row of `own` each pair belongs to.
    pub owner: Vec<u32>,
    leaders: LaneLeaders,
    places: Vec<LanePlace>,
    /// Relevant neighbours of each vehicle of the scene being appended, before the cut.
    candidates: Vec<Vec<Candidate>>,
    /// Priority time (s) and last cycle seen, per key.
    priority: KeyMap<(f64, u64)>,
    scene_priority: Vec<f64>,
    /// The shadow supervisor that keeps the list (None: the list input is 0).
    list: Option<Supervisor>,
    /// The list given for this cycle by the supervisor behind the controller
    /// ([`SetFeatures::supply_list`]), used in place of the shadow's.
    supplied: Vec<usize>,
    /// Whether a list was given for the cycle being decided.
    supplied_now: bool,
    /// Place in the list of each vehicle of the scene being appended (`usize::MAX`: not in it).
    scene_rank: Vec<usize>,
    rank_of_key: KeyMap<usize>,
}

impl SetFeatures {
    /// Vehicles described.
    pub fn vehicles(&self) -> usize {
        self.own.len() / OWN_DIM
    }

    /// Forgets the priority times and the list (a new episode or session).
    pub fn reset(&mut self) {
        self.priority.clear();
        if let Some(list) = self.list.as_mut() {
            list.reset();
        }
        self.supplied.clear();
        self.supplied_now = false;
        self.clear();
    }

    /// The list of the supervisor the controller runs behind, after the last cycle: this
    /// cycle's observation reads it, and the shadow does no work ([`SetFeatures::follow`]
    /// leaves it alone). It is the list the shadow would hold, without computing it again;
    /// a shadow skipped this way falls behind, so give it every cycle or never.
    pub fn supply_list(&mut self, keys: &[usize]) {
        if self.list.is_some() {
            self.supplied.clear();
            self.supplied.extend_from_slice(keys);
            self.supplied_now = true;
        }
    }

    /// Keeps the supervisor's priority list from now on (a shadow supervisor under
    /// `config`, the real one's settings), for the list input of a network trained with it.
    pub fn keep_list(&mut self, config: SupervisorConfig) -> Result<(), SupervisorError> {
        self.list = Some(Supervisor::new(config)?);
        Ok(())
    }

    /// Whether the list is kept.
    pub fn keeps_list(&self) -> bool {
        self.list.is_some()
    }

    /// After deciding `scene`: the list follows the proposed commands `accel_mps2` as the
    /// supervisor's would (nothing when the list is not kept).
    pub fn follow(&mut self, scene: &[SceneVehicle], accel_mps2: &[f64]) {
        if std::mem::take(&mut self.supplied_now) {
            return;
        }
        if let Some(list) = self.list.as_mut() {
            list.follow(scene, accel_mps2);
        }
    }

    /// The place in the kept list of each vehicle of `scene` (`usize::MAX` when not in it).
    fn update_ranks(&mut self, scene: &[SceneVehicle]) {
        self.scene_rank.clear();
        self.scene_rank.resize(scene.len(), usize::MAX);
        let Some(list) = self.list.as_ref() else {
            return;
        };
        let keys = if self.supplied_now {
            &self.supplied[..]
        } else {
            list.priority_keys()
        };
        self.rank_of_key.clear();
        self.rank_of_key
            .extend(keys.iter().enumerate().map(|(r, &k)| (k, r)));
        for (rank, v) in self.scene_rank.iter_mut().zip(scene) {
            if let Some(&r) = self.rank_of_key.get(&v.key) {
                *rank = r;
            }
        }
    }

    /// Forgets the rows (keeps the buffers and the priority times).
    pub fn clear(&mut self) {
        self.own.clear();
        self.pairs.clear();
        self.owner.clear();
    }

    /// The observation of `scene` at control cycle `cycle` alone (replaces the rows).
    pub fn build(&mut self, scene: &[SceneVehicle], cycle: u64) {
        self.clear();
        self.append(scene, cycle);
    }

    /// Updates the priority times for `scene` seen at `cycle` (new keys get theirs, keys no
    /// longer in the scene are dropped).
    fn update_priorities(&mut self, scene: &[SceneVehicle], cycle: u64) {
        self.scene_priority.clear();
        for v in scene {
            let entry = self.priority.entry(v.key).or_insert_with(|| {
                let alone_s = f64::from(free_flow_steps(v.route, v.s_m, v.speed_mps)) * DT_S;
                (cycle as f64 * DT_S + alone_s, cycle)
            });
            entry.1 = cycle;
            self.scene_priority.push(entry.0);
        }
        self.priority.retain(|_, (_, seen)| *seen == cycle);
    }

    /// Appends the observation of `scene`: its vehicles become the next rows, its pairs
    /// point at them. Non-finite states are the caller's to refuse.
    pub fn append(&mut self, scene: &[SceneVehicle], cycle: u64) {
        let base = self.vehicles();
        self.update_priorities(scene, cycle);
        self.places.clear();
        self.places.extend(scene.iter().map(|v| LanePlace {
            route: v.route,
            s_m: v.s_m,
        }));
        self.leaders.build(&self.places);
        self.find_candidates(scene);
        self.update_ranks(scene);
        for (i, v) in scene.iter().enumerate() {
            let candidates = &self.candidates[i];
            let leader = self.leaders.leader(i).map(|l| (l.gap_m, scene[l.index]));
            push_own(&mut self.own, v, leader, candidates.len());
            for &(_, _, j) in candidates {
                let gap_s = self.scene_priority[j] - self.scene_priority[i];
                let (ri, rj) = (self.scene_rank[i], self.scene_rank[j]);
                let ahead = if ri == usize::MAX || rj == usize::MAX {
                    0.0
                } else if rj < ri {
                    1.0
                } else {
                    -1.0
                };
                push_pair(&mut self.pairs, v, &scene[j], gap_s, ahead);
                self.owner.push((base + i) as u32);
            }
        }
    }

    /// The kept neighbours of every vehicle of `scene`, in neighbour order, into
    /// `self.candidates[i]`. Relevance is symmetric (the later of the two arrival times,
    /// the same conflict seen from either side), so each pair is looked at once; only the
    /// [`NEIGHBOURS_MAX`] soonest are sorted.
    fn find_candidates(&mut self, scene: &[SceneVehicle]) {
        let n = scene.len();
        if self.candidates.len() < n {
            self.candidates.resize_with(n, Vec::new);
        }
        for list in &mut self.candidates[..n] {
            list.clear();
        }
        for (i, v) in scene.iter().enumerate() {
            for (j, w) in scene.iter().enumerate().skip(i + 1) {
                if let Some(urgency) = relevance(v, w) {
                    self.candidates[i].push((urgency, w.key, j));
                    self.candidates[j].push((urgency, v.key, i));
                }
            }
        }
        for list in &mut self.candidates[..n] {
            if list.len() > NEIGHBOURS_MAX {
                list.select_nth_unstable_by(NEIGHBOURS_MAX - 1, by_urgency);
                list.truncate(NEIGHBOURS_MAX);
            }
            list.sort_unstable_by(by_urgency);
        }
    }
}

/// A possible neighbour: (urgency s, its key, its index in the scene).
type Candidate = (f64, usize, usize);

/// The neighbour order: soonest first, ties by key, then by place in the scene (which only
/// repeated keys reach; it is the order a stable sort by urgency and key leaves).
fn by_urgency(a: &Candidate, b: &Candidate) -> std::cmp::Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2))
}

/// Whether `j` matters to `i` and how soon: the later of the two arrival times at their
/// conflict stretches (s), `None` when the routes do not conflict or either has cleared.
fn relevance(i: &SceneVehicle, j: &SceneVehicle) -> Option<f64> {
    // Diverging pairs share the approach lane: only car following, carried by the leader
    // features (kept as neighbours they would crowd out the crossing traffic).
    let c = conflict(i.route, j.route).filter(|c| c.kind != ConflictKind::Diverging)?;
    let (lo_i, hi_i) = c.stretch_m[0];
    let (lo_j, hi_j) = c.stretch_m[1];
    if i.s_m > hi_i || j.s_m > hi_j {
        return None;
    }
    Some(time_to(lo_i - i.s_m, i.speed_mps).max(time_to(lo_j - j.s_m, j.speed_mps)))
}

/// Time (s, capped) to cover `dist_m` at `speed_mps` (0 once there).
fn time_to(dist_m: f64, speed_mps: f64) -> f64 {
    if dist_m <= 0.0 {
        0.0
    } else {
        (dist_m / speed_mps.max(SPEED_FLOOR_MPS)).min(TIME_CAP_S)
    }
}

/// Turn one-hot of a route: right turns are shorter in the box than the straight, left longer.
fn turn_one_hot(route: Route) -> [f32; 3] {
    let straight_m = 2.0 * BOX_HALF_M;
    let len = route.in_box_length_m();
    if (len - straight_m).abs() < 1e-6 {
        [0.0, 1.0, 0.0]
    } else if len < straight_m {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    }
}

fn push_own(
    out: &mut Vec<f32>,
    v: &SceneVehicle,
    leader: Option<(f64, SceneVehicle)>,
    neighbours: usize,
) {
    let (has, gap, lead_speed) = match leader {
        Some((gap_m, l)) => (1.0, gap_m as f32, l.speed_mps as f32),
        None => (0.0, NO_LEADER_GAP_M, v.speed_mps as f32),
    };
    out.extend_from_slice(&turn_one_hot(v.route));
    out.extend_from_slice(&[
        (v.route.box_entry_s_m() - v.s_m) as f32 / DIST_SCALE_M,
        (v.route.box_exit_s_m() - v.s_m) as f32 / DIST_SCALE_M,
        v.speed_mps as f32 / SPEED_SCALE_MPS,
        has,
        gap.min(NO_LEADER_GAP_M) / DIST_SCALE_M,
        lead_speed / SPEED_SCALE_MPS,
        neighbours as f32 / NEIGHBOURS_MAX as f32,
    ]);
}

fn push_pair(
    out: &mut Vec<f32>,
    i: &SceneVehicle,
    j: &SceneVehicle,
    priority_gap_s: f64,
    ahead_in_list: f32,
) {
    let Some(c) = conflict(i.route, j.route) else {
        return;
    };
    let kind = match c.kind {
        ConflictKind::Crossing => [1.0, 0.0, 0.0, 0.0],
        ConflictKind::Merging => [0.0, 1.0, 0.0, 0.0],
        ConflictKind::Diverging => [0.0, 0.0, 1.0, 0.0],
        ConflictKind::Touching => [0.0, 0.0, 0.0, 1.0],
    };
    let (lo_i, hi_i) = c.stretch_m[0];
    let (lo_j, hi_j) = c.stretch_m[1];
    let d = |x: f64| x as f32 / DIST_SCALE_M;
    let t = |dist: f64, v: f64| (time_to(dist, v) / TIME_CAP_S) as f32;
    out.extend_from_slice(&kind);
    out.extend_from_slice(&[
        d(lo_i - i.s_m),
        d(hi_i - i.s_m),
        d(lo_j - j.s_m),
        d(hi_j - j.s_m),
        i.speed_mps as f32 / SPEED_SCALE_MPS,
        j.speed_mps as f32 / SPEED_SCALE_MPS,
        t(lo_i - i.s_m, i.speed_mps),
        t(lo_j - j.s_m, j.speed_mps),
        t(hi_i - i.s_m, i.speed_mps),
        t(hi_j - j.s_m, j.speed_mps),
        (priority_gap_s.clamp(-TIME_CAP_S, TIME_CAP_S) / TIME_CAP_S) as f32,
        ahead_in_list,
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn veh(key: usize, route: Route, s_m: f64, speed_mps: f64) -> SceneVehicle {
        SceneVehicle {
            key,
            route,
            s_m,
            speed_mps,
        }
    }

    #[test]
    fn features_have_their_widths_and_neighbours_are_conflicting_uncleared_vehicles() {
        let scene = [
            veh(0, Route::DU, 30.0, 8.0),
            veh(1, Route::LR, 35.0, 6.0),
            veh(2, Route::DU, 20.0, 8.0),
            // Far past its stretch: matters to no one.
            veh(3, Route::RL, 70.0, 9.0),
        ];
        let mut f = SetFeatures::default();
        f.build(&scene, 0);
        assert_eq!(f.vehicles(), 4);
        assert_eq!(f.pairs.len(), f.owner.len() * PAIR_DIM);
        assert_eq!(OWN_FEATURES.len(), OWN_DIM);
        // DU crosses LR: vehicles 0 and 2 see 1, and 1 sees both; 3 sees nobody, nobody sees 3.
        let seen_by = |i: u32| f.owner.iter().filter(|&&o| o == i).count();
        assert_eq!(
            (seen_by(0), seen_by(1), seen_by(2), seen_by(3)),
            (1, 2, 1, 0)
        );
        // Vehicle 2 follows vehicle 0 in its lane.
        let own2 = &f.own[2 * OWN_DIM..3 * OWN_DIM];
        assert_eq!(own2[6], 1.0);
        assert!(own2[7] < 1.0 && own2[7] > 0.0);
        assert_eq!(&own2[0..3], &[0.0, 1.0, 0.0]);
        assert!(f.pairs.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn priority_times_say_who_was_seen_first_and_are_kept_per_key() {
        let early = veh(5, Route::DU, 20.0, 8.0);
        let late = veh(9, Route::LR, 20.0, 8.0);
        let mut f = SetFeatures::default();
        f.build(&[early], 0);
        // Seen 3 s later in the same place: its priority time is 3 s later.
        f.build(&[early, late], 30);
        let gap_of = |f: &SetFeatures, owner: u32| {
            let p = f.owner.iter().position(|&o| o == owner).expect("a pair");
            f.pairs[p * PAIR_DIM + PAIR_DIM - 2]
        };
        assert!((gap_of(&f, 0) - 0.3).abs() < 1e-6, "{}", gap_of(&f, 0));
        assert!((gap_of(&f, 1) + 0.3).abs() < 1e-6);
        // Listed in the other order, the same numbers.
        f.build(&[late, early], 31);
        assert!((gap_of(&f, 1) - 0.3).abs() < 1e-6);
        // A key that left is forgotten; after a reset everyone is new.
        f.build(&[late], 32);
        f.build(&[late, early], 33);
        assert!(gap_of(&f, 0) > 0.0, "key 5 came back later than key 9");
        f.reset();
        f.build(&[early, late], 40);
        assert!((gap_of(&f, 0)).abs() < 1e-6);
    }

    #[test]
    fn each_pair_once_gives_the_neighbours_of_a_sort_per_vehicle() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut f = SetFeatures::default();
        for round in 0..300 {
            let n = rng.random_range(0..40);
            let scene: Vec<SceneVehicle> = (0..n)
                .map(|k| {
                    // Every tenth round repeats keys: ties then go by place in the scene.
                    let key = if round % 10 == 0 { k / 2 } else { 1000 - k };
                    let route = Route::ALL[rng.random_range(0..12)];
                    // Whole metres and a few speeds make equal urgencies common.
                    let s_m = f64::from(rng.random_range(0..60u32));
                    let speed_mps = [0.0, 2.0, 5.0, 10.0][rng.random_range(0..4)];
                    veh(key, route, s_m, speed_mps)
                })
                .collect();
            f.find_candidates(&scene);
            for (i, v) in scene.iter().enumerate() {
                // The definition: every other relevant vehicle, stably sorted by urgency
                // then key, the first K.
                let mut want: Vec<Candidate> = scene
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .filter_map(|(j, w)| relevance(v, w).map(|u| (u, w.key, j)))
                    .collect();
                want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                want.truncate(NEIGHBOURS_MAX);
                assert_eq!(f.candidates[i], want, "round {round}, vehicle {i}");
            }
        }
    }

    #[test]
    fn the_list_input_says_who_the_supervisor_lets_through_first() {
        // Two crossing vehicles and one that arrives later.
        let a = veh(3, Route::DU, 30.0, 8.0);
        let b = veh(8, Route::LR, 20.0, 8.0);
        let late = veh(1, Route::RL, 5.0, 8.0);
        let list_entry = |f: &SetFeatures, owner: u32| -> Vec<f32> {
            (0..f.owner.len())
                .filter(|&p| f.owner[p] == owner)
                .map(|p| f.pairs[p * PAIR_DIM + PAIR_DIM - 1])
                .collect()
        };
        // Without the list every entry is 0.
        let mut plain = SetFeatures::default();
        plain.build(&[a, b], 0);
        assert!(list_entry(&plain, 0).iter().all(|&x| x == 0.0));
        let mut f = SetFeatures::default();
        f.keep_list(SupervisorConfig::default()).expect("sound");
        // Not in the list before the first cycle is followed.
        f.build(&[a, b], 0);
        assert_eq!(
            (list_entry(&f, 0), list_entry(&f, 1)),
            (vec![0.0], vec![0.0])
        );
        f.follow(&[a, b], &[0.0, 0.0]);
        let mut shadow = Supervisor::new(SupervisorConfig::default()).expect("sound");
        shadow.follow(&[a, b], &[0.0, 0.0]);
        let keys = shadow.priority_keys().to_vec();
        assert_eq!(keys.len(), 2);
        let first_is_a = keys[0] == a.key;
        // Next cycle: a newcomer is unknown, the two listed see each other on either side.
        for scene in [[a, b, late], [late, b, a]] {
            f.build(&scene, 1);
            let ia = scene.iter().position(|v| v.key == a.key).expect("a") as u32;
            let ib = scene.iter().position(|v| v.key == b.key).expect("b") as u32;
            let il = scene.iter().position(|v| v.key == late.key).expect("late") as u32;
            let (ea, eb) = (list_entry(&f, ia), list_entry(&f, ib));
            let sign = if first_is_a { -1.0 } else { 1.0 };
            assert!(ea.contains(&sign) && eb.contains(&-sign), "{ea:?} {eb:?}");
            assert!(list_entry(&f, il).iter().all(|&x| x == 0.0));
        }
        // A reset forgets the list.
        f.reset();
        f.build(&[a, b], 0);
        assert!(list_entry(&f, 0).iter().all(|&x| x == 0.0));
    }

    #[test]
    fn at_most_k_neighbours_soonest_first() {
        let mut scene = vec![veh(0, Route::DU, 35.0, 5.0)];
        for k in 0..12 {
            scene.push(veh(1 + k, Route::LR, 30.0 - 2.0 * k as f64, 5.0));
        }
        let mut f = SetFeatures::default();
        f.build(&scene, 0);
        let mine: Vec<usize> = (0..f.owner.len()).filter(|&p| f.owner[p] == 0).collect();
        assert_eq!(mine.len(), NEIGHBOURS_MAX);
        // Kept in order of the other's time to its stretch (feature 11), soonest first.
        let times: Vec<f32> = mine.iter().map(|&p| f.pairs[p * PAIR_DIM + 11]).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
        assert_eq!(f.own[9], 1.0);
    }
}

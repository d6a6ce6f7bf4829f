//! The coordinator's registry of vehicles: what it knows of each vehicle topic, which
//! vehicles are in the scene at a decision, and where each one is estimated to be.
//!
//! Decisions run on the clock (the 10 Hz grid of [`crate::control::link::grid`]), never on
//! arrivals. A state taken in ([`Registry::accept`]) waits in its track's inbox with its
//! arrival instant; the decision of cycle `k` ([`Registry::take_scene`]) first delivers every
//! state that arrived by its decision instant (so a replay on the recorded clock sees exactly
//! what the live decision saw), then carries each vehicle's newest state forward to cycle `k`
//! with the commands it was given ([`VehicleTrack`]) and applies the [`AgeRule`]: served,
//! braked or gone. Commands sent are recorded back with [`Registry::commanded`].
//!
//! A vehicle enters the scene with its first valid state of a cycle not after the decision's
//! (a state stamped for a later cycle, such as the announcement of an episode's initial
//! states, waits for its cycle) and leaves it when it has passed (a received state past the
//! box exit; or, once its newest state is two cycles old or more, its carried-forward
//! estimate past the exit), when the rule counts it gone, or when an episode event ends its
//! episode. A vehicle that never sent a valid state is never in the scene, so it is never
//! commanded. Keys (the controllers' per-vehicle identity) are handed out in id order to the
//! vehicles that enter in the same cycle, and start again from 0 when the scene has emptied
//! (a new episode), so that the same vehicles in the same order get the same keys as offline.

use std::collections::BTreeMap;
use std::time::Instant;

use super::validate::{Previous, ValidState};
use crate::control::link::{cycle_of_ns, AgeRule, ReceivedState, Treatment, VehicleTrack};
use crate::control::SceneVehicle;
use crate::ros::msgs::{AccelerationCommand, Time};
use crate::scenario::Route;

/// Age (cycles) from which a vehicle whose carried-forward estimate is past the box exit
/// (by [`PASSED_BY_ESTIMATE_MARGIN_M`]) counts as passed without a state saying so (its own
/// announcements were lost). Younger states are left to the vehicle's announcement, as
/// offline the simulator's truth decides.
pub const PASSED_BY_ESTIMATE_AGE_CYCLES: u32 = 2;

/// How far past the box exit an estimate must be to count its vehicle passed (m): well
/// beyond the carried-forward error (centimetres), so a vehicle still short of the exit is
/// never dropped; about a cycle's travel at full speed.
pub const PASSED_BY_ESTIMATE_MARGIN_M: f64 = 1.0;

/// The last accepted state of a vehicle (what validation compares the next one with).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedState {
    /// Route.
    pub route: Route,
    /// Map-matched arc length (m).
    pub s_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// Measurement stamp.
    pub stamp: Time,
    /// When it was received (wall clock).
    pub received: Time,
}

/// An accepted state not yet delivered to a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Inbox {
    received_ns: i64,
    state: ReceivedState,
    stamp: Time,
}

/// What the coordinator knows about one vehicle topic.
#[derive(Debug, Clone)]
pub struct Track {
    /// Vehicle id (from the topic name).
    pub id: String,
    /// When the topic was discovered.
    pub discovered: Instant,
    /// Last accepted state.
    pub state: Option<TrackedState>,
    /// Key in the current episode, once it entered the scene.
    pub key: Option<usize>,
    /// It has passed the box (by a delivered state, its estimate, or the end of its
    /// episode); its states are ignored from then on.
    pub passed: bool,
    /// Whether it was in the scene at the last decision (for join/leave logs).
    was_active: bool,
    /// States accepted and not yet delivered, in arrival order.
    inbox: Vec<Inbox>,
    /// The newest delivered state and the commands since (state age compensation).
    link: VehicleTrack,
    /// Stamp of the newest delivered state.
    newest_stamp: Time,
    /// A state past the box exit was accepted (it leaves once that state is delivered).
    passing: bool,
}

impl Track {
    /// The newest state delivered to a decision (cycle, arc length, speed).
    pub fn newest(&self) -> Option<&ReceivedState> {
        self.link.newest()
    }
}

/// Result of accepting a valid state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// The state updates the vehicle.
    Updated,
    /// The state shows the vehicle has passed: it leaves the scene for good.
    Passed,
    /// The vehicle had already passed; the state is ignored.
    AlreadyPassed,
}

/// When decisions run: the decision of cycle `k` happens `lead` before cycle `k` starts on
/// the grid, so that its commands reach the vehicles before any of them ticks in cycle `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerConfig {
    /// How long before its cycle's start a decision runs.
    pub lead: std::time::Duration,
}

impl Default for TriggerConfig {
    fn default() -> Self {
        Self {
            lead: std::time::Duration::from_millis(DEFAULT_LEAD_MS),
        }
    }
}

/// Default decision lead (ms): ample for the decision and the commands' way to the vehicles
/// (a few ms here; up to some 50 ms of scheduling delay on a loaded host), so that even a
/// vehicle ticking at the very start of a cycle has its command. A state measured in the
/// first half of a cycle (phase plus delay under 50 ms) is used by the next decision, one
/// cycle old; a later one two cycles old: accuracy only, the carry-forward covers it.
pub const DEFAULT_LEAD_MS: u64 = 50;

impl TriggerConfig {
    /// The lead in ns.
    pub fn lead_ns(&self) -> i64 {
        i64::try_from(self.lead.as_nanos()).unwrap_or(i64::MAX / 4)
    }

    /// Wall instant (ns since the epoch) of the decision of `cycle`.
    pub fn decision_ns(&self, cycle: u64) -> i64 {
        crate::control::link::cycle_start_ns(cycle).saturating_sub(self.lead_ns())
    }

    /// The latest cycle whose decision instant is at or before `wall_ns` (`None` before the
    /// epoch).
    pub fn latest_decided_by(&self, wall_ns: i64) -> Option<u64> {
        let cycle = cycle_of_ns(wall_ns.checked_add(self.lead_ns())?)?;
        // cycle_of_ns tolerates 1 µs; a decision is never taken before its instant.
        if self.decision_ns(cycle) > wall_ns {
            cycle.checked_sub(1)
        } else {
            Some(cycle)
        }
    }
}

/// One scene vehicle with what the commands need.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneEntry {
    /// Vehicle id.
    pub id: String,
    /// The controller's view (the carried-forward estimate).
    pub vehicle: SceneVehicle,
    /// Stamp of the newest state the estimate is carried from.
    pub stamp: Time,
    /// The decision instant (monotonic): where the cycle latency starts.
    pub received: Instant,
    /// Cycles the state is older than the decision.
    pub age_cycles: u32,
    /// The age rule brakes it whatever the controller says.
    pub braked: bool,
}

/// Who joined and left the scene at a decision.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SceneChanges {
    /// Ids that entered.
    pub joined: Vec<String>,
    /// Ids that left (passed, gone or ended).
    pub left: Vec<String>,
}

/// All vehicle topics the coordinator follows.
#[derive(Debug)]
pub struct Registry {
    tracks: BTreeMap<String, Track>,
    next_key: usize,
    rule: AgeRule,
    /// Arrival (wall ns) of an episode event not yet applied to a decision.
    episode_ended_ns: Option<i64>,
}

impl Registry {
    /// An empty registry applying `rule` to old states.
    pub fn new(rule: AgeRule) -> Self {
        Self {
            tracks: BTreeMap::new(),
            next_key: 0,
            rule,
            episode_ended_ns: None,
        }
    }

    /// The age rule.
    pub fn rule(&self) -> &AgeRule {
        &self.rule
    }

    /// Starts following a newly discovered vehicle topic.
    pub fn add(&mut self, id: &str, now: Instant) {
        self.tracks.entry(id.to_string()).or_insert_with(|| Track {
            id: id.to_string(),
            discovered: now,
            state: None,
            key: None,
            passed: false,
            was_active: false,
            inbox: Vec::new(),
            link: VehicleTrack::new(),
            newest_stamp: Time::default(),
            passing: false,
        });
    }

    /// Forgets a vehicle whose topic has no writer any more.
    pub fn remove(&mut self, id: &str) {
        self.tracks.remove(id);
    }

    /// Ids followed now.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.tracks.keys().map(String::as_str)
    }

    /// The track of `id`.
    pub fn get(&self, id: &str) -> Option<&Track> {
        self.tracks.get(id)
    }

    /// What validation needs to know about `id` (last stamp and route).
    pub fn previous(&self, id: &str) -> Previous {
        match self.tracks.get(id).and_then(|t| t.state) {
            Some(s) => Previous {
                stamp: Some(s.stamp),
                route: Some(s.route),
            },
            None => Previous::default(),
        }
    }

    /// Takes a valid state of `id` received at `received` (wall clock): it waits in the
    /// inbox for the first decision at or after its arrival.
    pub fn accept(&mut self, id: &str, valid: &ValidState, received: Time) -> Accepted {
        let Some(track) = self.tracks.get_mut(id) else {
            return Accepted::AlreadyPassed;
        };
        if track.passed || track.passing {
            return Accepted::AlreadyPassed;
        }
        track.state = Some(TrackedState {
            route: valid.route,
            s_m: valid.s_m,
            speed_mps: valid.speed_mps,
            stamp: valid.stamp,
            received,
        });
        if let Some(cycle) = cycle_of_ns(valid.stamp.as_nanos()) {
            track.inbox.push(Inbox {
                received_ns: received.as_nanos(),
                state: ReceivedState {
                    cycle,
                    s_m: valid.s_m,
                    speed_mps: valid.speed_mps,
                },
                stamp: valid.stamp,
            });
        }
        if valid.s_m >= valid.route.passed_s_m() {
            track.passing = true;
            return Accepted::Passed;
        }
        Accepted::Updated
    }

    /// An episode event arrived at `received` (wall clock): every vehicle heard of by then
    /// leaves the scene at the first decision after it (the episode's vehicles are done).
    pub fn end_episode_at(&mut self, received: Time) {
        self.episode_ended_ns = Some(received.as_nanos());
    }

    /// Number of vehicles in the scene at the last decision.
    pub fn active_count(&self) -> usize {
        self.tracks.values().filter(|t| t.was_active).count()
    }

    /// Fills `out` with the scene of the decision of `cycle`, taken at the wall instant
    /// `decided_ns` (states that arrived later wait for the next decision) and the
    /// monotonic instant `decided_at`, in key order; gives keys (in id order) to vehicles
    /// that just entered. Returns who joined and left since the last decision.
    pub fn take_scene(
        &mut self,
        cycle: u64,
        decided_ns: i64,
        decided_at: Instant,
        out: &mut Vec<SceneEntry>,
    ) -> SceneChanges {
        out.clear();
        let mut changes = SceneChanges::default();
        let ended = self.episode_ended_ns.filter(|&at| at <= decided_ns);
        if ended.is_some() {
            self.episode_ended_ns = None;
        }
        let rule = self.rule;
        for t in self.tracks.values_mut() {
            let heard_by_end =
                ended.is_some_and(|at| t.state.is_some_and(|s| s.received.as_nanos() <= at));
            deliver(t, decided_ns);
            if heard_by_end {
                t.passed = true;
            }
            let entry = scene_entry(t, cycle, &rule, decided_at);
            let active = entry.is_some();
            if active && t.key.is_none() {
                t.key = Some(self.next_key);
                self.next_key += 1;
            }
            if active != t.was_active {
                if active {
                    changes.joined.push(t.id.clone());
                } else {
                    changes.left.push(t.id.clone());
                }
                t.was_active = active;
            }
            if let (Some(mut e), Some(key)) = (entry, t.key) {
                e.vehicle.key = key;
                out.push(e);
            }
        }
        out.sort_by_key(|e| e.vehicle.key);
        changes
    }

    /// Records the commands sent for `cycle` (for carrying each vehicle's state forward).
    pub fn commanded(&mut self, cycle: u64, commands: &[AccelerationCommand]) {
        for c in commands {
            if let Some(t) = self.tracks.get_mut(&c.vehicle_id) {
                t.link.commanded(cycle, c.acceleration);
            }
        }
    }

    /// Starts a new episode: keys restart from 0 (call when the scene is empty).
    pub fn new_episode(&mut self) {
        self.next_key = 0;
        for t in self.tracks.values_mut() {
            t.key = None;
        }
    }
}

/// Delivers to `t`'s state estimate every inbox state that arrived by `decided_ns`.
fn deliver(t: &mut Track, decided_ns: i64) {
    let mut kept = Vec::new();
    for m in t.inbox.drain(..) {
        if m.received_ns > decided_ns {
            kept.push(m);
            continue;
        }
        if t.link.receive(m.state) {
            t.newest_stamp = m.stamp;
        }
        if let Some(s) = t.state {
            if m.state.s_m >= s.route.passed_s_m() {
                t.passed = true;
            }
        }
    }
    t.inbox = kept;
}

/// `t`'s place in the scene of `cycle`, if it is in it (key not yet set).
fn scene_entry(
    t: &mut Track,
    cycle: u64,
    rule: &AgeRule,
    decided_at: Instant,
) -> Option<SceneEntry> {
    if t.passed {
        return None;
    }
    let route = t.state?.route;
    if t.link.newest()?.cycle > cycle {
        return None;
    }
    let e = t.link.estimate(cycle, rule)?;
    if e.treatment == Treatment::Gone {
        return None;
    }
    let past_exit = e.s_m >= route.passed_s_m() + PASSED_BY_ESTIMATE_MARGIN_M;
    if e.age_cycles >= PASSED_BY_ESTIMATE_AGE_CYCLES && past_exit {
        t.passed = true;
        return None;
    }
    Some(SceneEntry {
        id: t.id.clone(),
        vehicle: SceneVehicle {
            key: 0,
            route,
            s_m: e.s_m,
            speed_mps: e.speed_mps,
        },
        stamp: t.newest_stamp,
        received: decided_at,
        age_cycles: e.age_cycles,
        braked: e.treatment == Treatment::Braked,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::link::{carry_forward, cycle_start_ns, BRAKE_MPS2};
    use crate::ros::msgs::Header;

    const C0: u64 = 17_000_000_000;

    fn valid(route: Route, s_m: f64, stamp_ns: i64) -> ValidState {
        ValidState {
            route,
            s_m,
            lateral_m: 0.0,
            speed_mps: 5.0,
            stamp: Time::from_nanos(stamp_ns),
        }
    }

    fn command(id: &str, accel: f64) -> AccelerationCommand {
        AccelerationCommand {
            header: Header::intersection(Time::default()),
            vehicle_id: id.to_string(),
            acceleration: accel,
            state_stamp: Time::default(),
            cycle: 0,
            source: "fcfs".into(),
        }
    }

    /// Takes the scene of `cycle` decided at its default decision instant.
    fn scene_of(r: &mut Registry, cycle: u64) -> (Vec<SceneEntry>, SceneChanges) {
        let mut out = Vec::new();
        let at = TriggerConfig::default().decision_ns(cycle);
        let changes = r.take_scene(cycle, at, Instant::now(), &mut out);
        (out, changes)
    }

    #[test]
    fn decisions_run_lead_before_their_cycle_and_never_early() {
        let t = TriggerConfig::default();
        let d = t.decision_ns(C0);
        assert_eq!(d, cycle_start_ns(C0) - 50_000_000);
        assert_eq!(t.latest_decided_by(d), Some(C0));
        assert_eq!(t.latest_decided_by(d - 1), Some(C0 - 1));
        assert_eq!(t.latest_decided_by(d + 99_999_999), Some(C0));
        assert_eq!(t.latest_decided_by(-1_000_000_000), None);
    }

    #[test]
    fn a_decision_sees_the_states_arrived_by_its_instant_carried_forward() {
        let mut r = Registry::new(AgeRule::default());
        let t0 = Instant::now();
        r.add("b", t0);
        r.add("a", t0);
        // Announced initial states, stamped for cycle C0: wait for C0's decision.
        let start = cycle_start_ns(C0);
        let announce = Time::from_nanos(start - 60_000_000);
        assert_eq!(
            r.accept("b", &valid(Route::DL, 10.0, start), announce),
            Accepted::Updated
        );
        r.accept("a", &valid(Route::UD, 12.0, start), announce);
        let (scene, _) = scene_of(&mut r, C0 - 1);
        assert!(scene.is_empty());
        let (scene, changes) = scene_of(&mut r, C0);
        assert_eq!(changes.joined, vec!["a".to_string(), "b".to_string()]);
        let got: Vec<(&str, usize, f64, u32)> = scene
            .iter()
            .map(|e| (e.id.as_str(), e.vehicle.key, e.vehicle.s_m, e.age_cycles))
            .collect();
        assert_eq!(got, vec![("a", 0, 12.0, 0), ("b", 1, 10.0, 0)]);
        r.commanded(C0, &[command("a", 2.0), command("b", -1.0)]);
        // Cycle C0 + 1: a's state of C0 + 1 arrives 1 ms after the decision instant: not
        // used; the state of C0 is carried forward with its command.
        let d1 = TriggerConfig::default().decision_ns(C0 + 1);
        r.accept(
            "a",
            &valid(Route::UD, 12.5, cycle_start_ns(C0 + 1)),
            Time::from_nanos(d1 + 1_000_000),
        );
        let (scene, changes) = scene_of(&mut r, C0 + 1);
        assert!(changes.joined.is_empty() && changes.left.is_empty());
        assert_eq!(
            (scene[0].vehicle.s_m, scene[0].vehicle.speed_mps),
            carry_forward(12.0, 5.0, [2.0])
        );
        assert_eq!(scene[0].age_cycles, 1);
        r.commanded(C0 + 1, &[command("a", 1.0), command("b", -1.0)]);
        // The next decision has it: carried one cycle with C0 + 1's command.
        let (scene, _) = scene_of(&mut r, C0 + 2);
        assert_eq!(
            (scene[0].vehicle.s_m, scene[0].vehicle.speed_mps),
            carry_forward(12.5, 5.0, [1.0])
        );
        assert_eq!(scene[0].stamp, Time::from_nanos(cycle_start_ns(C0 + 1)));
        assert_eq!(
            scene[1].vehicle.s_m,
            carry_forward(10.0, 5.0, [-1.0, -1.0]).0
        );
    }

    #[test]
    fn vehicles_leave_when_passed_gone_or_their_episode_ended() {
        let mut r = Registry::new(AgeRule::default());
        let t0 = Instant::now();
        for id in ["a", "b", "c"] {
            r.add(id, t0);
        }
        let start = cycle_start_ns(C0);
        let at = Time::from_nanos(start - 50_000_000);
        r.accept("a", &valid(Route::DL, 10.0, start), at);
        r.accept("b", &valid(Route::UD, 10.0, start), at);
        let exit = Route::RL.passed_s_m();
        r.accept("c", &valid(Route::RL, exit - 0.3, start), at);
        assert_eq!(scene_of(&mut r, C0).0.len(), 3);
        // a announces it passed; b goes silent; c's estimate runs past the exit.
        let s1 = cycle_start_ns(C0 + 1);
        assert_eq!(
            r.accept("a", &valid(Route::DL, 200.0, s1), Time::from_nanos(s1)),
            Accepted::Passed
        );
        assert_eq!(
            r.accept("a", &valid(Route::DL, 201.0, s1 + 1), Time::from_nanos(s1)),
            Accepted::AlreadyPassed
        );
        // a is still in the scene until its state is delivered.
        let (scene, _) = scene_of(&mut r, C0 + 1);
        assert_eq!(scene.len(), 3);
        let mut left = Vec::new();
        for k in 2..=25 {
            r.commanded(C0 + k - 1, &[command("b", 0.0), command("c", 5.0)]);
            let (_, changes) = scene_of(&mut r, C0 + k);
            left.extend(changes.left.into_iter().map(|id| (id, k)));
        }
        // a at the next decision; c once its state is two cycles old or more and its
        // estimate 1 m past the exit (0.7 m at two cycles, 1.3 m at three); b after 2 s.
        assert_eq!(
            left,
            vec![
                ("a".to_string(), 2),
                ("c".to_string(), 3),
                ("b".to_string(), 21)
            ]
        );
        // Heard again, b is back with its key; an episode event ends it.
        let s = cycle_start_ns(C0 + 26);
        r.accept("b", &valid(Route::UD, 40.0, s), Time::from_nanos(s));
        let (scene, changes) = scene_of(&mut r, C0 + 27);
        assert_eq!((scene[0].vehicle.key, changes.joined.len()), (1, 1));
        r.end_episode_at(Time::from_nanos(s + 1));
        let (scene, changes) = scene_of(&mut r, C0 + 28);
        assert!(scene.is_empty());
        assert_eq!(changes.left, vec!["b".to_string()]);
        r.new_episode();
        r.add("d", t0);
        let s = cycle_start_ns(C0 + 29);
        r.accept("d", &valid(Route::RL, 5.0, s), Time::from_nanos(s));
        assert_eq!(scene_of(&mut r, C0 + 30).0[0].vehicle.key, 0);
    }

    #[test]
    fn a_rule_with_a_braked_tier_marks_old_states_braked() {
        let rule = AgeRule {
            serve_max_age_cycles: 1,
            gone_after_cycles: 3,
        };
        let mut r = Registry::new(rule);
        r.add("a", Instant::now());
        let s = cycle_start_ns(C0);
        r.accept(
            "a",
            &valid(Route::DL, 10.0, s),
            Time::from_nanos(s - 50_000_000),
        );
        let mut braked = Vec::new();
        for k in 0..5 {
            let (scene, _) = scene_of(&mut r, C0 + k);
            braked.push(scene.first().map(|e| e.braked));
            r.commanded(C0 + k, &[command("a", BRAKE_MPS2)]);
        }
        assert_eq!(
            braked,
            vec![Some(false), Some(false), Some(true), Some(true), None]
        );
    }
}

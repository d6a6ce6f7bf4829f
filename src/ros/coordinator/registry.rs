//! The coordinator's registry of vehicles: what it knows of each vehicle topic, which
//! vehicles are in the scene, and when a cycle is due.
//!
//! A vehicle enters the scene with its first valid state and leaves it when it has passed
//! (rear bumper past the box exit) or sent no valid state for `stale_after` (0.3 s). A
//! vehicle that never sent a valid state is never in the scene, so it is never commanded.
//! Keys (the controllers' per-vehicle identity) are handed out in id order to the vehicles
//! that enter in the same cycle, and start again from 0 when the scene has emptied (a new
//! episode), so that the same vehicles in the same order get the same keys as offline.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::validate::{Previous, ValidState};
use crate::control::SceneVehicle;
use crate::ros::msgs::Time;
use crate::scenario::Route;

/// The last accepted state of a vehicle.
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
    /// When it was received (monotonic).
    pub received: Instant,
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
    /// Arrival of the first valid state since the last cycle (`Some`: the track is fresh).
    pub fresh_since: Option<Instant>,
    /// Key in the current episode, once it entered the scene.
    pub key: Option<usize>,
    /// It has passed the box; its states are ignored from then on.
    pub passed: bool,
    /// Whether it was in the scene at the last check (for join/leave logs).
    was_active: bool,
    /// It was expected at the last cycle and sent nothing in time: later cycles do not wait
    /// for it until it sends again (one silent vehicle delays one cycle, not every cycle).
    late: bool,
}

impl Track {
    /// A valid state arrived since the last cycle.
    pub fn is_fresh(&self) -> bool {
        self.fresh_since.is_some()
    }

    /// In the scene: not passed, and its last valid state is at most `stale_after` old.
    fn is_active(&self, now: Instant, stale_after: Duration) -> bool {
        !self.passed
            && self
                .state
                .is_some_and(|s| now.saturating_duration_since(s.received) <= stale_after)
    }

    /// Whether the cycle trigger waits for it: a vehicle in the scene, or one discovered
    /// that never sent a valid state (the first states of a new episode), unless it missed
    /// the last cycle.
    fn is_expected(&self, now: Instant, stale_after: Duration) -> bool {
        !self.late && (self.is_active(now, stale_after) || (!self.passed && self.state.is_none()))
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

/// What the cycle trigger looks at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerView {
    /// Some vehicle sent a valid state since the last cycle.
    pub any_fresh: bool,
    /// Every vehicle that is expected this cycle sent one.
    pub all_expected_fresh: bool,
    /// Arrival of the earliest fresh state.
    pub first_fresh: Option<Instant>,
    /// Vehicles in the scene.
    pub active: usize,
    /// Earliest instant at which an expected vehicle that sent nothing since the last cycle
    /// goes stale (and so stops being expected): [`next_due`] needs it, [`cycle_due`] not.
    pub expected_stale_at: Option<Instant>,
}

/// When a cycle runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerConfig {
    /// Longest wait for the rest of a cycle's states after the first arrived.
    pub gather: Duration,
    /// Cycle even without fresh states after this long (vehicles whose states stopped).
    pub idle_period: Duration,
}

impl Default for TriggerConfig {
    fn default() -> Self {
        Self {
            gather: Duration::from_millis(25),
            idle_period: Duration::from_millis(150),
        }
    }
}

/// Whether a cycle is due now: every expected vehicle sent a fresh state; or the first fresh
/// state waited `gather`; or no fresh state is pending, vehicles are in the scene and no
/// cycle ran for `idle_period`. While fresh states are pending only the first two rules
/// apply, so the first states of a new episode (after a long quiet) are gathered into one
/// scene instead of starting an idle cycle with whichever arrived first.
pub fn cycle_due(
    view: &TriggerView,
    since_last_cycle: Duration,
    now: Instant,
    cfg: &TriggerConfig,
) -> bool {
    if view.any_fresh {
        if view.all_expected_fresh {
            return true;
        }
        return view
            .first_fresh
            .is_some_and(|first| now.duration_since(first) >= cfg.gather);
    }
    view.active > 0 && since_last_cycle >= cfg.idle_period
}

/// Whether a status-only cycle (the coordinator's heartbeat) is due: no vehicle in the scene,
/// no fresh state pending, and no cycle for `idle_period`. It publishes a status and touches
/// no track, so vehicles discovered and not yet heard stay expected by the next cycle.
pub fn heartbeat_due(view: &TriggerView, since_last_cycle: Duration, cfg: &TriggerConfig) -> bool {
    !view.any_fresh && view.active == 0 && since_last_cycle >= cfg.idle_period
}

/// When [`heartbeat_due`] next becomes true if nothing arrives (`None`: vehicles are in the
/// scene or states pending, and [`next_due`] names the next cycle).
pub fn next_heartbeat(
    view: &TriggerView,
    last_cycle: Instant,
    cfg: &TriggerConfig,
) -> Option<Instant> {
    (!view.any_fresh && view.active == 0).then(|| last_cycle + cfg.idle_period)
}

/// The earlier of two optional instants (`None` is "never").
pub fn earliest(a: Option<Instant>, b: Option<Instant>) -> Option<Instant> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// The earliest instant at which [`cycle_due`] can become true if nothing else happens (no
/// state arrives, no vehicle is discovered or lost): the end of the gather window, or an
/// expected vehicle going stale, while fresh states are pending; otherwise, with vehicles in
/// the scene, the end of the idle period after `last_cycle`. `None`: only new input can make
/// a cycle due. An instant in the past means due already. The coordinator sleeps until this
/// instant instead of polling the trigger; waking up earlier than needed is harmless
/// (vehicles may have gone stale meanwhile: the caller evaluates [`cycle_due`] again).
pub fn next_due(view: &TriggerView, last_cycle: Instant, cfg: &TriggerConfig) -> Option<Instant> {
    if view.any_fresh {
        if view.all_expected_fresh {
            return view.first_fresh.or(Some(last_cycle));
        }
        let gathered = view.first_fresh.map(|first| first + cfg.gather);
        return earliest(gathered, view.expected_stale_at);
    }
    (view.active > 0).then(|| last_cycle + cfg.idle_period)
}

/// One scene vehicle with what the commands need.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneEntry {
    /// Vehicle id.
    pub id: String,
    /// The controller's view.
    pub vehicle: SceneVehicle,
    /// Stamp of the state used.
    pub stamp: Time,
    /// When that state was received.
    pub received: Instant,
}

/// All vehicle topics the coordinator follows.
#[derive(Debug)]
pub struct Registry {
    tracks: BTreeMap<String, Track>,
    next_key: usize,
    stale_after: Duration,
}

impl Registry {
    /// An empty registry dropping vehicles silent for `stale_after`.
    pub fn new(stale_after: Duration) -> Self {
        Self {
            tracks: BTreeMap::new(),
            next_key: 0,
            stale_after,
        }
    }

    /// Starts following a newly discovered vehicle topic.
    pub fn add(&mut self, id: &str, now: Instant) {
        self.tracks.entry(id.to_string()).or_insert_with(|| Track {
            id: id.to_string(),
            discovered: now,
            state: None,
            fresh_since: None,
            key: None,
            passed: false,
            was_active: false,
            late: false,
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

    /// Takes a valid state of `id` received at `received`.
    pub fn accept(&mut self, id: &str, valid: &ValidState, received: Instant) -> Accepted {
        let Some(track) = self.tracks.get_mut(id) else {
            return Accepted::AlreadyPassed;
        };
        if track.passed {
            return Accepted::AlreadyPassed;
        }
        track.state = Some(TrackedState {
            route: valid.route,
            s_m: valid.s_m,
            speed_mps: valid.speed_mps,
            stamp: valid.stamp,
            received,
        });
        if valid.s_m >= valid.route.passed_s_m() {
            track.passed = true;
            track.fresh_since = None;
            return Accepted::Passed;
        }
        track.fresh_since.get_or_insert(received);
        Accepted::Updated
    }

    /// Number of vehicles in the scene now.
    pub fn active_count(&self, now: Instant) -> usize {
        self.tracks
            .values()
            .filter(|t| t.is_active(now, self.stale_after))
            .count()
    }

    /// Inputs of the cycle trigger (which vehicles it waits for: `Track::is_expected`).
    pub fn trigger_view(&self, now: Instant) -> TriggerView {
        let mut view = TriggerView {
            any_fresh: false,
            all_expected_fresh: true,
            first_fresh: None,
            active: 0,
            expected_stale_at: None,
        };
        for t in self.tracks.values() {
            let active = t.is_active(now, self.stale_after);
            view.active += usize::from(active);
            if let Some(at) = t.fresh_since {
                view.any_fresh = true;
                view.first_fresh = earliest(view.first_fresh, Some(at));
            }
            if t.is_expected(now, self.stale_after) && !t.is_fresh() {
                view.all_expected_fresh = false;
                // Active until `stale_after` has passed (inclusive), stale 1 ns later.
                let stale_at = t
                    .state
                    .filter(|_| active)
                    .map(|s| s.received + self.stale_after + Duration::from_nanos(1));
                view.expected_stale_at = earliest(view.expected_stale_at, stale_at);
            }
        }
        view
    }

    /// Fills `out` with the scene of this cycle in key order, giving keys (in id order) to
    /// vehicles that just entered, and marks all states consumed. Returns the ids that
    /// joined and left the scene since the last call.
    pub fn take_scene(
        &mut self,
        now: Instant,
        out: &mut Vec<SceneEntry>,
    ) -> (Vec<String>, Vec<String>) {
        out.clear();
        let mut joined = Vec::new();
        let mut left = Vec::new();
        let stale_after = self.stale_after;
        for t in self.tracks.values_mut() {
            t.late = !t.is_fresh() && (t.late || t.is_expected(now, stale_after));
            let active = t.is_active(now, stale_after);
            if active && t.key.is_none() {
                t.key = Some(self.next_key);
                self.next_key += 1;
            }
            if active != t.was_active {
                if active {
                    joined.push(t.id.clone());
                } else {
                    left.push(t.id.clone());
                }
                t.was_active = active;
            }
            t.fresh_since = None;
            if let (true, Some(s), Some(key)) = (active, t.state, t.key) {
                out.push(SceneEntry {
                    id: t.id.clone(),
                    vehicle: SceneVehicle {
                        key,
                        route: s.route,
                        s_m: s.s_m,
                        speed_mps: s.speed_mps,
                    },
                    stamp: s.stamp,
                    received: s.received,
                });
            }
        }
        out.sort_by_key(|e| e.vehicle.key);
        (joined, left)
    }

    /// Starts a new episode: keys restart from 0 (call when the scene is empty).
    pub fn new_episode(&mut self) {
        self.next_key = 0;
        for t in self.tracks.values_mut() {
            t.key = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valid(route: Route, s_m: f64, ns: i64) -> ValidState {
        ValidState {
            route,
            s_m,
            lateral_m: 0.0,
            speed_mps: 5.0,
            stamp: Time::from_nanos(ns),
        }
    }

    #[test]
    fn scene_membership_keys_and_trigger() {
        let t0 = Instant::now();
        let cfg = TriggerConfig::default();
        let mut r = Registry::new(Duration::from_millis(300));
        r.add("b", t0);
        r.add("a", t0);
        // Discovered but silent: nothing due, nothing in the scene.
        assert!(!cycle_due(
            &r.trigger_view(t0),
            Duration::from_secs(1),
            t0,
            &cfg
        ));
        assert_eq!(
            r.accept("b", &valid(Route::DL, 10.0, 1), t0),
            Accepted::Updated
        );
        let v = r.trigger_view(t0);
        assert!(v.any_fresh && !v.all_expected_fresh);
        assert!(!cycle_due(&v, Duration::ZERO, t0, &cfg));
        // The gather window expires.
        assert!(cycle_due(&v, Duration::ZERO, t0 + cfg.gather, &cfg));
        r.accept("a", &valid(Route::UD, 12.0, 1), t0);
        assert!(cycle_due(&r.trigger_view(t0), Duration::ZERO, t0, &cfg));
        let mut scene = Vec::new();
        let (joined, _) = r.take_scene(t0, &mut scene);
        assert_eq!(joined, vec!["a".to_string(), "b".to_string()]);
        let ids: Vec<(&str, usize)> = scene
            .iter()
            .map(|e| (e.id.as_str(), e.vehicle.key))
            .collect();
        assert_eq!(ids, vec![("a", 0), ("b", 1)]);
        assert!(!r.trigger_view(t0).any_fresh);

        // b passes; a goes silent and leaves after 0.3 s.
        let t1 = t0 + Duration::from_millis(100);
        assert_eq!(
            r.accept("b", &valid(Route::DL, 200.0, 2), t1),
            Accepted::Passed
        );
        assert_eq!(
            r.accept("b", &valid(Route::DL, 201.0, 3), t1),
            Accepted::AlreadyPassed
        );
        let (_, left) = r.take_scene(t1, &mut scene);
        assert_eq!(scene.len(), 1);
        assert_eq!(left, vec!["b".to_string()]);
        let t2 = t0 + Duration::from_millis(350);
        assert_eq!(r.active_count(t2), 0);
        let (_, left) = r.take_scene(t2, &mut scene);
        assert!(scene.is_empty());
        assert_eq!(left, vec!["a".to_string()]);
        r.new_episode();
        r.add("c", t2);
        r.accept("c", &valid(Route::RL, 5.0, 4), t2);
        r.take_scene(t2, &mut scene);
        assert_eq!(scene[0].vehicle.key, 0);
    }

    #[test]
    fn a_heartbeat_is_due_only_with_an_empty_scene_and_nothing_pending() {
        let t0 = Instant::now();
        let cfg = TriggerConfig::default();
        let mut r = Registry::new(Duration::from_millis(300));
        let idle = cfg.idle_period;
        assert!(!heartbeat_due(&r.trigger_view(t0), idle / 2, &cfg));
        assert!(heartbeat_due(&r.trigger_view(t0), idle, &cfg));
        assert_eq!(
            next_heartbeat(&r.trigger_view(t0), t0, &cfg),
            Some(t0 + idle)
        );
        r.add("a", t0);
        // Discovered, not heard: still a heartbeat, and "a" stays expected.
        assert!(heartbeat_due(&r.trigger_view(t0), idle, &cfg));
        r.accept("a", &valid(Route::DL, 10.0, 1), t0);
        let v = r.trigger_view(t0);
        assert!(!heartbeat_due(&v, idle, &cfg) && next_heartbeat(&v, t0, &cfg).is_none());
        let mut scene = Vec::new();
        r.take_scene(t0, &mut scene);
        // A vehicle in the scene: vehicle cycles, no heartbeat.
        assert!(!heartbeat_due(&r.trigger_view(t0), idle, &cfg));
    }

    #[test]
    fn a_vehicle_that_missed_a_cycle_is_not_waited_for_again_until_it_sends() {
        let t0 = Instant::now();
        let cfg = TriggerConfig::default();
        let mut r = Registry::new(Duration::from_millis(300));
        r.add("a", t0);
        r.add("b", t0);
        r.add("silent", t0);
        r.accept("a", &valid(Route::DL, 10.0, 1), t0);
        r.accept("b", &valid(Route::UD, 10.0, 1), t0);
        // The never-heard "silent" is expected: the first cycle waits the gather window,
        // even after a long quiet (no idle cycle while fresh states are pending).
        assert!(!cycle_due(&r.trigger_view(t0), Duration::ZERO, t0, &cfg));
        assert!(!cycle_due(
            &r.trigger_view(t0),
            Duration::from_secs(5),
            t0,
            &cfg
        ));
        let t1 = t0 + cfg.gather;
        assert!(cycle_due(&r.trigger_view(t1), Duration::ZERO, t1, &cfg));
        let mut scene = Vec::new();
        r.take_scene(t1, &mut scene);
        assert_eq!(scene.len(), 2);
        // Next tick: a and b arrive, and the cycle runs at once.
        let t2 = t0 + Duration::from_millis(100);
        r.accept("a", &valid(Route::DL, 11.0, 2), t2);
        assert!(!cycle_due(&r.trigger_view(t2), Duration::ZERO, t2, &cfg));
        r.accept("b", &valid(Route::UD, 11.0, 2), t2);
        assert!(cycle_due(&r.trigger_view(t2), Duration::ZERO, t2, &cfg));
        r.take_scene(t2, &mut scene);
        // b misses the next tick: that cycle waits for it once, the one after does not.
        let t3 = t0 + Duration::from_millis(200);
        r.accept("a", &valid(Route::DL, 12.0, 3), t3);
        assert!(!cycle_due(&r.trigger_view(t3), Duration::ZERO, t3, &cfg));
        let t3g = t3 + cfg.gather;
        assert!(cycle_due(&r.trigger_view(t3g), Duration::ZERO, t3g, &cfg));
        r.take_scene(t3g, &mut scene);
        let t4 = t0 + Duration::from_millis(300);
        r.accept("a", &valid(Route::DL, 13.0, 4), t4);
        assert!(cycle_due(&r.trigger_view(t4), Duration::ZERO, t4, &cfg));
        r.take_scene(t4, &mut scene);
        // b is back: it is expected again from the cycle after its state.
        let t5 = t0 + Duration::from_millis(400);
        r.accept("b", &valid(Route::UD, 12.0, 5), t5);
        r.accept("a", &valid(Route::DL, 14.0, 5), t5);
        assert!(cycle_due(&r.trigger_view(t5), Duration::ZERO, t5, &cfg));
        r.take_scene(t5, &mut scene);
        let t6 = t0 + Duration::from_millis(500);
        r.accept("a", &valid(Route::DL, 15.0, 6), t6);
        assert!(!cycle_due(&r.trigger_view(t6), Duration::ZERO, t6, &cfg));
    }

    /// Asserts that, with no further input, no cycle is due from `from` until the instant
    /// [`next_due`] names, and that one is due then; returns that instant.
    fn assert_wakes_in_time(
        r: &Registry,
        last_cycle: Instant,
        from: Instant,
        cfg: &TriggerConfig,
    ) -> Option<Instant> {
        let due_at = |t: Instant| cycle_due(&r.trigger_view(t), t - last_cycle, t, cfg);
        let next = next_due(&r.trigger_view(from), last_cycle, cfg);
        let horizon = next.unwrap_or(from + Duration::from_secs(2));
        let mut t = from;
        while t < horizon {
            assert!(!due_at(t), "due at {:?} before {next:?}", t - from);
            t += Duration::from_micros(100);
        }
        if let Some(n) = next {
            assert!(due_at(n), "not due at the instant next_due named");
        }
        next
    }

    #[test]
    fn next_due_names_the_first_instant_a_cycle_becomes_due() {
        let t0 = Instant::now();
        let cfg = TriggerConfig::default();
        let stale_after = Duration::from_millis(300);
        let mut r = Registry::new(stale_after);
        assert_eq!(assert_wakes_in_time(&r, t0, t0, &cfg), None);
        r.add("a", t0);
        r.add("b", t0);
        // Discovered but silent: only input can make a cycle due.
        assert_eq!(assert_wakes_in_time(&r, t0, t0, &cfg), None);
        // One of two: the gather window.
        let t1 = t0 + Duration::from_millis(10);
        r.accept("b", &valid(Route::DL, 10.0, 1), t1);
        assert_eq!(
            assert_wakes_in_time(&r, t0, t1, &cfg),
            Some(t1 + cfg.gather)
        );
        // Both: due at once.
        r.accept("a", &valid(Route::UD, 10.0, 1), t1);
        let now = next_due(&r.trigger_view(t1), t0, &cfg).unwrap();
        assert!(now <= t1 && cycle_due(&r.trigger_view(t1), t1 - t0, t1, &cfg));
        let mut scene = Vec::new();
        r.take_scene(t1, &mut scene);
        // Vehicles in the scene and nothing fresh: the idle period.
        assert_eq!(
            assert_wakes_in_time(&r, t1, t1, &cfg),
            Some(t1 + cfg.idle_period)
        );
        // a sends late in a long quiet spell: b, expected and silent, goes stale before the
        // gather window ends, and from then on a is all the cycle waits for.
        let t2 = t1 + Duration::from_millis(290);
        r.accept("a", &valid(Route::UD, 11.0, 2), t2);
        assert_eq!(
            assert_wakes_in_time(&r, t1, t2, &cfg),
            Some(t1 + stale_after + Duration::from_nanos(1))
        );
        r.take_scene(t2 + Duration::from_millis(20), &mut scene);
        // Everyone stale: nothing to wait for.
        let t3 = t2 + Duration::from_secs(1);
        r.take_scene(t3, &mut scene);
        assert!(scene.is_empty());
        assert_eq!(assert_wakes_in_time(&r, t3, t3, &cfg), None);
    }
}

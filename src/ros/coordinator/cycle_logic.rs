//! One coordinator cycle without I/O: when it is due, the scene from the registry, the
//! chain's decision, the output clamp, the commands and the status. `serve` publishes what
//! it returns over DDS ([`super::cycle`]); `crossway replay` runs the same code on a
//! recording's clock and compares. Time comes from the [`Clock`] passed in.
//!
//! The post-decision path, in [`CycleLogic::decide`]: the chain decides, then its safety
//! supervisor (when the chain is supervised, as `serve`'s is by default) replaces what it
//! must, then the output clamp, then the commands are built. Nothing else touches the
//! accelerations between the decision and the wire.

use std::time::{Duration, Instant};

use super::chain::{ChainDecision, FallbackChain};
use super::clock::Clock;
use super::node::CoordinatorSummary;
use super::output::clamp_commands;
use super::registry::{
    cycle_due, earliest, heartbeat_due, next_due, next_heartbeat, Registry, SceneEntry,
    TriggerConfig,
};
use super::supervision::SupervisedCycle;
use crate::control::{Scene, SceneVehicle};
use crate::ros::msgs::{AccelerationCommand, CoordinatorStatus, Header};

/// Controller name in the status of a cycle without vehicles (nothing decided).
pub const NO_CONTROLLER: &str = "";

/// What a cycle that commanded vehicles produced, before its status.
#[derive(Debug, Clone)]
pub struct Decided {
    /// The chain's decision.
    pub decision: ChainDecision,
    /// One command per scene vehicle, in key order, already clamped.
    pub commands: Vec<AccelerationCommand>,
    /// Commands the output clamp changed this cycle.
    pub clamped: u32,
    /// What the supervisor did (`None`: the chain is not supervised).
    pub supervised: Option<SupervisedCycle>,
    /// Arrival of the newest state used (the latency's start).
    pub newest: Instant,
}

/// A due cycle.
#[derive(Debug, Clone)]
pub enum Due {
    /// Vehicles were commanded: publish the commands, then call [`CycleLogic::status`].
    Commanded(Box<Decided>),
    /// No vehicle in the scene: publish this status only (the heartbeat).
    Empty(CoordinatorStatus),
}

/// The chain and what a cycle keeps from the previous one.
pub struct CycleLogic {
    chain: FallbackChain,
    trigger: TriggerConfig,
    deadline: Duration,
    scene: Vec<SceneEntry>,
    vehicles: Vec<SceneVehicle>,
    accel: Vec<f64>,
    cycle: u64,
    scene_cycle: u64,
    in_episode: bool,
    last_cycle: Instant,
}

impl CycleLogic {
    /// Cycles with `chain`, the first one not before `clock.now()`.
    pub fn new(
        chain: FallbackChain,
        trigger: TriggerConfig,
        deadline: Duration,
        clock: &dyn Clock,
    ) -> Self {
        Self {
            chain,
            trigger,
            deadline,
            scene: Vec::new(),
            vehicles: Vec::new(),
            accel: Vec::new(),
            cycle: 0,
            scene_cycle: 0,
            in_episode: false,
            last_cycle: clock.now(),
        }
    }

    /// The chain's link names (the last resort last).
    pub fn chain_names(&self) -> Vec<String> {
        self.chain.names()
    }

    /// The scene of the cycle just decided (for the shadow controller).
    pub fn scene(&self) -> Scene<'_> {
        Scene {
            vehicles: &self.vehicles,
            cycle: self.scene_cycle.saturating_sub(1),
        }
    }

    /// When something can next be due without new input (see [`next_due`]; the heartbeat
    /// while the scene is empty).
    pub fn next_wake(&self, registry: &Registry, now: Instant) -> Option<Instant> {
        let view = registry.trigger_view(now);
        earliest(
            next_due(&view, self.last_cycle, &self.trigger),
            next_heartbeat(&view, self.last_cycle, &self.trigger),
        )
    }

    /// Runs a cycle if one is due at `clock.now()`. `reset` is called when an episode ended
    /// (the scene emptied, or new vehicles replaced it) after the chain was reset.
    pub fn run_if_due(
        &mut self,
        clock: &dyn Clock,
        registry: &mut Registry,
        rejected_total: u64,
        summary: &mut CoordinatorSummary,
        reset: &mut dyn FnMut(),
    ) -> Option<Due> {
        let now = clock.now();
        let view = registry.trigger_view(now);
        let since = now.saturating_duration_since(self.last_cycle);
        if !cycle_due(&view, since, now, &self.trigger) {
            if heartbeat_due(&view, since, &self.trigger) {
                self.last_cycle = now;
                self.end_episode(registry, reset);
                return Some(Due::Empty(self.empty_status(
                    clock,
                    rejected_total,
                    summary,
                )));
            }
            return None;
        }
        let (joined, left) = registry.take_scene(now, &mut self.scene);
        for id in &joined {
            tracing::info!(vehicle_id = %id, "vehicle joined the scene");
        }
        for id in &left {
            tracing::info!(vehicle_id = %id, "vehicle left the scene");
        }
        self.last_cycle = now;
        if self.scene.is_empty() {
            self.end_episode(registry, reset);
            return Some(Due::Empty(self.empty_status(
                clock,
                rejected_total,
                summary,
            )));
        }
        // A new episode whose vehicles arrived before the scene was seen empty: none of the
        // previous cycle's vehicles is left, so forget per-episode state now.
        let fresh = !self.vehicles.is_empty()
            && self
                .scene
                .iter()
                .all(|e| self.vehicles.iter().all(|v| v.key != e.vehicle.key));
        if fresh {
            self.chain.reset();
            reset();
            tracing::info!("scene replaced by new vehicles: controllers reset");
        }
        self.in_episode = true;
        Some(Due::Commanded(Box::new(self.decide(clock))))
    }

    fn end_episode(&mut self, registry: &mut Registry, reset: &mut dyn FnMut()) {
        if self.in_episode {
            self.chain.reset();
            reset();
            registry.new_episode();
            self.vehicles.clear();
            self.scene_cycle = 0;
            self.in_episode = false;
            tracing::info!("scene empty: controllers reset");
        }
    }

    /// The decision and its commands: chain -> supervisor -> clamp.
    fn decide(&mut self, clock: &dyn Clock) -> Decided {
        self.vehicles.clear();
        self.vehicles.extend(self.scene.iter().map(|e| e.vehicle));
        self.accel.clear();
        self.accel.resize(self.vehicles.len(), 0.0);
        let scene = Scene {
            vehicles: &self.vehicles,
            cycle: self.scene_cycle,
        };
        let decision = self.chain.decide(&scene, &mut self.accel, clock);
        // The supervisor replaces commands on `self.accel` before the clamp: whatever it
        // or the chain asks, only clamped values leave.
        let supervised = self.chain.supervise(&scene, &mut self.accel, clock);
        let clamped = clamp_commands(&mut self.accel);
        let stamp = clock.wall();
        let controller = decision.controller().to_string();
        let commands = self
            .scene
            .iter()
            .zip(&self.accel)
            .map(|(entry, &a)| AccelerationCommand {
                header: Header::intersection(stamp),
                vehicle_id: entry.id.clone(),
                acceleration: a,
                state_stamp: entry.stamp,
                cycle: self.cycle,
                source: controller.clone(),
            })
            .collect();
        let newest = self
            .scene
            .iter()
            .map(|e| e.received)
            .max()
            .unwrap_or_else(|| clock.now());
        self.scene_cycle += 1;
        Decided {
            decision,
            commands,
            clamped,
            supervised,
            newest,
        }
    }

    /// The status of a commanded cycle, once its commands went out (its latency ends now).
    pub fn status(
        &mut self,
        decided: &Decided,
        clock: &dyn Clock,
        rejected_total: u64,
        summary: &mut CoordinatorSummary,
    ) -> CoordinatorStatus {
        let latency = clock.now().saturating_duration_since(decided.newest);
        if latency > self.deadline {
            summary.deadline_misses += 1;
        }
        summary.latency.add(latency.as_secs_f64());
        summary.clamped_commands += u64::from(decided.clamped);
        if let Some(sup) = &decided.supervised {
            summary.supervisor.add(sup);
        }
        let d = &decided.decision;
        *summary
            .decided_by
            .entry(d.controller().to_string())
            .or_insert(0) += 1;
        let reason = d.fallback_reason();
        if !reason.is_empty() {
            tracing::debug!(cycle = self.cycle, controller = %d.controller(), %reason, "fallback");
        }
        let status = CoordinatorStatus {
            header: Header::intersection(clock.wall()),
            cycle: self.cycle,
            vehicles: u32::try_from(decided.commands.len()).unwrap_or(u32::MAX),
            controller: d.controller().to_string(),
            fallback_reason: reason,
            policy_compute_s: d.policy_compute_s.unwrap_or(f64::NAN),
            vics_compute_s: d.vics_compute_s.unwrap_or(f64::NAN),
            cycle_latency_s: latency.as_secs_f64(),
            deadline_misses: u32::try_from(summary.deadline_misses).unwrap_or(u32::MAX),
            rejected_inputs: u32::try_from(rejected_total).unwrap_or(u32::MAX),
            clamped_commands: decided.clamped,
            supervised_vehicles: decided.supervised.as_ref().map_or(0, |s| s.vehicles),
            supervisor_replaced: decided.supervised.as_ref().map_or(0, |s| s.replaced),
            supervisor_unsafe: decided.supervised.as_ref().map_or(0, |s| s.unsafe_vehicles),
            supervisor_compute_s: decided
                .supervised
                .as_ref()
                .map_or(f64::NAN, |s| s.compute_s),
            supervisor_replaced_ids: decided
                .supervised
                .as_ref()
                .map(|s| self.replaced_ids(&s.replaced_keys))
                .unwrap_or_default(),
        };
        self.next_cycle(summary);
        status
    }

    fn empty_status(
        &mut self,
        clock: &dyn Clock,
        rejected_total: u64,
        summary: &mut CoordinatorSummary,
    ) -> CoordinatorStatus {
        let status = CoordinatorStatus {
            header: Header::intersection(clock.wall()),
            cycle: self.cycle,
            vehicles: 0,
            controller: NO_CONTROLLER.to_string(),
            fallback_reason: String::new(),
            policy_compute_s: f64::NAN,
            vics_compute_s: f64::NAN,
            cycle_latency_s: f64::NAN,
            deadline_misses: u32::try_from(summary.deadline_misses).unwrap_or(u32::MAX),
            rejected_inputs: u32::try_from(rejected_total).unwrap_or(u32::MAX),
            clamped_commands: 0,
            supervised_vehicles: 0,
            supervisor_replaced: 0,
            supervisor_unsafe: 0,
            supervisor_compute_s: f64::NAN,
            supervisor_replaced_ids: String::new(),
        };
        summary.empty_cycles += 1;
        self.next_cycle(summary);
        status
    }

    /// The published ids of the vehicles with these keys, comma-separated, in key order.
    fn replaced_ids(&self, keys: &[usize]) -> String {
        let ids: Vec<&str> = self
            .scene
            .iter()
            .filter(|e| keys.contains(&e.vehicle.key))
            .map(|e| e.id.as_str())
            .collect();
        ids.join(",")
    }

    fn next_cycle(&mut self, summary: &mut CoordinatorSummary) {
        self.cycle += 1;
        summary.cycles = self.cycle;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ControlError, Controller, DecisionInfo};
    use crate::ros::coordinator::chain::ChainLink;
    use crate::ros::coordinator::clock::ManualClock;
    use crate::ros::coordinator::validate::ValidState;
    use crate::ros::msgs::Time;
    use crate::scenario::Route;

    /// Asks every vehicle for `accel` m/s^2.
    struct Asks(f64);

    impl Controller for Asks {
        fn name(&self) -> &str {
            "policy"
        }
        fn decide(
            &mut self,
            _scene: &Scene<'_>,
            accel_mps2: &mut [f64],
        ) -> Result<DecisionInfo, ControlError> {
            accel_mps2.iter_mut().for_each(|a| *a = self.0);
            Ok(DecisionInfo::default())
        }
    }

    fn logic_asking(accel: f64, clock: &ManualClock) -> CycleLogic {
        logic_asking_supervised(accel, clock, false)
    }

    /// A chain of [`Asks`], behind the supervisor when `supervised`.
    fn logic_asking_supervised(accel: f64, clock: &ManualClock, supervised: bool) -> CycleLogic {
        use crate::control::supervisor::SupervisorConfig;
        use crate::ros::coordinator::supervision::CycleSupervisor;
        let mut chain = FallbackChain::new(vec![ChainLink {
            name: "policy".into(),
            controller: Ok(Box::new(Asks(accel))),
            budget: None,
        }]);
        if supervised {
            chain = chain.supervised(CycleSupervisor::new(SupervisorConfig::default()).unwrap());
        }
        CycleLogic::new(
            chain,
            TriggerConfig::default(),
            Duration::from_millis(100),
            clock,
        )
    }

    fn state(route: Route, ns: i64) -> ValidState {
        ValidState {
            route,
            s_m: 20.0,
            lateral_m: 0.0,
            speed_mps: 6.0,
            stamp: Time::from_nanos(ns),
        }
    }

    /// Runs the cycle due now, if any; the status of a commanded cycle is completed.
    fn run(
        logic: &mut CycleLogic,
        clock: &ManualClock,
        registry: &mut Registry,
        summary: &mut CoordinatorSummary,
    ) -> Option<(Vec<AccelerationCommand>, CoordinatorStatus)> {
        match logic.run_if_due(clock, registry, 0, summary, &mut || {})? {
            Due::Commanded(d) => {
                let status = logic.status(&d, clock, 0, summary);
                Some((d.commands.clone(), status))
            }
            Due::Empty(status) => Some((Vec::new(), status)),
        }
    }

    #[test]
    fn a_controller_asking_30_mps2_never_gets_past_the_output_clamp() {
        // Bare and behind the supervisor (which replaces some commands before the clamp).
        for (asked, supervised) in [30.0, -30.0, f64::INFINITY]
            .into_iter()
            .flat_map(|a| [(a, false), (a, true)])
        {
            let clock = ManualClock::new(1_000_000_000_000);
            let mut logic = logic_asking_supervised(asked, &clock, supervised);
            let mut registry = Registry::new(Duration::from_millis(300));
            let mut summary = CoordinatorSummary::default();
            let mut published = Vec::new();
            for step in 0..20i64 {
                let ns = 1_000_000_000_000 + step * 100_000_000;
                clock.set_ns(ns);
                for (id, route) in [("a", Route::DL), ("b", Route::UD), ("c", Route::RL)] {
                    registry.add(id, clock.now());
                    registry.accept(id, &state(route, ns), clock.now());
                }
                let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary)
                    .expect("all three fresh: a cycle is due");
                if asked.is_finite() {
                    // Each command is replaced within range, or clamped.
                    let fixed = status.clamped_commands + status.supervisor_replaced;
                    assert_eq!(fixed, 3, "{status:?}");
                    assert_eq!(status.supervised_vehicles, if supervised { 3 } else { 0 });
                } else {
                    // Non-finite commands never reach the clamp: the chain's last resort
                    // decides instead.
                    assert_eq!(status.controller, "brake", "{status:?}");
                }
                published.extend(cmds);
            }
            assert_eq!(published.len(), 60);
            for c in &published {
                assert!(
                    c.acceleration.is_finite() && c.acceleration.abs() <= 5.0,
                    "{asked} m/s^2 asked, {} published",
                    c.acceleration
                );
            }
            let want = if asked.is_finite() { 60 } else { 0 };
            assert_eq!(
                summary.clamped_commands + summary.supervisor.replaced,
                want,
                "{asked} m/s^2, supervised {supervised}"
            );
        }
        // Within the range nothing is touched or counted.
        let clock = ManualClock::new(0);
        let mut logic = logic_asking(4.5, &clock);
        let mut registry = Registry::new(Duration::from_millis(300));
        let mut summary = CoordinatorSummary::default();
        registry.add("a", clock.now());
        registry.accept("a", &state(Route::DL, 1), clock.now());
        let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
        assert_eq!((cmds[0].acceleration, status.clamped_commands), (4.5, 0));
    }

    #[test]
    fn the_supervisor_replaces_unsafe_commands_before_the_clamp_and_says_so() {
        // A follower at 8 m/s 12 m behind a stopped vehicle in its lane, both asked for
        // 30 m/s^2: the follower's command must be replaced (braking), the leader's is
        // only clamped.
        for supervised in [true, false] {
            let clock = ManualClock::new(1_000_000_000_000);
            let mut logic = logic_asking_supervised(30.0, &clock, supervised);
            let mut registry = Registry::new(Duration::from_millis(300));
            let mut summary = CoordinatorSummary::default();
            let state_at = |s_m: f64, speed_mps: f64, ns: i64| ValidState {
                s_m,
                speed_mps,
                ..state(Route::DL, ns)
            };
            for (id, s_m, v) in [("lead", 18.0, 0.0), ("follow", 6.0, 8.0)] {
                registry.add(id, clock.now());
                registry.accept(id, &state_at(s_m, v, 1), clock.now());
            }
            let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
            let accel = |id: &str| {
                cmds.iter()
                    .find(|c| c.vehicle_id == id)
                    .map(|c| c.acceleration)
                    .unwrap()
            };
            assert!(cmds.iter().all(|c| c.acceleration.abs() <= 5.0), "{cmds:?}");
            if supervised {
                assert!(accel("follow") < 0.0, "{cmds:?}");
                assert_eq!(accel("lead"), 5.0, "{cmds:?}");
                assert_eq!(
                    (status.supervised_vehicles, status.supervisor_replaced),
                    (2, 1),
                    "{status:?}"
                );
                assert_eq!(status.supervisor_replaced_ids, "follow");
                assert_eq!(status.supervisor_compute_s, 0.0, "a manual clock");
                assert_eq!(status.clamped_commands, 1, "only the leader's 30 m/s^2");
                assert_eq!(
                    (summary.supervisor.cycles, summary.supervisor.replaced),
                    (1, 1)
                );
            } else {
                assert_eq!((accel("follow"), accel("lead")), (5.0, 5.0));
                assert_eq!(status.supervised_vehicles, 0);
                assert!(status.supervisor_compute_s.is_nan());
                assert_eq!(status.clamped_commands, 2);
                assert_eq!(summary.supervisor.cycles, 0);
            }
        }
    }

    #[test]
    fn a_status_goes_out_every_idle_period_while_no_vehicle_is_present() {
        let clock = ManualClock::new(5_000_000_000);
        let mut logic = logic_asking(1.0, &clock);
        let mut registry = Registry::new(Duration::from_millis(300));
        let mut summary = CoordinatorSummary::default();
        let idle = TriggerConfig::default().idle_period;
        let mut statuses = Vec::new();
        // Two seconds with nobody there, woken only when something is due.
        let end = clock.now() + Duration::from_secs(2);
        while let Some(wake) = logic.next_wake(&registry, clock.now()) {
            if wake > end {
                break;
            }
            clock.set_to(wake);
            let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary)
                .expect("the instant next_wake names is due");
            assert!(cmds.is_empty());
            statuses.push(status);
        }
        assert_eq!(statuses.len() as u128, 2000 / idle.as_millis());
        for (k, s) in statuses.iter().enumerate() {
            assert_eq!(s.cycle, k as u64);
            assert_eq!((s.vehicles, s.controller.as_str()), (0, NO_CONTROLLER));
        }
        // A vehicle arrives: its cycle follows the heartbeats' numbering.
        registry.add("a", clock.now());
        registry.accept("a", &state(Route::DL, 1), clock.now());
        let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
        assert_eq!((cmds.len(), status.vehicles), (1, 1));
        assert_eq!(status.cycle, statuses.len() as u64);
        assert_eq!(summary.empty_cycles, statuses.len() as u64);
        assert_eq!(summary.latency.count(), 1);
    }
}

//! One coordinator cycle without I/O: when it is due, the scene from the registry, the
//! chain's decision, the output clamp, the commands and the status. `serve` publishes what
//! it returns over DDS ([`super::cycle`]); `crossway replay` runs the same code on a
//! recording's clock and compares. Time comes from the [`Clock`] passed in.
//!
//! Decisions run on the clock: the decision of cycle `k` (the 10 Hz wall-clock grid of
//! [`crate::control::link::grid`]) runs at its instant, `lead` before cycle `k` starts,
//! whatever has arrived; every vehicle is presented at its newest state carried forward to
//! cycle `k` ([`Registry::take_scene`]), and its command is stamped with cycle `k`, the tick
//! it is for. With nobody in the scene the cycle publishes a status only (the heartbeat).
//! A decision instant missed (the loop was held up) is skipped, never run late twice.
//!
//! The post-decision path, in [`CycleLogic::decide`]: the chain decides, then its safety
//! supervisor (when the chain is supervised, as `serve`'s is by default) replaces what it
//! must, then the output clamp, then the commands are built. Nothing else touches the
//! accelerations between the decision and the wire, except the age rule's braked tier (off
//! by default), which overrides a braked vehicle's command with a brake.

use std::time::{Duration, Instant};

use super::chain::{ChainDecision, FallbackChain};
use super::clock::Clock;
use super::node::CoordinatorSummary;
use super::output::clamp_commands;
use super::registry::{Registry, SceneEntry, TriggerConfig};
use super::supervision::SupervisedCycle;
use crate::control::link::BRAKE_MPS2;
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
    /// The decision instant (monotonic): the cycle latency's start.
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
    /// The next cycle to decide.
    next_cycle: u64,
}

impl CycleLogic {
    /// Cycles with `chain`, the first one the first whose decision instant is not before
    /// `clock`'s time.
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
            next_cycle: first_cycle(&trigger, clock),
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

    /// The monotonic instant of the next decision on `clock`.
    pub fn next_wake(&self, clock: &dyn Clock) -> Option<Instant> {
        let ahead_ns = self
            .trigger
            .decision_ns(self.next_cycle)
            .saturating_sub(clock.wall().as_nanos());
        Some(clock.now() + Duration::from_nanos(u64::try_from(ahead_ns).unwrap_or(0)))
    }

    /// Runs the decision whose instant has come at `clock`'s time, if any (the latest one:
    /// instants missed meanwhile are skipped and logged). `reset` is called when an episode
    /// ended (the scene emptied, or new vehicles replaced it) after the chain was reset.
    pub fn run_if_due(
        &mut self,
        clock: &dyn Clock,
        registry: &mut Registry,
        rejected_total: u64,
        summary: &mut CoordinatorSummary,
        reset: &mut dyn FnMut(),
    ) -> Option<Due> {
        let wall_ns = clock.wall().as_nanos();
        let cycle = self
            .trigger
            .latest_decided_by(wall_ns)
            .filter(|&c| c >= self.next_cycle)?;
        if cycle > self.next_cycle {
            tracing::warn!(
                skipped = cycle - self.next_cycle,
                cycle,
                "decision instants missed: skipped"
            );
        }
        self.next_cycle = cycle + 1;
        self.cycle = cycle;
        let decided_ns = self.trigger.decision_ns(cycle);
        let late = Duration::from_nanos(u64::try_from(wall_ns - decided_ns).unwrap_or(0));
        let decided_at = clock.now().checked_sub(late).unwrap_or_else(|| clock.now());
        let changes = registry.take_scene(cycle, decided_ns, decided_at, &mut self.scene);
        for id in &changes.joined {
            tracing::info!(vehicle_id = %id, "vehicle joined the scene");
        }
        for id in &changes.left {
            tracing::info!(vehicle_id = %id, "vehicle left the scene");
        }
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
        let mut decided = self.decide(clock);
        for (cmd, entry) in decided.commands.iter_mut().zip(&self.scene) {
            if entry.braked {
                cmd.acceleration = BRAKE_MPS2;
            }
        }
        registry.commanded(cycle, &decided.commands);
        decided.newest = decided_at;
        Some(Due::Commanded(Box::new(decided)))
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
        summary.cycles += 1;
    }
}

/// The first cycle whose decision instant is at or after `clock`'s time.
fn first_cycle(trigger: &TriggerConfig, clock: &dyn Clock) -> u64 {
    let now_ns = clock.wall().as_nanos();
    match trigger.latest_decided_by(now_ns) {
        Some(c) if trigger.decision_ns(c) == now_ns => c,
        Some(c) => c + 1,
        None => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::link::AgeRule;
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

    /// Start of the tests' clock: a cycle start on the grid (ns since the epoch).
    const T0_NS: i64 = 1_700_000_000_000_000_000;

    #[test]
    fn a_controller_asking_30_mps2_never_gets_past_the_output_clamp() {
        let lead_ns = TriggerConfig::default().lead_ns();
        // Bare and behind the supervisor (which replaces some commands before the clamp).
        for (asked, supervised) in [30.0, -30.0, f64::INFINITY]
            .into_iter()
            .flat_map(|a| [(a, false), (a, true)])
        {
            let clock = ManualClock::new(T0_NS);
            let mut logic = logic_asking_supervised(asked, &clock, supervised);
            let mut registry = Registry::new(AgeRule::default());
            let mut summary = CoordinatorSummary::default();
            let mut published = Vec::new();
            for step in 1..=20i64 {
                // States of cycle `step - 1`, then the decision of cycle `step`.
                let ns = T0_NS + (step - 1) * 100_000_000;
                clock.set_ns(ns + 1_000_000);
                for (id, route) in [("a", Route::DL), ("b", Route::UD), ("c", Route::RL)] {
                    registry.add(id, clock.now());
                    registry.accept(id, &state(route, ns), clock.wall());
                }
                clock.set_ns(ns + 100_000_000 - lead_ns);
                let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary)
                    .expect("a decision instant: a cycle is due");
                assert_eq!(status.cycle, 17_000_000_000 + step as u64);
                assert!(cmds.iter().all(|c| c.cycle == status.cycle));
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
                // Nothing more is due before the next decision instant.
                clock.set_ns(ns + 120_000_000);
                assert!(run(&mut logic, &clock, &mut registry, &mut summary).is_none());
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
        let clock = ManualClock::new(T0_NS);
        let mut logic = logic_asking(4.5, &clock);
        let mut registry = Registry::new(AgeRule::default());
        let mut summary = CoordinatorSummary::default();
        registry.add("a", clock.now());
        registry.accept("a", &state(Route::DL, T0_NS), clock.wall());
        clock.set_ns(T0_NS + 100_000_000 - lead_ns);
        let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
        assert_eq!((cmds[0].acceleration, status.clamped_commands), (4.5, 0));
    }

    #[test]
    fn the_supervisor_replaces_unsafe_commands_before_the_clamp_and_says_so() {
        // A follower at 8 m/s 12 m behind a stopped vehicle in its lane, both asked for
        // 30 m/s^2: the follower's command must be replaced (braking), and the leader's too
        // (the supervisor's recovery: it pulls away); bare, both are only clamped.
        for supervised in [true, false] {
            let lead_ns = TriggerConfig::default().lead_ns();
            let clock = ManualClock::new(T0_NS + 1_000_000);
            let mut logic = logic_asking_supervised(30.0, &clock, supervised);
            let mut registry = Registry::new(AgeRule::default());
            let mut summary = CoordinatorSummary::default();
            let state_at = |s_m: f64, speed_mps: f64, ns: i64| ValidState {
                s_m,
                speed_mps,
                ..state(Route::DL, ns)
            };
            for (id, s_m, v) in [("lead", 18.0, 0.0), ("follow", 6.0, 8.0)] {
                registry.add(id, clock.now());
                registry.accept(id, &state_at(s_m, v, T0_NS), clock.wall());
            }
            // The decision of the next cycle, on states one cycle old.
            clock.set_ns(T0_NS + 100_000_000 - lead_ns);
            let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
            let accel = |id: &str| {
                cmds.iter()
                    .find(|c| c.vehicle_id == id)
                    .map(|c| c.acceleration)
                    .unwrap()
            };
            assert!(cmds.iter().all(|c| c.acceleration.abs() <= 5.0), "{cmds:?}");
            if supervised {
                // The follower is already too close to stop behind the leader (outside the
                // property): it is braked, counted unsafe, and its leader is sent the largest
                // command its own bound allows (it pulls away) instead of the asked 30 m/s^2.
                assert!(accel("follow") < 0.0, "{cmds:?}");
                assert!(accel("lead") > 0.0, "{cmds:?}");
                assert_eq!(
                    (
                        status.supervised_vehicles,
                        status.supervisor_replaced,
                        status.supervisor_unsafe
                    ),
                    (2, 2, 1),
                    "{status:?}"
                );
                assert_eq!(status.supervisor_replaced_ids, "follow,lead");
                assert_eq!(status.supervisor_compute_s, 0.0, "a manual clock");
                assert_eq!(status.clamped_commands, 0, "both replaced within range");
                assert_eq!(
                    (summary.supervisor.cycles, summary.supervisor.replaced),
                    (1, 2)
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
    fn a_decision_runs_every_cycle_on_the_clock_with_or_without_vehicles() {
        let clock = ManualClock::new(T0_NS);
        let mut logic = logic_asking(1.0, &clock);
        let mut registry = Registry::new(AgeRule::default());
        let mut summary = CoordinatorSummary::default();
        let mut statuses = Vec::new();
        // Two seconds with nobody there, woken only when something is due.
        let end = clock.now() + Duration::from_secs(2);
        while let Some(wake) = logic.next_wake(&clock) {
            if wake > end {
                break;
            }
            clock.set_to(wake);
            let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary)
                .expect("the instant next_wake names is due");
            assert!(cmds.is_empty());
            statuses.push(status);
        }
        assert_eq!(statuses.len(), 20);
        let first = statuses[0].cycle;
        assert_eq!(first, 17_000_000_001);
        for (k, s) in statuses.iter().enumerate() {
            assert_eq!(s.cycle, first + k as u64);
            assert_eq!((s.vehicles, s.controller.as_str()), (0, NO_CONTROLLER));
        }
        // A vehicle arrives: the next decision commands it.
        registry.add("a", clock.now());
        registry.accept(
            "a",
            &state(Route::DL, clock.wall().as_nanos()),
            clock.wall(),
        );
        let wake = logic.next_wake(&clock).unwrap();
        clock.set_to(wake + Duration::from_millis(3));
        let (cmds, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
        assert_eq!((cmds.len(), status.vehicles), (1, 1));
        assert_eq!(status.cycle, first + statuses.len() as u64);
        assert_eq!(summary.empty_cycles, statuses.len() as u64);
        assert_eq!(summary.latency.count(), 1);
        // The latency runs from the decision instant, not from the (late) wake-up.
        assert!((status.cycle_latency_s - 0.003).abs() < 1e-9, "{status:?}");
        // A loop held up for 0.35 s skips the instants it missed.
        let wake = logic.next_wake(&clock).unwrap();
        clock.set_to(wake + Duration::from_millis(350));
        let (_, status) = run(&mut logic, &clock, &mut registry, &mut summary).unwrap();
        assert_eq!(status.cycle, first + statuses.len() as u64 + 4);
        assert!(run(&mut logic, &clock, &mut registry, &mut summary).is_none());
    }
}

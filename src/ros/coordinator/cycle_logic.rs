//! One coordinator cycle without I/O: when it is due, the scene from the registry, the
//! chain's decision, the output clamp, the commands and the status. `serve` publishes what
//! it returns over DDS ([`super::cycle`]); `crossway replay` runs the same code on a
//! recording's clock and compares. Time comes from the [`Clock`] passed in.
//!
//! The post-decision path, in [`CycleLogic::decide`]: the chain decides, then (the place
//! for a safety supervisor) the output clamp, then the commands are built. Nothing else
//! touches the accelerations between the decision and the wire.

use std::time::{Duration, Instant};

use super::chain::{ChainDecision, FallbackChain};
use super::clock::Clock;
use super::node::CoordinatorSummary;
use super::output::clamp_commands;
use super::registry::{
    cycle_due, earliest, heartbeat_due, next_due, next_heartbeat, Registry, SceneEntry,
    TriggerConfig,
};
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
                return Some(Due::Empty(self.empty_status(clock, rejected_total, summary)));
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
            return Some(Due::Empty(self.empty_status(clock, rejected_total, summary)));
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

    /// The decision and its commands: chain -> [safety supervisor goes here] -> clamp.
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
        // A safety supervisor replaces commands here, on `self.accel` and `scene`, before
        // the clamp: whatever it or the chain asks, only clamped values leave.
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
        };
        summary.empty_cycles += 1;
        self.next_cycle(summary);
        status
    }

    fn next_cycle(&mut self, summary: &mut CoordinatorSummary) {
        self.cycle += 1;
        summary.cycles = self.cycle;
    }
}

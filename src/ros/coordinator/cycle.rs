//! One coordinator cycle: the scene from the registry, the fallback chain's decision, a
//! command per vehicle, the status (held back for the shadow's time when it has one), and
//! the controllers' reset when an episode ends.

use std::time::{Duration, Instant};

use super::chain::FallbackChain;
use super::intake::Intake;
use super::io::{create_err, Io};
use super::node::{CoordinatorConfig, CoordinatorError, CoordinatorSummary};
use super::pending::PendingStatuses;
use super::registry::{cycle_due, earliest, next_due, SceneEntry, TriggerConfig};
use super::shadow::{Shadow, ShadowResult};
use crate::control::{Controller, Scene, SceneVehicle};
use crate::ros::msgs::{AccelerationCommand, CoordinatorStatus, Header, Time};

/// The controllers and what a cycle keeps from the previous one.
pub(super) struct Cycler {
    chain: FallbackChain,
    shadow: Option<Shadow>,
    pending: PendingStatuses,
    trigger: TriggerConfig,
    deadline: Duration,
    shadow_wait: Duration,
    scene: Vec<SceneEntry>,
    vehicles: Vec<SceneVehicle>,
    accel: Vec<f64>,
    cycle: u64,
    scene_cycle: u64,
    in_episode: bool,
    last_cycle: Instant,
}

impl Cycler {
    /// Warms the chain and the shadow controller up on a scenario's first scene (so the first
    /// real cycle is not slower) and starts the shadow's thread.
    pub(super) fn new(
        mut chain: FallbackChain,
        shadow: Option<Box<dyn Controller>>,
        config: &CoordinatorConfig,
    ) -> Result<Self, CoordinatorError> {
        let warm = crate::control::initial_scene(&crate::scenario::EpisodeSpec::generate(0));
        let warm_scene = Scene {
            vehicles: &warm,
            cycle: 0,
        };
        chain.warm_up(&warm_scene);
        let shadow = match shadow {
            Some(mut c) => {
                let mut out = vec![0.0; warm.len()];
                let _ = c.decide(&warm_scene, &mut out);
                c.reset();
                Some(Shadow::spawn(c).map_err(|e| create_err("shadow thread")(e.to_string()))?)
            }
            None => None,
        };
        tracing::info!(chain = ?chain.names(), shadow = shadow.as_ref().map(|s| s.name().to_string()), "coordinator running");
        Ok(Self {
            chain,
            shadow,
            pending: PendingStatuses::default(),
            trigger: config.trigger,
            deadline: config.deadline,
            shadow_wait: config.shadow_wait,
            scene: Vec::new(),
            vehicles: Vec::new(),
            accel: Vec::new(),
            cycle: 0,
            scene_cycle: 0,
            in_episode: false,
            last_cycle: Instant::now(),
        })
    }

    /// The next shadow result (waits for it; never completes without a shadow).
    pub(super) async fn next_shadow_result(&mut self) -> Option<ShadowResult> {
        match &mut self.shadow {
            Some(sh) => sh.next_result().await,
            None => std::future::pending().await,
        }
    }

    /// Completes the status `r` belongs to (and publishes it, after older ones).
    pub(super) fn shadow_result(&mut self, r: ShadowResult, io: &mut Io<'_>) {
        self.pending.complete(r, |s| io.publish_status(s));
    }

    /// Publishes the statuses that waited `shadow_wait` for their shadow result.
    pub(super) fn expire_pending(&mut self, now: Instant, io: &mut Io<'_>) {
        self.pending
            .expire(now, self.shadow_wait, |s| io.publish_status(s));
    }

    /// When something is next due without new input: a cycle (see [`next_due`]) or a held
    /// status's expiry.
    pub(super) fn next_wake(&self, intake: &Intake, now: Instant) -> Option<Instant> {
        let view = intake.registry.trigger_view(now);
        let cycle = next_due(&view, self.last_cycle, &self.trigger);
        earliest(cycle, self.pending.next_expiry(self.shadow_wait))
    }

    /// Runs a cycle if one is due at `now`; true when it commanded vehicles.
    pub(super) fn run_if_due(
        &mut self,
        now: Instant,
        intake: &mut Intake,
        io: &mut Io<'_>,
        summary: &mut CoordinatorSummary,
    ) -> bool {
        let view = intake.registry.trigger_view(now);
        if !cycle_due(
            &view,
            now.duration_since(self.last_cycle),
            now,
            &self.trigger,
        ) {
            return false;
        }
        let (joined, left) = intake.registry.take_scene(now, &mut self.scene);
        for id in &joined {
            tracing::info!(vehicle_id = %id, "vehicle joined the scene");
        }
        for id in &left {
            tracing::info!(vehicle_id = %id, "vehicle left the scene");
        }
        self.last_cycle = now;
        if self.scene.is_empty() {
            if self.in_episode {
                self.reset_controllers();
                intake.registry.new_episode();
                self.vehicles.clear();
                self.scene_cycle = 0;
                self.in_episode = false;
                tracing::info!("scene empty: controllers reset");
            }
            return false;
        }
        // A new episode whose vehicles arrived before the scene was seen empty: none of the
        // previous cycle's vehicles is left, so forget per-episode state now.
        let fresh = !self.vehicles.is_empty()
            && self
                .scene
                .iter()
                .all(|e| self.vehicles.iter().all(|v| v.key != e.vehicle.key));
        if fresh {
            self.reset_controllers();
            tracing::info!("scene replaced by new vehicles: controllers reset");
        }
        self.in_episode = true;
        self.decide_and_command(now, intake, io, summary);
        true
    }

    fn reset_controllers(&mut self) {
        self.chain.reset();
        if let Some(sh) = &self.shadow {
            sh.reset();
        }
    }

    fn decide_and_command(
        &mut self,
        now: Instant,
        intake: &Intake,
        io: &mut Io<'_>,
        summary: &mut CoordinatorSummary,
    ) {
        let cycle = self.cycle;
        self.vehicles.clear();
        self.vehicles.extend(self.scene.iter().map(|e| e.vehicle));
        self.accel.clear();
        self.accel.resize(self.vehicles.len(), 0.0);
        let sc = Scene {
            vehicles: &self.vehicles,
            cycle: self.scene_cycle,
        };
        let decision = self.chain.decide(&sc, &mut self.accel);
        let mut newest = self.scene[0].received;
        for (entry, &a) in self.scene.iter().zip(self.accel.iter()) {
            newest = newest.max(entry.received);
            let Some(ep) = intake.endpoints.get(&entry.id) else {
                continue;
            };
            let cmd = AccelerationCommand {
                header: Header::intersection(Time::now()),
                vehicle_id: entry.id.clone(),
                acceleration: a,
                state_stamp: entry.stamp,
                cycle,
                source: decision.controller.clone(),
            };
            io.publish_command(&ep.cmd_pub, &ep.cmd_topic, cmd);
        }
        let latency = newest.elapsed();
        let latency_s = latency.as_secs_f64();
        if latency > self.deadline {
            summary.deadline_misses += 1;
        }
        summary.latencies_s.push(latency_s);
        *summary
            .decided_by
            .entry(decision.controller.clone())
            .or_insert(0) += 1;
        if !decision.fallback_reason.is_empty() {
            tracing::debug!(cycle, controller = %decision.controller, reason = %decision.fallback_reason, "fallback");
        }
        let status = CoordinatorStatus {
            header: Header::intersection(Time::now()),
            cycle,
            vehicles: u32::try_from(self.vehicles.len()).unwrap_or(u32::MAX),
            controller: decision.controller.clone(),
            fallback_reason: decision.fallback_reason.clone(),
            policy_compute_s: decision.policy_compute_s,
            vics_compute_s: decision.vics_compute_s,
            cycle_latency_s: latency_s,
            deadline_misses: u32::try_from(summary.deadline_misses).unwrap_or(u32::MAX),
            rejected_inputs: u32::try_from(intake.rejects.total()).unwrap_or(u32::MAX),
        };
        let shadowed = decision.vics_compute_s.is_nan()
            && self.shadow.as_ref().is_some_and(|sh| sh.offer(cycle, &sc));
        if shadowed {
            self.pending.push(status, now);
        } else {
            io.publish_status(status);
        }
        self.cycle += 1;
        self.scene_cycle += 1;
        summary.cycles = self.cycle;
    }

    /// Publishes every held status (shutdown).
    pub(super) fn finish(&mut self, io: &mut Io<'_>) {
        self.pending.drain(|s| io.publish_status(s));
    }
}

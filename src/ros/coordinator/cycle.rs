//! One coordinator cycle over DDS: [`CycleLogic`] decides, this publishes its commands and
//! its status (held back for the shadow's time when it has one), and keeps the shadow
//! controller's thread.

use std::time::Instant;

use super::chain::FallbackChain;
use super::clock::Clock;
use super::cycle_logic::{CycleLogic, Due};
use super::intake::Intake;
use super::io::{create_err, Io};
use super::node::{CoordinatorConfig, CoordinatorError, CoordinatorSummary};
use super::pending::PendingStatuses;
use super::shadow::{Shadow, ShadowResult};
use crate::control::{Controller, Scene};

/// The cycle logic, the shadow and the statuses waiting for it.
pub(super) struct Cycler {
    logic: CycleLogic,
    shadow: Option<Shadow>,
    pending: PendingStatuses,
    shadow_wait: std::time::Duration,
}

impl Cycler {
    /// Warms the chain and the shadow controller up on a scenario's first scene (so the first
    /// real cycle is not slower) and starts the shadow's thread.
    pub(super) fn new(
        mut chain: FallbackChain,
        shadow: Option<Box<dyn Controller>>,
        config: &CoordinatorConfig,
        clock: &dyn Clock,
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
        let logic = CycleLogic::new(chain, config.trigger, config.deadline, clock);
        tracing::info!(chain = ?logic.chain_names(), shadow = shadow.as_ref().map(|s| s.name().to_string()), "coordinator running");
        Ok(Self {
            logic,
            shadow,
            pending: PendingStatuses::default(),
            shadow_wait: config.shadow_wait,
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

    /// When something is next due: the next decision or a held status's expiry.
    pub(super) fn next_wake(&self, clock: &dyn Clock) -> Option<Instant> {
        let next = self.logic.next_wake(clock);
        match (next, self.pending.next_expiry(self.shadow_wait)) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Runs a cycle if one is due at `clock.now()`; true when it commanded vehicles.
    pub(super) fn run_if_due(
        &mut self,
        clock: &dyn Clock,
        intake: &mut Intake,
        io: &mut Io<'_>,
        summary: &mut CoordinatorSummary,
    ) -> bool {
        let rejected = intake.admission.rejects.total();
        let shadow = self.shadow.as_ref();
        let mut reset_shadow = || {
            if let Some(sh) = shadow {
                sh.reset();
            }
        };
        let due = self.logic.run_if_due(
            clock,
            &mut intake.admission.registry,
            rejected,
            summary,
            &mut reset_shadow,
        );
        match due {
            None => false,
            Some(Due::Empty(status)) => {
                io.publish_status(status);
                false
            }
            Some(Due::Commanded(decided)) => {
                for cmd in &decided.commands {
                    if let Some(ep) = intake.endpoints.get(&cmd.vehicle_id) {
                        io.publish_command(&ep.cmd_pub, &ep.cmd_topic, cmd.clone());
                    }
                }
                let status = self.logic.status(&decided, clock, rejected, summary);
                let cycle = status.cycle;
                let shadowed = decided.decision.vics_compute_s.is_none()
                    && self
                        .shadow
                        .as_ref()
                        .is_some_and(|sh| sh.offer(cycle, &self.logic.scene()));
                if shadowed {
                    self.pending.push(status, clock.now());
                } else {
                    io.publish_status(status);
                }
                true
            }
        }
    }

    /// Publishes every held status (shutdown).
    pub(super) fn finish(&mut self, io: &mut Io<'_>) {
        self.pending.drain(|s| io.publish_status(s));
    }
}

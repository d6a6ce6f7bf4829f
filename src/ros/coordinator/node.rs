//! The coordinator's event loop: a tokio task reacting to DDS input, timers and signals.
//!
//! [`run`] drives one future on a current-thread tokio runtime (one core does the cycles;
//! the shadow controller has a thread of its own). The future waits in a `tokio::select!`
//! for whichever comes first:
//!
//! - a sample from a reader task ([`super::inputs`]: vehicle states, episode events), taken
//!   with every other sample already queued; it waits in its vehicle's inbox for the next
//!   decision ([`super::registry`]);
//! - the next decision instant: a fixed 10 Hz timer on the wall-clock grid, `lead` (50 ms)
//!   before each cycle starts ([`super::cycle_logic`]), which never waits for arrivals; or
//!   a held status expires;
//! - a shadow result, completing its cycle's status;
//! - discovery, every `discovery_poll`: new vehicle topics get a reader task and a command
//!   publisher, topics without writers are dropped;
//! - the health check, every half second: if RustDDS's threads died the node stops with
//!   [`CoordinatorError::Dds`] rather than run deaf;
//! - SIGINT/SIGTERM, received on the signal thread of [`ShutdownSignal`] (signals stay
//!   blocked in RustDDS's threads) and passed on through a watch channel.
//!
//! Every decision instant runs a cycle: with vehicles in the scene it commands them, without
//! it publishes a status only (the coordinator's heartbeat). tokio's timers have millisecond
//! resolution, so a decision starts up to about 1 ms after its instant; the cycle latency is
//! measured from the instant. The commands never wait for the shadow controller: a cycle's
//! status waits for its shadow result (briefly) so both compute times refer to the same
//! states.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio::time::MissedTickBehavior;

use super::chain::FallbackChain;
use super::clock::{Clock, SystemClock};
use super::cycle::Cycler;
use super::inputs::INPUT_QUEUE;
use super::intake::Intake;
use super::io::Io;
use super::latency::LatencyHistogram;
use super::registry::TriggerConfig;
use super::supervision::SupervisorSummary;
use super::validate::ValidationLimits;
use crate::control::link::AgeRule;
use crate::ros::dds::{DdsContext, DdsError};
use crate::ros::signals::ShutdownSignal;

/// Which Crossway message a tapped sample is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// `VehicleState` (received).
    VehicleState,
    /// `AccelerationCommand` (sent).
    AccelerationCommand,
    /// `CoordinatorStatus` (sent).
    CoordinatorStatus,
    /// `EpisodeEvent` (received from the simulator).
    EpisodeEvent,
    /// `RejectedInput` (sent).
    RejectedInput,
}

/// Sees every message the coordinator receives or sends (the recorder implements it).
/// Must not block: it is called on the command path.
pub trait MessageTap {
    /// One message on `topic`: CDR bytes with encapsulation header, receive or send time,
    /// and the message's own header stamp (both ns since the epoch).
    fn message(
        &mut self,
        topic: &str,
        kind: MessageKind,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    );
}

/// Settings of the coordinator loop.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// Checks applied to every state.
    pub limits: ValidationLimits,
    /// When decisions run (their lead before each cycle).
    pub trigger: TriggerConfig,
    /// How old a vehicle's newest state may be before it is braked or counts as gone.
    pub age_rule: AgeRule,
    /// A cycle whose latency exceeds this counts as a deadline miss.
    pub deadline: Duration,
    /// How often discovery is polled.
    pub discovery_poll: Duration,
    /// How often RustDDS's threads are checked.
    pub health_check: Duration,
    /// Longest wait of a cycle's status for its shadow result.
    pub shadow_wait: Duration,
    /// Stop after this many cycles (tests); `None` runs until a signal.
    pub max_cycles: Option<u64>,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        Self {
            limits: ValidationLimits::default(),
            trigger: TriggerConfig::default(),
            age_rule: AgeRule::default(),
            deadline: Duration::from_millis(100),
            discovery_poll: Duration::from_millis(20),
            health_check: Duration::from_millis(500),
            shadow_wait: Duration::from_millis(500),
            max_cycles: None,
        }
    }
}

/// Why the coordinator stopped abnormally.
#[derive(Debug, thiserror::Error)]
pub enum CoordinatorError {
    /// DDS setup or RustDDS threads died.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The tokio runtime could not be built.
    #[error("cannot start the coordinator's runtime: {0}")]
    Runtime(std::io::Error),
    /// A topic, reader or writer could not be created.
    #[error("cannot create {what}: {reason}")]
    Create {
        /// What.
        what: String,
        /// Why.
        reason: String,
    },
}

/// What a run did, for the final log line and tests. Bounded: a long-running `serve` keeps
/// a latency histogram, not every latency.
#[derive(Debug, Clone, Default)]
pub struct CoordinatorSummary {
    /// Cycles run (those without vehicles included).
    pub cycles: u64,
    /// Cycles without vehicles (only a status went out).
    pub empty_cycles: u64,
    /// Latencies of the cycles that commanded vehicles (s).
    pub latency: LatencyHistogram,
    /// Commands the output clamp changed (into [-5, 5] m/s^2).
    pub clamped_commands: u64,
    /// What the safety supervisor did (nothing when the chain is not supervised).
    pub supervisor: SupervisorSummary,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Rejected inputs by reason.
    pub rejected: BTreeMap<&'static str, u64>,
    /// Cycles decided by each controller.
    pub decided_by: BTreeMap<String, u64>,
    /// The signal that stopped it, if any.
    pub signal: Option<i32>,
}

/// Runs the coordinator until a shutdown signal (or `max_cycles`), with `chain` deciding and
/// `shadow` (if any) timed beside it. `tap` sees every message received or sent. Blocks the
/// calling thread, which runs a current-thread tokio runtime: the coordinator is its main
/// task, beside one task per DDS reader.
pub fn run(
    ctx: &DdsContext,
    config: &CoordinatorConfig,
    chain: FallbackChain,
    shadow: Option<Box<dyn crate::control::Controller>>,
    tap: Option<&mut dyn MessageTap>,
    shutdown: &ShutdownSignal,
) -> Result<CoordinatorSummary, CoordinatorError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .map_err(CoordinatorError::Runtime)?;
    runtime.block_on(async move {
        let clock = SystemClock;
        let (mut io, episode_reader) = Io::create(ctx, tap)?;
        let mut cycler = Cycler::new(chain, shadow, config, &clock)?;
        let (input_tx, mut inputs) = mpsc::channel(INPUT_QUEUE);
        let mut intake = Intake::new(config.limits, config.age_rule, input_tx, episode_reader);
        let participant = ctx.context.domain_participant();
        let mut summary = CoordinatorSummary::default();
        let mut discovery = tokio::time::interval(config.discovery_poll);
        discovery.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut health = tokio::time::interval_at(
            tokio::time::Instant::now() + config.health_check,
            config.health_check,
        );
        health.set_missed_tick_behavior(MissedTickBehavior::Delay);

        loop {
            let wake = cycler.next_wake(&clock);
            tokio::select! {
                biased;
                signal = shutdown.wait() => {
                    summary.signal = Some(signal);
                    break;
                }
                Some(input) = inputs.recv() => {
                    intake.receive(input, &mut io, &clock);
                    while let Ok(input) = inputs.try_recv() {
                        intake.receive(input, &mut io, &clock);
                    }
                }
                Some(result) = cycler.next_shadow_result() => cycler.shadow_result(result, &mut io),
                () = sleep_until(wake) => {}
                _ = discovery.tick() => intake.discover(&participant, &mut io, clock.now())?,
                _ = health.tick() => ctx.check_alive()?,
            }
            cycler.expire_pending(clock.now(), &mut io);
            let commanded = cycler.run_if_due(&clock, &mut intake, &mut io, &mut summary);
            if commanded && config.max_cycles.is_some_and(|m| summary.cycles >= m) {
                break;
            }
        }
        cycler.finish(&mut io);
        summary.rejected = intake.admission.rejects.by_reason();
        tracing::info!(cycles = summary.cycles, empty_cycles = summary.empty_cycles, episodes_seen = intake.episodes_seen, deadline_misses = summary.deadline_misses, clamped_commands = summary.clamped_commands, supervisor_replaced = summary.supervisor.replaced, rejected = ?summary.rejected, decided_by = ?summary.decided_by, "coordinator stopped");
        Ok(summary)
    })
}

/// Sleeps until `at`; never completes for `None`.
async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at.into()).await,
        None => std::future::pending().await,
    }
}

//! One run of the simulated vehicles: endpoints, matching, the clocked loop, outcomes.

use std::time::{Duration, Instant};

use ros2_client::{MessageTypeName, Node, Publisher, Subscription};
use serde::Serialize;

use super::link::{HeardCommands, Outbox, WallTimer};
use crate::control::link::{cycle_of_ns, cycle_start_ns, LinkFaultConfig, LinkFaults, VehicleLink};
use crate::ros::dds::{DdsContext, DdsError};
use crate::ros::msgs::{AccelerationCommand, EpisodeEvent, Header, RosMessage, Time, VehicleState};
use crate::ros::signals::ShutdownSignal;
use crate::ros::{qos, topics};
use crate::scenario::params::ACCEL_MAX_MPS2;
use crate::scenario::{Outcome, Route, Simulator, WorldParams};

/// How far ahead of its first cycle an episode's initial states are announced (ms): more
/// than a decision lead plus the way over DDS, less than the coordinator's 0.5 s tolerance
/// for stamps in the future.
const ANNOUNCE_AHEAD_MS: i64 = 150;

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct VehiclesConfig {
    /// Seed of the first episode; episode `k` uses `first_seed + k`.
    pub first_seed: u64,
    /// Number of episodes.
    pub episodes: u64,
    /// The world (noise gain `c1` etc.).
    pub world: WorldParams,
    /// Faults of the vehicles' state messages (none by default), drawn per episode seed.
    pub faults: LinkFaultConfig,
    /// Silence after which a vehicle brakes on its own.
    pub silence_brake_after: Duration,
    /// Longest wait for a coordinator at the start of an episode.
    pub match_timeout: Duration,
    /// Wait after matching before the clock starts (lets reliable matching settle).
    pub settle: Duration,
    /// Pause between episodes (the episode event has ended the scene by then).
    pub gap: Duration,
    /// Ticks a passed vehicle keeps publishing its final state.
    pub passed_ticks: u32,
    /// Stop publishing after this many steps of each episode (tests of a silent vehicle:
    /// `(slot, step)`).
    pub silence: Option<(usize, u32)>,
}

impl Default for VehiclesConfig {
    fn default() -> Self {
        Self {
            first_seed: 0,
            episodes: 1,
            world: WorldParams::default(),
            faults: LinkFaultConfig::default(),
            silence_brake_after: Duration::from_millis(300),
            match_timeout: Duration::from_secs(60),
            settle: Duration::from_millis(100),
            gap: Duration::from_millis(600),
            passed_ticks: 3,
            silence: None,
        }
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum VehiclesError {
    /// DDS setup or RustDDS threads died.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// A topic, reader or writer could not be created.
    #[error("cannot create {what}: {reason}")]
    Create {
        /// What.
        what: String,
        /// Why.
        reason: String,
    },
    /// No coordinator matched the vehicles in time.
    #[error("no coordinator matched the vehicles of episode {episode} within {timeout_s:.0} s")]
    NoCoordinator {
        /// Episode index.
        episode: u64,
        /// The timeout.
        timeout_s: f64,
    },
    /// A shutdown signal arrived.
    #[error("interrupted by signal {0}")]
    Interrupted(i32),
}

/// One episode's outcome, as printed and written to `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeResult {
    /// Episode index in the run.
    pub episode: u64,
    /// Scenario seed.
    pub seed: u64,
    /// `success`, `collision` or `timeout`.
    pub outcome: String,
    /// Steps until the end.
    pub length: u32,
    /// Episode return.
    pub reward: f64,
    /// Steps in which some vehicle in the scene had no command for its tick's cycle.
    pub deadline_misses: u32,
    /// State messages lost on the link (fault injection).
    pub states_lost: u32,
}

/// The vehicles after one step (for traces compared with the offline evaluation).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepTrace {
    /// Episode index.
    pub episode: u64,
    /// Seed.
    pub seed: u64,
    /// Steps taken (0 = initial state).
    pub step: u32,
    /// Arc length per slot (m).
    pub s_m: Vec<f64>,
    /// Speed per slot (m/s).
    pub speed_mps: Vec<f64>,
    /// Whether each slot is still in the scene.
    pub in_scene: Vec<bool>,
    /// Commands applied in the step leading here (m/s^2; empty for step 0).
    pub accel_mps2: Vec<f64>,
    /// Whether some vehicle missed its command in that step.
    pub missed: bool,
}

pub(super) fn create_err(what: impl Into<String>, e: impl std::fmt::Debug) -> VehiclesError {
    VehiclesError::Create {
        what: what.into(),
        reason: format!("{e:?}"),
    }
}

pub(super) fn msg_type<M: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(M::PACKAGE, M::NAME)
}

/// One simulated vehicle's DDS endpoints and what it last heard.
pub(super) struct SimVehicle {
    pub(super) id: String,
    state_topic_dds: String,
    cmd_topic_dds: String,
    pub(super) state_pub: Publisher<VehicleState>,
    pub(super) cmd_sub: Subscription<AccelerationCommand>,
    /// The command applied last (m/s^2).
    pub(super) last_cmd_mps2: f64,
    /// When a command last arrived.
    pub(super) last_heard: Instant,
    /// Whether any command arrived yet.
    pub(super) heard_any: bool,
    /// Commands heard, by the cycle they are for.
    pub(super) heard: HeardCommands,
    pub(super) passed_left: u32,
}

impl SimVehicle {
    /// Takes every command that arrived (non-finite ones are ignored).
    pub(super) fn take_commands(&mut self, now: Instant) {
        while let Ok(Some((cmd, _))) = self.cmd_sub.take() {
            if cmd.acceleration.is_finite() {
                self.heard.hear(cmd.cycle, cmd.acceleration);
                self.last_heard = now;
                self.heard_any = true;
            }
        }
    }

    /// At the vehicle's tick of `cycle`: the newest command heard for a cycle at most
    /// `cycle`, and whether it is that cycle's own (`false`: a deadline miss). Without one
    /// for `cycle` it keeps the last command, or brakes at 5 m/s^2 once it heard nothing for
    /// `silence_brake_after`.
    pub(super) fn command_for(
        &mut self,
        cycle: u64,
        now: Instant,
        silence_brake_after: Duration,
    ) -> (f64, bool) {
        self.take_commands(now);
        match self.heard.for_tick(cycle) {
            Some((c, a)) if c == cycle => {
                self.last_cmd_mps2 = a;
                (a, true)
            }
            other => {
                if let Some((_, a)) = other {
                    self.last_cmd_mps2 = a;
                }
                if now.duration_since(self.last_heard) > silence_brake_after {
                    (-ACCEL_MAX_MPS2, false)
                } else {
                    (self.last_cmd_mps2, false)
                }
            }
        }
    }
}

/// A state message of vehicle `v` stamped `stamp_ns` (ns since the epoch).
pub(super) fn state_msg(
    v: &SimVehicle,
    stamp_ns: i64,
    route: Route,
    s_m: f64,
    speed_mps: f64,
) -> VehicleState {
    let p = route.pose(s_m);
    VehicleState {
        header: Header::intersection(Time::from_nanos(stamp_ns)),
        vehicle_id: v.id.clone(),
        route: route.name().to_string(),
        x: p.x,
        y: p.y,
        speed: speed_mps,
    }
}

/// Publishes `msg` on `v`'s state topic (a failure is logged).
pub(super) fn publish(v: &SimVehicle, msg: VehicleState) {
    if let Err(e) = v.state_pub.publish(msg) {
        tracing::warn!(vehicle_id = %v.id, error = ?e, "state not published");
    }
}

/// Creates a vehicle's state publisher and command subscription.
pub(super) fn make_vehicle(node: &mut Node, id: String) -> Result<SimVehicle, VehiclesError> {
    let state_topic = topics::vehicle_state_topic(&id).map_err(|e| create_err("state topic", e))?;
    let cmd_topic = topics::accel_cmd_topic(&id).map_err(|e| create_err("command topic", e))?;
    let cname = topics::ros_name(&cmd_topic).map_err(|e| create_err(&cmd_topic, e))?;
    let ct = node
        .create_topic(
            &cname,
            msg_type::<AccelerationCommand>(),
            &qos::command_qos(),
        )
        .map_err(|e| create_err(&cmd_topic, e))?;
    // Commands for the next cycle can arrive before the vehicle's tick of this one (its
    // phase is late in the cycle): keep a few, so the tick still finds its own.
    let keep = qos::command_qos().history(ros2_client::qos::History::KeepLast { depth: 4 });
    let cmd_sub = node
        .create_subscription::<AccelerationCommand>(&ct, Some(keep))
        .map_err(|e| create_err(&cmd_topic, e))?;
    let sname = topics::ros_name(&state_topic).map_err(|e| create_err(&state_topic, e))?;
    let st = node
        .create_topic(
            &sname,
            msg_type::<VehicleState>(),
            &qos::state_publisher_qos(),
        )
        .map_err(|e| create_err(&state_topic, e))?;
    let state_pub = node
        .create_publisher::<VehicleState>(&st, None)
        .map_err(|e| create_err(&state_topic, e))?;
    Ok(SimVehicle {
        state_topic_dds: format!("{}{state_topic}", topics::DDS_TOPIC_PREFIX),
        cmd_topic_dds: format!("{}{cmd_topic}", topics::DDS_TOPIC_PREFIX),
        id,
        state_pub,
        cmd_sub,
        last_cmd_mps2: 0.0,
        last_heard: Instant::now(),
        heard_any: false,
        heard: HeardCommands::default(),
        passed_left: 0,
    })
}

/// Whether every vehicle's state topic has a remote reader and its command topic a remote writer.
fn all_matched<'a>(ctx: &DdsContext, mut vehicles: impl Iterator<Item = &'a SimVehicle>) -> bool {
    let dp = ctx.context.domain_participant();
    let readers = dp.discovered_readers();
    let writers = dp.discovered_writers();
    vehicles.all(|v| {
        readers
            .iter()
            .any(|r| r.subscription_topic_data.topic_name() == &v.state_topic_dds)
            && writers
                .iter()
                .any(|w| w.publication_topic_data.topic_name == v.cmd_topic_dds)
    })
}

pub(super) fn check_signal(shutdown: &ShutdownSignal) -> Result<(), VehiclesError> {
    match shutdown.received() {
        Some(sig) => Err(VehiclesError::Interrupted(sig)),
        None => Ok(()),
    }
}

/// Runs all episodes; calls `on_episode` after each and `on_step` after every step.
pub fn run_episodes(
    ctx: &DdsContext,
    config: &VehiclesConfig,
    shutdown: &ShutdownSignal,
    on_episode: &mut dyn FnMut(&EpisodeResult),
    on_step: &mut dyn FnMut(&StepTrace),
) -> Result<Vec<EpisodeResult>, VehiclesError> {
    let mut node = ctx.create_node("/crossway", "vehicles")?;
    let ename =
        topics::ros_name(topics::EPISODE_TOPIC).map_err(|e| create_err("episode topic", e))?;
    let et = node
        .create_topic(&ename, msg_type::<EpisodeEvent>(), &qos::episode_qos())
        .map_err(|e| create_err("episode topic", e))?;
    let episode_pub = node
        .create_publisher::<EpisodeEvent>(&et, None)
        .map_err(|e| create_err("episode publisher", e))?;
    let mut results = Vec::new();
    let mut sim = Simulator::new(config.world);
    for index in 0..config.episodes {
        let seed = config.first_seed + index;
        sim.reset_seed(seed);
        let (result, vehicles) =
            run_one(ctx, &mut node, config, shutdown, &mut sim, index, on_step)?;
        let event = EpisodeEvent {
            header: Header::intersection(Time::now()),
            episode_index: index,
            seed,
            outcome: result.outcome.clone(),
            length_steps: result.length,
            reward: result.reward,
            deadline_misses: result.deadline_misses,
        };
        if let Err(e) = episode_pub.publish(event) {
            tracing::warn!(error = ?e, "episode event not published");
        }
        // The event reaches the coordinator before the vehicles' topics go away, so it ends
        // their scene at a decision a replay reproduces (not at a discovery poll).
        std::thread::sleep(Duration::from_millis(50));
        drop(vehicles);
        on_episode(&result);
        results.push(result);
        ctx.check_alive()?;
        if shutdown.wait_timeout(config.gap).is_some() && index + 1 < config.episodes {
            check_signal(shutdown)?;
        }
    }
    // Give the reliable episode event time to leave before the participant goes.
    std::thread::sleep(Duration::from_millis(200));
    Ok(results)
}

/// A vehicle of the episode: its DDS endpoints, its link and what it does this cycle.
struct Clocked {
    dds: SimVehicle,
    link: VehicleLink,
    /// The tick whose state message was already sent (a passing vehicle's announcement).
    announced_tick: Option<u64>,
}

/// Runs one episode; returns its result and its vehicles (whose topics go when dropped).
fn run_one(
    ctx: &DdsContext,
    node: &mut Node,
    config: &VehiclesConfig,
    shutdown: &ShutdownSignal,
    sim: &mut Simulator,
    index: u64,
    on_step: &mut dyn FnMut(&StepTrace),
) -> Result<(EpisodeResult, Vec<SimVehicle>), VehiclesError> {
    let seed = sim.seed();
    let pid = std::process::id();
    let faults = LinkFaults::new(config.faults, seed).map_err(|e| create_err("link faults", e))?;
    let mut vehicles = Vec::with_capacity(sim.vehicles().len());
    for v in sim.vehicles() {
        vehicles.push(Clocked {
            dds: make_vehicle(node, format!("p{pid}e{index}v{}", v.slot))?,
            link: faults.vehicle(v.slot),
            announced_tick: None,
        });
    }
    let wait_start = Instant::now();
    while !all_matched(ctx, vehicles.iter().map(|v| &v.dds)) {
        check_signal(shutdown)?;
        if wait_start.elapsed() > config.match_timeout {
            return Err(VehiclesError::NoCoordinator {
                episode: index,
                timeout_s: config.match_timeout.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let matched_after = wait_start.elapsed();
    std::thread::sleep(config.settle);

    // The episode's cycle 0 is grid cycle `c0`; the initial states are announced now,
    // stamped for it (the state from which each vehicle applies c0's command).
    let timer = WallTimer::start();
    let now_ns = timer.wall_ns();
    let c0 = cycle_of_ns(now_ns + ANNOUNCE_AHEAD_MS * 1_000_000).map_or(0, |c| c + 1);
    for (v, sv) in vehicles.iter().zip(sim.vehicles()) {
        publish(
            &v.dds,
            state_msg(&v.dds, cycle_start_ns(c0), sv.route, sv.s_m, sv.speed_mps),
        );
    }
    tracing::info!(
        episode = index,
        seed,
        matched_after_s = matched_after.as_secs_f64(),
        first_cycle = c0,
        "vehicles matched with a coordinator; initial states announced, episode clock starts"
    );

    let n = vehicles.len();
    let start = timer.instant_of(cycle_start_ns(c0));
    for v in &mut vehicles {
        v.dds.last_heard = start;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (vehicles[i].link.phase_us(), i));
    let mut trace = StepTrace {
        episode: index,
        seed,
        step: 0,
        s_m: sim.vehicles().iter().map(|v| v.s_m).collect(),
        speed_mps: sim.vehicles().iter().map(|v| v.speed_mps).collect(),
        in_scene: sim.vehicles().iter().map(|v| v.in_scene).collect(),
        accel_mps2: Vec::new(),
        missed: false,
    };
    on_step(&trace);
    let mut outbox: Outbox<usize> = Outbox::default();
    let mut accel = vec![0.0; n];
    let mut reward = 0.0;
    let mut misses = 0u32;
    let mut lost = 0u32;
    let mut k: u64 = 0;
    let outcome = loop {
        let cycle = c0 + k;
        let mut missed = false;
        // Every vehicle's tick of this cycle, in phase order; delayed messages in between.
        for &i in &order {
            let tick_ns = WallTimer::tick_ns(cycle, vehicles[i].link.phase_us());
            let tick_at = timer.instant_of(tick_ns);
            send_until(&mut outbox, &vehicles, tick_at, shutdown)?;
            let sv = sim.vehicles()[i];
            let v = &mut vehicles[i];
            let silent = config
                .silence
                .is_some_and(|(slot, from)| slot == sv.slot && k >= u64::from(from));
            // In the scene: its state (the initial one was announced). Passed: its final
            // state, for `passed_ticks` ticks counting the announcement.
            let publish_now = if sv.in_scene {
                k > 0
            } else if v.announced_tick == Some(k) || v.dds.passed_left == 0 {
                false
            } else {
                v.dds.passed_left -= 1;
                true
            };
            if publish_now && !silent {
                let msg = state_msg(&v.dds, tick_ns, sv.route, sv.s_m, sv.speed_mps);
                if !outbox.post(&mut v.link, k, tick_at, i, msg) {
                    lost += 1;
                }
            }
            accel[i] = if sv.in_scene {
                let (a, on_time) =
                    v.dds
                        .command_for(cycle, Instant::now(), config.silence_brake_after);
                missed |= !on_time;
                a
            } else {
                0.0
            };
        }
        misses += u32::from(missed);
        let report = sim.step(&accel);
        reward += report.reward;
        // A vehicle that passed says so at once: its state message of the next tick, sent
        // now (it knows it left), then its final state for a few more ticks.
        let now = Instant::now();
        for (i, v) in vehicles.iter_mut().enumerate() {
            if report.passed_mask & (1 << i) != 0 {
                let sv = sim.vehicles()[i];
                v.dds.passed_left = config.passed_ticks.saturating_sub(1);
                v.announced_tick = Some(k + 1);
                let msg = state_msg(&v.dds, timer.wall_ns(), sv.route, sv.s_m, sv.speed_mps);
                if !outbox.post(&mut v.link, k + 1, now, i, msg) {
                    lost += 1;
                }
            }
        }
        k += 1;
        trace.step = u32::try_from(k).unwrap_or(u32::MAX);
        trace.s_m.clear();
        trace.s_m.extend(sim.vehicles().iter().map(|v| v.s_m));
        trace.speed_mps.clear();
        trace
            .speed_mps
            .extend(sim.vehicles().iter().map(|v| v.speed_mps));
        trace.in_scene.clear();
        trace
            .in_scene
            .extend(sim.vehicles().iter().map(|v| v.in_scene));
        trace.accel_mps2.clone_from(&accel);
        trace.missed = missed;
        on_step(&trace);
        if let Some(o) = report.outcome {
            break o;
        }
    };
    // The last passers' announcements (due within their delay) before the episode event.
    if outcome == Outcome::Success {
        while let Some(at) = outbox.next_at() {
            send_until(&mut outbox, &vehicles, at, shutdown)?;
        }
    }
    outbox.clear();
    let result = EpisodeResult {
        episode: index,
        seed,
        outcome: outcome.name().to_string(),
        length: sim.steps(),
        reward,
        deadline_misses: misses,
        states_lost: lost,
    };
    Ok((result, vehicles.into_iter().map(|v| v.dds).collect()))
}

/// Sends `outbox`'s messages due before `until`.
fn send_until(
    outbox: &mut Outbox<usize>,
    vehicles: &[Clocked],
    until: Instant,
    shutdown: &ShutdownSignal,
) -> Result<(), VehiclesError> {
    super::link::send_until(outbox, until, shutdown, |i, msg| {
        publish(&vehicles[i].dds, msg);
    })
}

//! One run of the simulated vehicles: endpoints, matching, the lock-step loop, outcomes.

use std::time::{Duration, Instant};

use ros2_client::{MessageTypeName, Node, Publisher, Subscription};
use serde::Serialize;

use crate::ros::dds::{DdsContext, DdsError};
use crate::ros::msgs::{AccelerationCommand, EpisodeEvent, Header, RosMessage, Time, VehicleState};
use crate::ros::signals::ShutdownSignal;
use crate::ros::{qos, topics};
use crate::scenario::params::ACCEL_MAX_MPS2;
use crate::scenario::{Outcome, Simulator, WorldParams};

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct VehiclesConfig {
    /// Seed of the first episode; episode `k` uses `first_seed + k`.
    pub first_seed: u64,
    /// Number of episodes.
    pub episodes: u64,
    /// The world (noise gain `c1` etc.).
    pub world: WorldParams,
    /// Tick period (0.1 s in real time).
    pub period: Duration,
    /// Silence after which a vehicle brakes on its own.
    pub silence_brake_after: Duration,
    /// Longest wait for a coordinator at the start of an episode.
    pub match_timeout: Duration,
    /// Wait after matching before the clock starts (lets reliable matching settle).
    pub settle: Duration,
    /// Pause between episodes (longer than the coordinator's 0.3 s staleness).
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
            period: Duration::from_millis(100),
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
    /// Steps in which some vehicle had no command for its state.
    pub deadline_misses: u32,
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
    pub(super) last_cmd_mps2: f64,
    pub(super) last_heard: Instant,
    pub(super) passed_left: u32,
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
    let cmd_sub = node
        .create_subscription::<AccelerationCommand>(&ct, None)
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
        passed_left: 0,
    })
}

/// Whether every vehicle's state topic has a remote reader and its command topic a remote writer.
fn all_matched(ctx: &DdsContext, vehicles: &[SimVehicle]) -> bool {
    let dp = ctx.context.domain_participant();
    let readers = dp.discovered_readers();
    let writers = dp.discovered_writers();
    vehicles.iter().all(|v| {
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
        let result = run_one(ctx, &mut node, config, shutdown, &mut sim, index, on_step)?;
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

fn run_one(
    ctx: &DdsContext,
    node: &mut Node,
    config: &VehiclesConfig,
    shutdown: &ShutdownSignal,
    sim: &mut Simulator,
    index: u64,
    on_step: &mut dyn FnMut(&StepTrace),
) -> Result<EpisodeResult, VehiclesError> {
    let seed = sim.seed();
    let pid = std::process::id();
    let mut vehicles = Vec::with_capacity(sim.vehicles().len());
    for v in sim.vehicles() {
        vehicles.push(make_vehicle(node, format!("p{pid}e{index}v{}", v.slot))?);
    }
    let wait_start = Instant::now();
    while !all_matched(ctx, &vehicles) {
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
    tracing::info!(
        episode = index,
        seed,
        matched_after_s = matched_after.as_secs_f64(),
        "vehicles matched with a coordinator; episode clock starts"
    );

    let n = vehicles.len();
    let t0 = Instant::now();
    for v in &mut vehicles {
        v.last_heard = t0;
    }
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
    let mut got: Vec<Option<f64>> = vec![None; n];
    let mut accel = vec![0.0; n];
    let mut reward = 0.0;
    let mut misses = 0u32;
    let mut k: u32 = 0;
    let outcome = loop {
        check_signal(shutdown)?;
        let tick_at = t0 + config.period * k;
        let now = Instant::now();
        if tick_at > now {
            std::thread::sleep(tick_at - now);
        }
        let stamp = Time::now();
        let silent = config
            .silence
            .filter(|&(_, from)| k >= from)
            .map(|(slot, _)| slot);
        // Passed vehicles first, so the coordinator drops them before deciding.
        for pass in [true, false] {
            for (i, sv) in sim.vehicles().iter().enumerate() {
                let v = &mut vehicles[i];
                let publish = if pass {
                    !sv.in_scene && v.passed_left > 0
                } else {
                    sv.in_scene
                };
                if !publish || silent == Some(sv.slot) {
                    continue;
                }
                if pass {
                    v.passed_left -= 1;
                }
                let p = sv.route.pose(sv.s_m);
                let msg = VehicleState {
                    header: Header::intersection(stamp),
                    vehicle_id: v.id.clone(),
                    route: sv.route.name().to_string(),
                    x: p.x,
                    y: p.y,
                    speed: sv.speed_mps,
                };
                if let Err(e) = v.state_pub.publish(msg) {
                    tracing::warn!(vehicle_id = %v.id, error = ?e, "state not published");
                }
            }
        }
        got.iter_mut().for_each(|g| *g = None);
        let deadline = tick_at + config.period;
        loop {
            let now = Instant::now();
            for (i, v) in vehicles.iter_mut().enumerate() {
                while let Ok(Some((cmd, _))) = v.cmd_sub.take() {
                    if !cmd.acceleration.is_finite() {
                        continue;
                    }
                    v.last_cmd_mps2 = cmd.acceleration;
                    v.last_heard = now;
                    if cmd.state_stamp == stamp {
                        got[i] = Some(cmd.acceleration);
                    }
                }
            }
            let waiting = sim
                .vehicles()
                .iter()
                .zip(&got)
                .any(|(sv, g)| sv.in_scene && g.is_none());
            if !waiting || now >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let now = Instant::now();
        let mut missed = false;
        for (i, sv) in sim.vehicles().iter().enumerate() {
            if !sv.in_scene {
                accel[i] = 0.0;
                continue;
            }
            accel[i] = match got[i] {
                Some(a) => a,
                None => {
                    missed = true;
                    let v = &vehicles[i];
                    if now.duration_since(v.last_heard) > config.silence_brake_after {
                        -ACCEL_MAX_MPS2
                    } else {
                        v.last_cmd_mps2
                    }
                }
            };
        }
        misses += u32::from(missed);
        let report = sim.step(&accel);
        reward += report.reward;
        for (i, v) in vehicles.iter_mut().enumerate() {
            if report.passed_mask & (1 << i) != 0 {
                v.passed_left = config.passed_ticks;
            }
        }
        k += 1;
        trace.step = k;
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
    // Tell the coordinator about the last passers before the topics go away.
    if outcome == Outcome::Success {
        let stamp = Time::now();
        for (i, sv) in sim.vehicles().iter().enumerate() {
            let v = &vehicles[i];
            if v.passed_left > 0 {
                let p = sv.route.pose(sv.s_m);
                let _ = v.state_pub.publish(VehicleState {
                    header: Header::intersection(stamp),
                    vehicle_id: v.id.clone(),
                    route: sv.route.name().to_string(),
                    x: p.x,
                    y: p.y,
                    speed: sv.speed_mps,
                });
            }
        }
    }
    Ok(EpisodeResult {
        episode: index,
        seed,
        outcome: outcome.name().to_string(),
        length: sim.steps(),
        reward,
        deadline_misses: misses,
    })
}

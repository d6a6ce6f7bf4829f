//! Open traffic over DDS (`crossway vehicles --traffic`): the open-traffic simulator
//! ([`TrafficSim`]) stepped in real time, every vehicle on its road a DDS vehicle of its own.
//!
//! The same arrivals and per-vehicle noise as `crossway traffic` for the run's seed: the
//! simulator is the offline one, only the commands come from a coordinator over DDS. Each
//! arrival that enters the road gets a new vehicle id (`p<pid>t<arrival index>`), a state
//! publisher and a command subscription; once it has passed (or collided) it publishes a
//! final state past the box exit for a few ticks and its writer and reader are deleted.
//!
//! Per tick: every road vehicle publishes its state stamped with the tick's time, then waits
//! until the tick's deadline for a command on that stamp. A vehicle that never heard a
//! command (the coordinator has not discovered it yet) holds its speed for at most
//! [`TrafficVehiclesConfig::hold_steps`] (1 s), then brakes at 5 m/s^2 on its own; once it
//! heard one it behaves as in the episode mode (last command on a miss, braking after 0.3 s of
//! silence). The ticks each vehicle waited for its first command are its discovery cost.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use ros2_client::Node;
use serde::Serialize;

use super::episode::{check_signal, make_vehicle, SimVehicle, VehiclesError};
use crate::eval::stats::nearest_rank;
use crate::eval::traffic::{TrafficFigures, TrafficRun};
use crate::ros::dds::DdsContext;
use crate::ros::msgs::{Header, Time, VehicleState};
use crate::ros::signals::ShutdownSignal;
use crate::ros::topics;
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};
use crate::scenario::traffic::{RoadVehicle, TrafficConfig, TrafficLog, TrafficSim};
use crate::scenario::Route;

/// Settings of an open-traffic run over DDS.
#[derive(Debug, Clone)]
pub struct TrafficVehiclesConfig {
    /// The run (demand, seed, noise, warm-up, window, drain): as `crossway traffic`'s.
    pub traffic: TrafficConfig,
    /// Tick period (0.1 s in real time).
    pub period: Duration,
    /// Steps a new vehicle holds its speed waiting for its first command before it brakes.
    pub hold_steps: u64,
    /// Silence after which a vehicle that was commanded brakes on its own.
    pub silence_brake_after: Duration,
    /// Longest wait for a coordinator before the run starts.
    pub match_timeout: Duration,
    /// Ticks a passed vehicle keeps publishing its final state before its writer goes.
    pub passed_ticks: u32,
}

impl TrafficVehiclesConfig {
    /// Real-time defaults for a run.
    pub fn new(traffic: TrafficConfig) -> Self {
        Self {
            traffic,
            period: Duration::from_millis(100),
            hold_steps: 10,
            silence_brake_after: Duration::from_millis(300),
            match_timeout: Duration::from_secs(60),
            passed_ticks: 3,
        }
    }
}

/// Ticks new vehicles waited for their first command (discovery by the coordinator).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DiscoveryCycles {
    /// Vehicles that got a first command.
    pub vehicles: usize,
    /// Vehicles that left the road without ever being commanded.
    pub never_commanded: usize,
    /// Mean ticks before the first command (0: commanded on its first state).
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
    /// Vehicles that braked on their own after holding for the hold time.
    pub braked_unheard: usize,
}

/// What a run over DDS measured.
#[derive(Debug, Clone, Serialize)]
pub struct TrafficVehiclesResult {
    /// The run's figures, as `crossway traffic` makes them (compute times are the
    /// coordinator's and not known here: zero).
    pub figures: TrafficFigures,
    /// The discovery cost of new vehicles.
    pub discovery: DiscoveryCycles,
    /// Ticks in which some commanded vehicle had no command for its state.
    pub deadline_misses: u64,
    /// Most DDS vehicles alive at once (road vehicles plus those announcing they left).
    pub most_vehicles_alive: usize,
    /// The simulator's records.
    #[serde(skip)]
    pub log: TrafficLog,
}

/// One road vehicle over DDS.
struct Live {
    dds: SimVehicle,
    entered_step: u64,
    first_cmd_step: Option<u64>,
    braked_unheard: bool,
    /// Final state announced after passing: route, arc length, speed.
    leaving: Option<(Route, f64, f64)>,
}

/// Waits until a coordinator's status writer is discovered.
fn wait_for_coordinator(
    ctx: &DdsContext,
    config: &TrafficVehiclesConfig,
    shutdown: &ShutdownSignal,
) -> Result<(), VehiclesError> {
    let status = format!("{}{}", topics::DDS_TOPIC_PREFIX, topics::STATUS_TOPIC);
    let start = Instant::now();
    loop {
        check_signal(shutdown)?;
        let found = ctx
            .context
            .domain_participant()
            .discovered_writers()
            .iter()
            .any(|w| w.publication_topic_data.topic_name == status);
        if found {
            return Ok(());
        }
        if start.elapsed() > config.match_timeout {
            return Err(VehiclesError::NoCoordinator {
                episode: 0,
                timeout_s: config.match_timeout.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn publish_state(v: &SimVehicle, stamp: Time, route: Route, s_m: f64, speed_mps: f64) {
    let p = route.pose(s_m);
    let msg = VehicleState {
        header: Header::intersection(stamp),
        vehicle_id: v.id.clone(),
        route: route.name().to_string(),
        x: p.x,
        y: p.y,
        speed: speed_mps,
    };
    if let Err(e) = v.state_pub.publish(msg) {
        tracing::warn!(vehicle_id = %v.id, error = ?e, "state not published");
    }
}

/// Runs the open traffic of `config` against a coordinator over DDS; `on_step` is called
/// after every step with the step index and the vehicles on the road.
pub fn run_traffic_vehicles(
    ctx: &DdsContext,
    config: &TrafficVehiclesConfig,
    shutdown: &ShutdownSignal,
    on_step: &mut dyn FnMut(u64, &[RoadVehicle]),
) -> Result<TrafficVehiclesResult, VehiclesError> {
    let mut node: Node = ctx.create_node("/crossway", "traffic_vehicles")?;
    wait_for_coordinator(ctx, config, shutdown)?;
    tracing::info!("coordinator found; open traffic starts");
    let pid = std::process::id();
    let mut sim = TrafficSim::new(config.traffic);
    let mut live: BTreeMap<usize, Live> = BTreeMap::new();
    let mut waited: Vec<f64> = Vec::new();
    let mut never = 0usize;
    let mut braked = 0usize;
    let mut misses = 0u64;
    let mut most_alive = 0usize;
    let mut accel: Vec<f64> = Vec::new();
    let mut got: Vec<Option<f64>> = Vec::new();
    let mut before: Vec<RoadVehicle> = Vec::new();
    let t0 = Instant::now();
    let mut tick: u32 = 0;
    while !sim.finished() {
        check_signal(shutdown)?;
        let step = sim.step_index();
        let tick_at = t0 + config.period * tick;
        let now = Instant::now();
        if tick_at > now {
            std::thread::sleep(tick_at - now);
        }
        for rv in sim.vehicles() {
            if let std::collections::btree_map::Entry::Vacant(e) = live.entry(rv.key) {
                let mut dds = make_vehicle(&mut node, format!("p{pid}t{}", rv.key))?;
                dds.last_heard = Instant::now();
                e.insert(Live {
                    dds,
                    entered_step: step,
                    first_cmd_step: None,
                    braked_unheard: false,
                    leaving: None,
                });
            }
        }
        most_alive = most_alive.max(live.len());
        let stamp = Time::now();
        // Leaving vehicles first, so the coordinator drops them before deciding.
        for v in live.values_mut() {
            if let Some((route, s_m, speed)) = v.leaving {
                publish_state(&v.dds, stamp, route, s_m, speed);
                v.dds.passed_left = v.dds.passed_left.saturating_sub(1);
            }
        }
        for rv in sim.vehicles() {
            if let Some(v) = live.get(&rv.key) {
                publish_state(&v.dds, stamp, rv.route, rv.s_m, rv.speed_mps);
            }
        }
        let n = sim.vehicles().len();
        got.clear();
        got.resize(n, None);
        let deadline = tick_at + config.period;
        loop {
            let now = Instant::now();
            for (i, rv) in sim.vehicles().iter().enumerate() {
                let Some(v) = live.get_mut(&rv.key) else {
                    continue;
                };
                while let Ok(Some((cmd, _))) = v.dds.cmd_sub.take() {
                    if !cmd.acceleration.is_finite() {
                        continue;
                    }
                    v.dds.last_cmd_mps2 = cmd.acceleration;
                    v.dds.last_heard = now;
                    if cmd.state_stamp == stamp {
                        got[i] = Some(cmd.acceleration);
                    }
                }
            }
            if got.iter().all(Option::is_some) || now >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let now = Instant::now();
        accel.clear();
        let mut missed = false;
        for (i, rv) in sim.vehicles().iter().enumerate() {
            let Some(v) = live.get_mut(&rv.key) else {
                accel.push(-ACCEL_MAX_MPS2);
                continue;
            };
            let a = match (got[i], v.first_cmd_step) {
                (Some(a), first) => {
                    if first.is_none() {
                        v.first_cmd_step = Some(step);
                    }
                    a
                }
                (None, None) => {
                    if step - v.entered_step < config.hold_steps {
                        0.0
                    } else {
                        v.braked_unheard = true;
                        -ACCEL_MAX_MPS2
                    }
                }
                (None, Some(_)) => {
                    missed = true;
                    if now.duration_since(v.dds.last_heard) > config.silence_brake_after {
                        -ACCEL_MAX_MPS2
                    } else {
                        v.dds.last_cmd_mps2
                    }
                }
            };
            accel.push(a);
        }
        misses += u64::from(missed);
        before.clear();
        before.extend_from_slice(sim.vehicles());
        let events = sim.step(&accel);
        let dt_s = DT_S;
        for key in events.passed.iter().chain(&events.collided) {
            let Some(v) = live.get_mut(key) else {
                continue;
            };
            if let Some(rv) = before.iter().find(|b| b.key == *key) {
                let s_m = (rv.s_m + rv.speed_mps * dt_s).max(rv.route.passed_s_m());
                v.leaving = Some((rv.route, s_m, rv.speed_mps));
                v.dds.passed_left = config.passed_ticks;
            }
            match v.first_cmd_step {
                Some(first) => waited.push((first - v.entered_step) as f64),
                None => never += 1,
            }
            braked += usize::from(v.braked_unheard);
        }
        // Writers of vehicles that announced their leaving are deleted (dropped).
        live.retain(|_, v| v.leaving.is_none() || v.dds.passed_left > 0);
        on_step(step, sim.vehicles());
        tick += 1;
        if tick.is_multiple_of(600) {
            ctx.check_alive()?;
        }
    }
    // Last announcements before the participant goes.
    let stamp = Time::now();
    for v in live.values() {
        if let Some((route, s_m, speed)) = v.leaving {
            publish_state(&v.dds, stamp, route, s_m, speed);
        }
    }
    std::thread::sleep(Duration::from_millis(200));
    waited.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if waited.is_empty() {
            0.0
        } else {
            nearest_rank(&waited, p)
        }
    };
    let discovery = DiscoveryCycles {
        vehicles: waited.len(),
        never_commanded: never,
        mean: if waited.is_empty() {
            0.0
        } else {
            waited.iter().sum::<f64>() / waited.len() as f64
        },
        p50: q(0.5),
        p95: q(0.95),
        max: waited.last().copied().unwrap_or(0.0),
        braked_unheard: braked,
    };
    let log = sim.into_log();
    let run = TrafficRun {
        controller: "coordinator over DDS".to_string(),
        log: log.clone(),
        compute_s: Vec::new(),
        scene_sizes: Vec::new(),
        failed_cycles: 0,
        first_failure: None,
        wall_s: t0.elapsed().as_secs_f64(),
        trajectories: Vec::new(),
    };
    Ok(TrafficVehiclesResult {
        figures: TrafficFigures::of_run(&run),
        discovery,
        deadline_misses: misses,
        most_vehicles_alive: most_alive,
        log,
    })
}

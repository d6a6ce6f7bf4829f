//! Open traffic over DDS (`crossway vehicles --traffic`): the open-traffic simulator
//! ([`TrafficSim`]) stepped in real time, every vehicle on its road a DDS vehicle of its own.
//!
//! The same arrivals and per-vehicle noise as `crossway traffic` for the run's seed: the
//! simulator is the offline one, only the commands come from a coordinator over DDS. Each
//! arrival that enters the road gets a new vehicle id (`p<pid>t<arrival index>`), a state
//! publisher and a command subscription; once it has passed (or collided) it publishes a
//! final state past the box exit for a few ticks and its writer and reader are deleted.
//!
//! Step `k` is cycle `c0 + k` of the wall-clock grid. Each road vehicle ticks at its phase
//! of the cycle (all at the cycle's start unless `--unsynchronised`): it publishes its state
//! through the fault model and applies the newest command heard for a cycle at most its
//! own; once every vehicle ticked, the simulator steps. A vehicle that never heard a
//! command (the coordinator has not discovered it yet) holds its speed for at most
//! [`TrafficVehiclesConfig::hold_steps`] (1 s), then brakes at 5 m/s^2 on its own; once it
//! heard one it behaves as in the episode mode (last command on a miss, braking after 0.3 s
//! of silence). The ticks each vehicle waited for its first command are its discovery cost.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use ros2_client::Node;
use serde::Serialize;

use super::episode::{
    check_signal, create_err, make_vehicle, publish, state_msg, SimVehicle, VehiclesError,
};
use super::link::{Outbox, WallTimer};

use crate::control::link::{cycle_of_ns, LinkFaultConfig, LinkFaults, VehicleLink};
use crate::eval::stats::nearest_rank;
use crate::eval::traffic::{TrafficFigures, TrafficRun};
use crate::ros::dds::DdsContext;
use crate::ros::msgs::Time;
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
    /// Faults of the vehicles' state messages (none by default), drawn from the run seed
    /// per arrival.
    pub faults: LinkFaultConfig,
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
            faults: LinkFaultConfig::default(),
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
    /// Ticks in which some commanded vehicle had no command for its tick's cycle.
    pub deadline_misses: u64,
    /// State messages lost on the link (fault injection).
    pub states_lost: u64,
    /// Most DDS vehicles alive at once (road vehicles plus those announcing they left).
    pub most_vehicles_alive: usize,
    /// The simulator's records.
    #[serde(skip)]
    pub log: TrafficLog,
}

/// One road vehicle over DDS.
struct Live {
    dds: SimVehicle,
    link: VehicleLink,
    /// The tick whose state message was already sent (the announcement of leaving).
    announced_tick: Option<u64>,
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
    let faults = LinkFaults::new(config.faults, config.traffic.seed)
        .map_err(|e| create_err("link faults", e))?;
    let mut sim = TrafficSim::new(config.traffic);
    let mut live: BTreeMap<usize, Live> = BTreeMap::new();
    let mut waited: Vec<f64> = Vec::new();
    let mut never = 0usize;
    let mut braked = 0usize;
    let mut misses = 0u64;
    let mut lost = 0u64;
    let mut most_alive = 0usize;
    let mut accel: Vec<f64> = Vec::new();
    let mut chosen: BTreeMap<usize, f64> = BTreeMap::new();
    let mut before: Vec<RoadVehicle> = Vec::new();
    let mut outbox: Outbox<usize> = Outbox::default();
    let mut order: Vec<(u64, usize)> = Vec::new();
    let timer = WallTimer::start();
    let c0 = cycle_of_ns(timer.wall_ns()).map_or(0, |c| c + 2);
    let t0 = timer.instant_of(crate::control::link::cycle_start_ns(c0));
    while !sim.finished() {
        let step = sim.step_index();
        let cycle = c0 + step;
        send_until(
            &mut outbox,
            &live,
            timer.instant_of(WallTimer::tick_ns(cycle, 0)),
            shutdown,
        )?;
        for rv in sim.vehicles() {
            if let std::collections::btree_map::Entry::Vacant(e) = live.entry(rv.key) {
                let mut dds = make_vehicle(&mut node, format!("p{pid}t{}", rv.key))?;
                dds.last_heard = Instant::now();
                e.insert(Live {
                    dds,
                    link: faults.vehicle(rv.key),
                    announced_tick: None,
                    entered_step: step,
                    first_cmd_step: None,
                    braked_unheard: false,
                    leaving: None,
                });
            }
        }
        most_alive = most_alive.max(live.len());
        order.clear();
        order.extend(live.iter().map(|(&key, v)| (v.link.phase_us(), key)));
        order.sort_unstable();
        chosen.clear();
        let mut missed = false;
        for &(phase_us, key) in &order {
            let tick_ns = WallTimer::tick_ns(cycle, phase_us);
            let tick_at = timer.instant_of(tick_ns);
            send_until(&mut outbox, &live, tick_at, shutdown)?;
            let Some(v) = live.get_mut(&key) else {
                continue;
            };
            if let Some((route, s_m, speed)) = v.leaving {
                // Its final state, for `passed_ticks` ticks counting the announcement.
                if v.announced_tick != Some(step) && v.dds.passed_left > 0 {
                    v.dds.passed_left -= 1;
                    let msg = state_msg(&v.dds, tick_ns, route, s_m, speed);
                    lost += u64::from(!outbox.post(&mut v.link, step, tick_at, key, msg));
                }
                continue;
            }
            let Some(rv) = sim.vehicles().iter().find(|r| r.key == key) else {
                continue;
            };
            let msg = state_msg(&v.dds, tick_ns, rv.route, rv.s_m, rv.speed_mps);
            lost += u64::from(!outbox.post(&mut v.link, step, tick_at, key, msg));
            let now = Instant::now();
            v.dds.take_commands(now);
            let a = if v.dds.heard_any {
                let (a, on_time) = v.dds.command_for(cycle, now, config.silence_brake_after);
                if on_time && v.first_cmd_step.is_none() {
                    v.first_cmd_step = Some(step);
                }
                missed |= !on_time && v.first_cmd_step.is_some();
                a
            } else if step - v.entered_step < config.hold_steps {
                0.0
            } else {
                v.braked_unheard = true;
                -ACCEL_MAX_MPS2
            };
            chosen.insert(key, a);
        }
        misses += u64::from(missed);
        accel.clear();
        accel.extend(
            sim.vehicles()
                .iter()
                .map(|rv| chosen.get(&rv.key).copied().unwrap_or(-ACCEL_MAX_MPS2)),
        );
        before.clear();
        before.extend_from_slice(sim.vehicles());
        let events = sim.step(&accel);
        let dt_s = DT_S;
        let now = Instant::now();
        for key in events.passed.iter().chain(&events.collided) {
            let Some(v) = live.get_mut(key) else {
                continue;
            };
            if let Some(rv) = before.iter().find(|b| b.key == *key) {
                // It says so at once: its state message of the next tick, sent now.
                let s_m = (rv.s_m + rv.speed_mps * dt_s).max(rv.route.passed_s_m());
                v.leaving = Some((rv.route, s_m, rv.speed_mps));
                v.dds.passed_left = config.passed_ticks.saturating_sub(1);
                v.announced_tick = Some(step + 1);
                let msg = state_msg(&v.dds, timer.wall_ns(), rv.route, s_m, rv.speed_mps);
                lost += u64::from(!outbox.post(&mut v.link, step + 1, now, *key, msg));
            }
            match v.first_cmd_step {
                Some(first) => waited.push((first - v.entered_step) as f64),
                None => never += 1,
            }
            braked += usize::from(v.braked_unheard);
        }
        // Writers of vehicles that announced their leaving are deleted (dropped).
        live.retain(|&key, v| v.leaving.is_none() || v.dds.passed_left > 0 || outbox.holds(key));
        on_step(step, sim.vehicles());
        if (step + 1).is_multiple_of(600) {
            ctx.check_alive()?;
        }
    }
    // Last announcements before the participant goes.
    while let Some(at) = outbox.next_at() {
        send_until(&mut outbox, &live, at, shutdown)?;
    }
    let stamp = Time::now().as_nanos();
    for v in live.values() {
        if let Some((route, s_m, speed)) = v.leaving {
            publish(&v.dds, state_msg(&v.dds, stamp, route, s_m, speed));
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
        states_lost: lost,
        most_vehicles_alive: most_alive,
        log,
    })
}

/// Sends `outbox`'s messages due before `until` for the vehicles still alive.
fn send_until(
    outbox: &mut Outbox<usize>,
    live: &BTreeMap<usize, Live>,
    until: Instant,
    shutdown: &ShutdownSignal,
) -> Result<(), VehiclesError> {
    super::link::send_until(outbox, until, shutdown, |key, msg| {
        if let Some(v) = live.get(&key) {
            publish(&v.dds, msg);
        }
    })
}

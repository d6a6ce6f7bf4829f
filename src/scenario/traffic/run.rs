//! The open-traffic simulator: arrivals into entry queues, insertion, the shared noisy
//! dynamics and collision test of [`crate::scenario::sim`], collisions removed, passes,
//! stops, deadlock detection and the run's phases.

use super::config::TrafficConfig;
use super::demand::{entrance_index, Arrival, ArrivalStream};
use super::queue::{entry_speed_mps, EntryQueues, LastVehicle};
use super::record::{CollidedVehicle, CollisionEvent, Deadlock, TrafficLog, VehicleRecord};
use super::VEHICLE_NOISE_STREAM_BASE;
use crate::scenario::episode::EpisodeRng;
use crate::scenario::free_flow_steps;
use crate::scenario::params::DT_S;
use crate::scenario::route::{Pose, Route};
use crate::scenario::sim::{advance_vehicle, has_passed, overlapping_pairs};
use rand::SeedableRng;

/// Speed below which a vehicle on the road counts as stopped (m/s).
pub const STOP_SPEED_MPS: f64 = 0.5;

/// One vehicle on the road, as a controller is shown it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadVehicle {
    /// Arrival index: unique for the whole run (never reused by a later arrival).
    pub key: usize,
    /// Route.
    pub route: Route,
    /// Arc length (m).
    pub s_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
}

/// A road vehicle's simulator-side state.
#[derive(Debug, Clone)]
struct Live {
    view: RoadVehicle,
    rng: EpisodeRng,
    stopped: bool,
}

/// What one step did (for traces and tests).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepEvents {
    /// Keys that passed in the step.
    pub passed: Vec<usize>,
    /// Keys removed in a collision in the step.
    pub collided: Vec<usize>,
    /// Standard normal noise draw of each vehicle of the step, `(key, z)` in scene order.
    pub noise_z: Vec<(usize, f64)>,
}

/// The open-traffic simulator. `vehicles()` is the scene to decide; `step` applies one
/// command per vehicle of it (same order) and prepares the next scene; `finished()` says when
/// the run is over; `into_log()` gives the records.
#[derive(Debug, Clone)]
pub struct TrafficSim {
    config: TrafficConfig,
    arrivals: ArrivalStream,
    pending: Option<Arrival>,
    queues: EntryQueues,
    live: Vec<Live>,
    scene: Vec<RoadVehicle>,
    joined: Vec<Arrival>,
    poses: Vec<Pose>,
    pairs: Vec<(usize, usize)>,
    log: TrafficLog,
    step: u64,
    last_progress_step: u64,
    finished: bool,
}

impl TrafficSim {
    /// A run of `config`, ready for its first step (the arrivals of step 0 have joined and
    /// entered where they may).
    pub fn new(config: TrafficConfig) -> Self {
        let mut arrivals = ArrivalStream::new(config.demand, config.seed);
        let pending = arrivals.next_arrival();
        let mut sim = Self {
            config,
            arrivals,
            pending,
            queues: EntryQueues::default(),
            live: Vec::new(),
            scene: Vec::new(),
            joined: Vec::new(),
            poses: Vec::new(),
            pairs: Vec::new(),
            log: TrafficLog {
                config,
                vehicles: Vec::new(),
                collisions: Vec::new(),
                deadlock: None,
                window_passes: 0,
                longest_queue: 0,
                steps: 0,
            },
            step: 0,
            last_progress_step: 0,
            finished: false,
        };
        sim.prepare_step();
        sim
    }

    /// The run's settings.
    pub fn config(&self) -> &TrafficConfig {
        &self.config
    }

    /// The scene to decide now: vehicles on the road in a stable order (order of entry).
    pub fn vehicles(&self) -> &[RoadVehicle] {
        &self.scene
    }

    /// Arrivals that joined their queues at the current step (before it is taken).
    pub fn joined(&self) -> &[Arrival] {
        &self.joined
    }

    /// Index of the step about to be taken (= steps taken so far).
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// Time at the start of the current step (s).
    pub fn time_s(&self) -> f64 {
        self.step as f64 * DT_S
    }

    /// Current entry queue lengths, D, U, L, R.
    pub fn queue_lengths(&self) -> [usize; 4] {
        self.queues.lengths()
    }

    /// The run is over (drained, end of drain reached, or deadlock).
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The records so far (complete once `finished()`).
    pub fn log(&self) -> &TrafficLog {
        &self.log
    }

    /// The records of the run.
    pub fn into_log(self) -> TrafficLog {
        self.log
    }

    /// Advances 0.1 s with one command (m/s^2) per vehicle of `vehicles()` (missing entries
    /// count as 0). Does nothing once the run is finished.
    pub fn step(&mut self, accel_cmd_mps2: &[f64]) -> StepEvents {
        let mut events = StepEvents::default();
        if self.finished {
            return events;
        }
        self.move_vehicles(accel_cmd_mps2, &mut events);
        self.remove_collided(&mut events);
        self.remove_passed(&mut events);
        self.count_stops();
        self.step += 1;
        self.log.steps = self.step;
        self.check_end();
        if !self.finished {
            self.prepare_step();
        }
        events
    }

    fn move_vehicles(&mut self, accel_cmd_mps2: &[f64], events: &mut StepEvents) {
        let world = self.config.world;
        self.poses.clear();
        for (i, v) in self.live.iter_mut().enumerate() {
            let command = accel_cmd_mps2.get(i).copied().unwrap_or(0.0);
            let (_, z) = advance_vehicle(
                &mut v.view.s_m,
                &mut v.view.speed_mps,
                command,
                &world,
                &mut v.rng,
            );
            self.poses.push(v.view.route.pose(v.view.s_m));
            events.noise_z.push((v.view.key, z));
        }
    }

    fn remove_collided(&mut self, events: &mut StepEvents) {
        let cross = self.config.cross_entrance_collisions;
        let live = &self.live;
        overlapping_pairs(
            &self.poses,
            |_| true,
            |i, j| cross || live[i].view.route.entrance() == live[j].view.route.entrance(),
            &mut self.pairs,
        );
        if self.pairs.is_empty() {
            return;
        }
        let time_s = (self.step + 1) as f64 * DT_S;
        let mut hit = vec![false; self.live.len()];
        for &(i, j) in &self.pairs {
            let body = |k: usize| CollidedVehicle {
                key: self.live[k].view.key,
                route: self.live[k].view.route,
                speed_mps: self.live[k].view.speed_mps,
                s_m: self.live[k].view.s_m,
            };
            let mut vehicles = [body(i), body(j)];
            vehicles.sort_by_key(|v| v.key);
            self.log.collisions.push(CollisionEvent {
                step: self.step,
                time_s,
                vehicles,
            });
            hit[i] = true;
            hit[j] = true;
        }
        let mut k = 0;
        let records = &mut self.log.vehicles;
        self.live.retain(|v| {
            let keep = !hit[k];
            k += 1;
            if !keep {
                records[v.view.key].collided = true;
                events.collided.push(v.view.key);
            }
            keep
        });
    }

    fn remove_passed(&mut self, events: &mut StepEvents) {
        let pass_step = self.step + 1;
        let in_window =
            (self.config.window_start_step()..self.config.window_end_step()).contains(&self.step);
        let records = &mut self.log.vehicles;
        let mut window_passes = 0;
        self.live.retain(|v| {
            if !has_passed(v.view.route, v.view.s_m) {
                return true;
            }
            records[v.view.key].pass_step = Some(pass_step);
            events.passed.push(v.view.key);
            window_passes += u64::from(in_window);
            false
        });
        self.log.window_passes += window_passes;
        if !events.passed.is_empty() || self.live.is_empty() {
            self.last_progress_step = pass_step;
        }
    }

    fn count_stops(&mut self) {
        for v in &mut self.live {
            let stopped = v.view.speed_mps < STOP_SPEED_MPS;
            if stopped && !v.stopped {
                self.log.vehicles[v.view.key].stops += 1;
            }
            v.stopped = stopped;
        }
    }

    fn check_end(&mut self) {
        let step = self.step;
        if !self.live.is_empty() && step - self.last_progress_step >= self.config.deadlock_steps() {
            self.log.deadlock = Some(Deadlock {
                step,
                time_s: step as f64 * DT_S,
                vehicles_in_scene: self.live.len(),
            });
            self.finished = true;
        } else if step >= self.config.end_step()
            || (step >= self.config.window_end_step()
                && self.live.is_empty()
                && self.queues.is_empty())
        {
            self.finished = true;
        }
    }

    /// Arrivals of this step join their queues, then each entrance lets its head in if the
    /// insertion rule allows; the scene is rebuilt.
    fn prepare_step(&mut self) {
        self.joined.clear();
        while let Some(a) = self.pending {
            if a.join_step > self.step || a.join_step >= self.config.window_end_step() {
                break;
            }
            self.queues.push(entrance_index(a.route.entrance()), a);
            self.log.vehicles.push(VehicleRecord {
                index: a.index,
                route: a.route,
                v0_mps: a.v0_mps,
                join_step: a.join_step,
                entry_step: None,
                entry_speed_mps: 0.0,
                pass_step: None,
                collided: false,
                stops: 0,
                free_flow_steps: free_flow_steps(a.route, 0.0, a.v0_mps),
                measured: (self.config.window_start_step()..self.config.window_end_step())
                    .contains(&a.join_step),
            });
            self.joined.push(a);
            self.pending = self.arrivals.next_arrival();
        }
        for entrance in 0..4 {
            self.insert_head(entrance);
        }
        if (self.config.window_start_step()..self.config.window_end_step()).contains(&self.step) {
            let longest = self.queues.lengths().into_iter().max().unwrap_or(0);
            self.log.longest_queue = self.log.longest_queue.max(longest);
        }
        if self.live.is_empty() {
            self.last_progress_step = self.step;
        }
        self.scene.clear();
        self.scene.extend(self.live.iter().map(|v| v.view));
    }

    fn insert_head(&mut self, entrance: usize) {
        let Some(head) = self.queues.front(entrance).copied() else {
            return;
        };
        let last = self
            .live
            .iter()
            .filter(|v| entrance_index(v.view.route.entrance()) == entrance)
            .min_by(|a, b| a.view.s_m.total_cmp(&b.view.s_m))
            .map(|v| LastVehicle {
                s_m: v.view.s_m,
                speed_mps: v.view.speed_mps,
            });
        let Some(v_in) = entry_speed_mps(head.v0_mps, last) else {
            return;
        };
        self.queues.pop(entrance);
        let record = &mut self.log.vehicles[head.index];
        record.entry_step = Some(self.step);
        record.entry_speed_mps = v_in;
        let waited = self.step > head.join_step;
        let stopped = v_in < STOP_SPEED_MPS;
        // One stop for waiting in the queue; entering below 0.5 m/s without waiting is a stop too.
        record.stops += u32::from(waited || stopped);
        let mut rng = EpisodeRng::seed_from_u64(self.config.seed);
        rng.set_stream(VEHICLE_NOISE_STREAM_BASE + head.index as u64);
        self.live.push(Live {
            view: RoadVehicle {
                key: head.index,
                route: head.route,
                s_m: 0.0,
                speed_mps: v_in,
            },
            rng,
            stopped,
        });
    }
}

//! The figures of one open-traffic run (docs/scenario.md "Figures of a run") and the capacity
//! criterion each flow is judged by.

use super::runner::TrafficRun;
use crate::eval::stats::nearest_rank;
use crate::scenario::{conflict, ConflictKind};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Mean delay (s) at or under which a flow is served (HCM unsignalized level-of-service F).
pub const CAPACITY_DELAY_S: f64 = 50.0;

/// Compute times of the decisions made on scenes of one size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneSizeCompute {
    /// Vehicles in the scene.
    pub vehicles: u32,
    /// Decisions made on scenes of this size.
    pub cycles: u64,
    /// Median compute time (ms).
    pub p50_ms: f64,
    /// 99th percentile (ms).
    pub p99_ms: f64,
    /// Largest (ms).
    pub max_ms: f64,
}

/// Figures of one run: one controller at one flow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrafficFigures {
    /// Controller name.
    pub controller: String,
    /// Total flow `Q` (veh/h).
    pub flow_vph: f64,
    /// Run seed.
    pub seed: u64,
    /// Measured arrivals (joined during the window): served + unserved + collided.
    pub arrivals: usize,
    /// Measured vehicles that passed.
    pub served: usize,
    /// Measured vehicles neither passed nor collided by the end of the run.
    pub unserved: usize,
    /// Measured vehicles removed in a collision.
    pub collided: usize,
    /// Vehicles passing during the window, per hour.
    pub throughput_vph: f64,
    /// Mean delay over served measured vehicles (s).
    pub delay_mean_s: Option<f64>,
    /// Median delay (s, nearest rank).
    pub delay_p50_s: Option<f64>,
    /// 95th percentile delay (s).
    pub delay_p95_s: Option<f64>,
    /// Largest delay (s).
    pub delay_max_s: Option<f64>,
    /// Stops per served measured vehicle.
    pub stops_per_vehicle: Option<f64>,
    /// Longest entry queue during the window (vehicles).
    pub longest_queue: usize,
    /// Colliding pairs over the whole run (warm-up and drain included).
    pub collisions: usize,
    /// Colliding pairs by kind of conflict of their routes (`rear_end` for one route).
    pub collisions_by_kind: BTreeMap<String, usize>,
    /// 1 when the run stopped on a deadlock.
    pub deadlocks: usize,
    /// When the deadlock was declared (s).
    pub deadlock_time_s: Option<f64>,
    /// Decisions timed (cycles with vehicles on the road).
    pub cycles: u64,
    /// Cycles on which the controller failed (its vehicles braked).
    pub failed_cycles: u64,
    /// Median compute time per cycle (ms).
    pub compute_p50_ms: f64,
    /// 99th percentile (ms).
    pub compute_p99_ms: f64,
    /// Largest (ms).
    pub compute_max_ms: f64,
    /// Compute time by scene size.
    pub compute_by_scene_size: Vec<SceneSizeCompute>,
    /// Most vehicles on the road at once.
    pub largest_scene: u32,
    /// Wall-clock time of the run (s).
    pub wall_s: f64,
}

impl TrafficFigures {
    /// The figures of a finished run.
    pub fn of_run(run: &TrafficRun) -> Self {
        let log = &run.log;
        let measured: Vec<_> = log.vehicles.iter().filter(|r| r.measured).collect();
        let served: Vec<_> = measured.iter().filter(|r| r.served()).collect();
        let collided = measured.iter().filter(|r| r.collided).count();
        let mut delays: Vec<f64> = served.iter().filter_map(|r| r.delay_s()).collect();
        delays.sort_by(f64::total_cmp);
        let quantile = |q: f64| (!delays.is_empty()).then(|| nearest_rank(&delays, q));
        let mean = |x: &[f64]| (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64);
        let stops: Vec<f64> = served.iter().map(|r| f64::from(r.stops)).collect();
        let mut by_kind = BTreeMap::new();
        for c in &log.collisions {
            *by_kind
                .entry(collision_kind(c.vehicles[0].route, c.vehicles[1].route))
                .or_insert(0) += 1;
        }
        let window_h = log.config.window_s / 3600.0;
        let mut compute_ms: Vec<f64> = run.compute_s.iter().map(|s| s * 1e3).collect();
        compute_ms.sort_by(f64::total_cmp);
        let at = |q| {
            if compute_ms.is_empty() {
                0.0
            } else {
                nearest_rank(&compute_ms, q)
            }
        };
        Self {
            controller: run.controller.clone(),
            flow_vph: log.config.demand.total_flow_vph,
            seed: log.config.seed,
            arrivals: measured.len(),
            served: served.len(),
            unserved: measured.len() - served.len() - collided,
            collided,
            throughput_vph: if window_h > 0.0 {
                log.window_passes as f64 / window_h
            } else {
                0.0
            },
            delay_mean_s: mean(&delays),
            delay_p50_s: quantile(0.5),
            delay_p95_s: quantile(0.95),
            delay_max_s: delays.last().copied(),
            stops_per_vehicle: mean(&stops),
            longest_queue: log.longest_queue,
            collisions: log.collisions.len(),
            collisions_by_kind: by_kind,
            deadlocks: usize::from(log.deadlock.is_some()),
            deadlock_time_s: log.deadlock.map(|d| d.time_s),
            cycles: run.compute_s.len() as u64,
            failed_cycles: run.failed_cycles,
            compute_p50_ms: at(0.5),
            compute_p99_ms: at(0.99),
            compute_max_ms: compute_ms.last().copied().unwrap_or(0.0),
            compute_by_scene_size: by_scene_size(&run.compute_s, &run.scene_sizes),
            largest_scene: run.scene_sizes.iter().copied().max().unwrap_or(0),
            wall_s: run.wall_s,
        }
    }

    /// This flow is served: every measured vehicle passed, mean delay at most 50 s, no
    /// collision and no deadlock (the capacity criterion of docs/scenario.md).
    pub fn served_within_capacity(&self) -> bool {
        self.unserved == 0
            && self.collided == 0
            && self.collisions == 0
            && self.deadlocks == 0
            && self.delay_mean_s.is_some_and(|d| d <= CAPACITY_DELAY_S)
    }

    /// The figures that do not depend on the machine (everything but compute and wall times).
    pub fn without_timing(&self) -> Self {
        Self {
            compute_p50_ms: 0.0,
            compute_p99_ms: 0.0,
            compute_max_ms: 0.0,
            compute_by_scene_size: self
                .compute_by_scene_size
                .iter()
                .map(|c| SceneSizeCompute {
                    p50_ms: 0.0,
                    p99_ms: 0.0,
                    max_ms: 0.0,
                    ..*c
                })
                .collect(),
            wall_s: 0.0,
            ..self.clone()
        }
    }
}

/// Kind of a collision between vehicles on routes `a` and `b`.
pub fn collision_kind(a: crate::scenario::Route, b: crate::scenario::Route) -> String {
    if a == b {
        return "rear_end".to_string();
    }
    match conflict(a, b).map(|c| c.kind) {
        Some(ConflictKind::Crossing) => "crossing",
        Some(ConflictKind::Merging) => "merging",
        Some(ConflictKind::Diverging) => "diverging",
        Some(ConflictKind::Touching) => "touching",
        None => "other",
    }
    .to_string()
}

fn by_scene_size(compute_s: &[f64], sizes: &[u32]) -> Vec<SceneSizeCompute> {
    let mut groups: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    for (t, n) in compute_s.iter().zip(sizes) {
        groups.entry(*n).or_default().push(t * 1e3);
    }
    groups
        .into_iter()
        .map(|(vehicles, mut ms)| {
            ms.sort_by(f64::total_cmp);
            SceneSizeCompute {
                vehicles,
                cycles: ms.len() as u64,
                p50_ms: nearest_rank(&ms, 0.5),
                p99_ms: nearest_rank(&ms, 0.99),
                max_ms: ms[ms.len() - 1],
            }
        })
        .collect()
}

/// Capacity of one controller over a sweep: the largest flow such that it and every smaller
/// flow of the sweep are served (`figures` of one controller, any order). `None` when even the
/// smallest flow is not served.
pub fn capacity_vph(figures: &[&TrafficFigures]) -> Option<f64> {
    let mut sorted: Vec<&&TrafficFigures> = figures.iter().collect();
    sorted.sort_by(|a, b| a.flow_vph.total_cmp(&b.flow_vph));
    sorted
        .iter()
        .take_while(|f| f.served_within_capacity())
        .last()
        .map(|f| f.flow_vph)
}

/// Whether a controller has been seen failing the criterion at some flow of the sweep (its
/// capacity is then known).
pub fn capacity_passed(figures: &[&TrafficFigures]) -> bool {
    figures.iter().any(|f| !f.served_within_capacity())
}

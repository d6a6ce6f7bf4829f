//! One open-traffic run: one controller on one [`TrafficConfig`], every decision timed, the
//! scene presented through [`Controller`] with arrival indices as keys.

use super::trace::TrafficTraceWriter;
use super::TrafficEvalError;
use crate::control::{Controller, Scene, SceneVehicle};
use crate::scenario::params::ACCEL_MAX_MPS2;
use crate::scenario::traffic::{RoadVehicle, TrafficConfig, TrafficLog, TrafficSim};
use crate::scenario::Route;
use std::time::Instant;

/// Steps of the run whose positions [`run_traffic`] keeps for a time-space diagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrajectoryWindow {
    /// First step kept.
    pub start_step: u64,
    /// First step no longer kept.
    pub end_step: u64,
}

/// One vehicle's position at one step (for time-space diagrams).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Step (before it is taken).
    pub step: u64,
    /// Arrival index.
    pub key: usize,
    /// Route.
    pub route: Route,
    /// Arc length (m).
    pub s_m: f64,
}

/// A finished run: the simulator's records and the controller's timing.
#[derive(Debug, Clone)]
pub struct TrafficRun {
    /// Controller name.
    pub controller: String,
    /// What the simulator recorded.
    pub log: TrafficLog,
    /// Wall-clock time of each decision (s), one per cycle with vehicles in the scene.
    pub compute_s: Vec<f64>,
    /// Vehicles in the scene of each timed decision (same order as `compute_s`).
    pub scene_sizes: Vec<u32>,
    /// Cycles on which the controller returned an error; the vehicles then braked at
    /// 5 m/s^2 (the chain's last link).
    pub failed_cycles: u64,
    /// The first such error, for the report.
    pub first_failure: Option<String>,
    /// Wall-clock time of the whole run (s).
    pub wall_s: f64,
    /// Positions kept for the time-space diagram (empty unless asked).
    pub trajectories: Vec<TrajectoryPoint>,
}

/// Fills `out` with the scene of open-traffic road vehicles, keyed by arrival index (how a
/// controller sees open traffic). Reuses `out`'s buffer.
pub fn scene_of(vehicles: &[RoadVehicle], out: &mut Vec<SceneVehicle>) {
    out.clear();
    out.extend(vehicles.iter().map(|v| SceneVehicle {
        key: v.key,
        route: v.route,
        s_m: v.s_m,
        speed_mps: v.speed_mps,
    }));
}

/// Runs `controller` on `config` to the end. Every cycle with vehicles on the road is decided
/// and timed; a controller error makes every vehicle brake for that cycle and is counted. With
/// a trace writer, writes the run's lines (arrivals, steps, result) as it goes.
pub fn run_traffic(
    controller: &mut dyn Controller,
    config: TrafficConfig,
    mut trace: Option<&mut TrafficTraceWriter>,
    keep: Option<TrajectoryWindow>,
) -> Result<TrafficRun, TrafficEvalError> {
    let started = Instant::now();
    controller.reset();
    let mut sim = TrafficSim::new(config);
    if let Some(t) = trace.as_deref_mut() {
        t.header(controller.name(), &config)?;
    }
    let mut scene: Vec<SceneVehicle> = Vec::new();
    let mut accel: Vec<f64> = Vec::new();
    let mut run = TrafficRun {
        controller: controller.name().to_string(),
        log: sim.log().clone(),
        compute_s: Vec::new(),
        scene_sizes: Vec::new(),
        failed_cycles: 0,
        first_failure: None,
        wall_s: 0.0,
        trajectories: Vec::new(),
    };
    while !sim.finished() {
        let step = sim.step_index();
        if let Some(t) = trace.as_deref_mut() {
            for a in sim.joined() {
                t.arrival(a)?;
            }
        }
        scene_of(sim.vehicles(), &mut scene);
        if keep.is_some_and(|w| (w.start_step..w.end_step).contains(&step)) {
            run.trajectories
                .extend(scene.iter().map(|v| TrajectoryPoint {
                    step,
                    key: v.key,
                    route: v.route,
                    s_m: v.s_m,
                }));
        }
        accel.clear();
        accel.resize(scene.len(), 0.0);
        if !scene.is_empty() {
            let view = Scene {
                vehicles: &scene,
                cycle: step,
            };
            let t0 = Instant::now();
            let decided = controller.decide(&view, &mut accel);
            run.compute_s.push(t0.elapsed().as_secs_f64());
            run.scene_sizes.push(scene.len() as u32);
            if let Err(e) = decided {
                run.failed_cycles += 1;
                run.first_failure
                    .get_or_insert_with(|| format!("cycle {step}: {e}"));
                accel.fill(-ACCEL_MAX_MPS2);
            }
        }
        let events = sim.step(&accel);
        if let Some(t) = trace.as_deref_mut() {
            t.step(step, &scene, &accel, &events)?;
        }
    }
    run.log = sim.into_log();
    run.wall_s = started.elapsed().as_secs_f64();
    Ok(run)
}

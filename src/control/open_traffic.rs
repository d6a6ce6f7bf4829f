//! Drives a controller through a run of the open-traffic simulator
//! ([`crate::scenario::traffic`]): for measurements made inside `control` (the signal's
//! saturation flow) and for the reference controllers' tests. The full harness with timing,
//! traces and figures is `crossway traffic`.

use super::{ControlError, Controller, Scene, SceneVehicle};
use crate::scenario::traffic::{TrafficConfig, TrafficLog, TrafficSim};

/// Runs `controller` on `config` to the end of the run and returns its records;
/// `observe(step, scene)` sees every scene before it is decided. The first failed decision
/// ends the run with its error.
pub fn run_controller(
    controller: &mut dyn Controller,
    config: TrafficConfig,
    mut observe: impl FnMut(u64, &[SceneVehicle]),
) -> Result<TrafficLog, ControlError> {
    controller.reset();
    let mut sim = TrafficSim::new(config);
    let mut scene = Vec::new();
    let mut accel = Vec::new();
    while !sim.finished() {
        let step = sim.step_index();
        scene.clear();
        scene.extend(sim.vehicles().iter().map(|v| SceneVehicle {
            key: v.key,
            route: v.route,
            s_m: v.s_m,
            speed_mps: v.speed_mps,
        }));
        observe(step, &scene);
        accel.clear();
        accel.resize(scene.len(), 0.0);
        if !scene.is_empty() {
            let view = Scene {
                vehicles: &scene,
                cycle: step,
            };
            controller.decide(&view, &mut accel)?;
        }
        sim.step(&accel);
    }
    Ok(sim.into_log())
}

//! A minimal closed loop for VICS's tests and benchmark: one controller drives one
//! simulated episode; every decision is timed. (The evaluation harness in `eval` is the
//! full-featured version; this one exists so the controller can be checked on its own.)

use crate::control::{simulator_scene, Controller, Scene, SceneVehicle};
use crate::scenario::{EpisodeSpec, Outcome, Simulator};
use std::time::Instant;

/// What one episode gave.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRun {
    /// How it ended (`Timeout` also when the controller failed).
    pub outcome: Outcome,
    /// Steps taken.
    pub steps: u32,
    /// Wall time of each decision (s).
    pub decide_s: Vec<f64>,
    /// Vehicles in the scene at each decision.
    pub vehicles: Vec<usize>,
    /// Decisions that ran out of budget.
    pub budget_exhausted: u32,
}

/// Runs `controller` on `spec` in `sim` (whose parameters give noise and step limit).
pub fn run_episode(
    controller: &mut dyn Controller,
    sim: &mut Simulator,
    spec: &EpisodeSpec,
) -> EpisodeRun {
    sim.reset(spec);
    controller.reset();
    let mut scene_buf: Vec<SceneVehicle> = Vec::with_capacity(spec.vehicles.len());
    let mut commands = vec![0.0; spec.vehicles.len()];
    let mut out = vec![0.0; spec.vehicles.len()];
    let mut run = EpisodeRun {
        outcome: Outcome::Timeout,
        steps: 0,
        decide_s: Vec::new(),
        vehicles: Vec::new(),
        budget_exhausted: 0,
    };
    loop {
        simulator_scene(sim.vehicles(), &mut scene_buf);
        let scene = Scene {
            vehicles: &scene_buf,
            cycle: sim.steps() as u64,
        };
        let t0 = Instant::now();
        let decided = controller.decide(&scene, &mut out[..scene_buf.len()]);
        run.decide_s.push(t0.elapsed().as_secs_f64());
        run.vehicles.push(scene_buf.len());
        match decided {
            Ok(info) => run.budget_exhausted += u32::from(info.budget_exhausted),
            Err(_) => break,
        }
        commands.iter_mut().for_each(|c| *c = 0.0);
        for (v, a) in scene_buf.iter().zip(&out) {
            commands[v.key] = *a;
        }
        let report = sim.step(&commands);
        if let Some(outcome) = report.outcome {
            run.outcome = outcome;
            break;
        }
    }
    run.steps = sim.steps();
    run
}

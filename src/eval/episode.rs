//! Driving one controller through one episode of the noisy simulator, timing every decision.

use super::faulty::FaultyLink;
use super::trace::{TraceLine, TraceWriter};
use super::EvalError;
use crate::control::{simulator_scene, Controller, Scene, SceneVehicle};
use crate::scenario::params::MAX_VEHICLES;
use crate::scenario::{free_flow_bound, EpisodeSpec, Outcome, Simulator, WorldParams};
use std::time::Instant;

/// What one episode produced.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    /// Seed of the episode.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Steps taken (the episode length when `outcome` is a success).
    pub length_steps: u32,
    /// Total reward.
    pub reward: f64,
    /// Free-flow bound of the initial state (steps).
    pub free_flow_bound_steps: u32,
    /// Wall-clock time of every `decide` call (s), one per step.
    pub compute_s: Vec<f64>,
    /// Steps whose decision reported an exhausted solver budget.
    pub budget_exhausted_steps: u32,
}

/// Reusable per-thread buffers of [`run_episode_with`] (avoid allocating per episode).
#[derive(Debug)]
pub struct EpisodeRunner {
    sim: Simulator,
    scene: Vec<SceneVehicle>,
    commands: Vec<f64>,
    full_commands: Vec<f64>,
    link: Option<FaultyLink>,
}

impl EpisodeRunner {
    /// A runner of the given world.
    pub fn new(params: WorldParams) -> Self {
        Self {
            sim: Simulator::new(params),
            scene: Vec::with_capacity(MAX_VEHICLES),
            commands: Vec::with_capacity(MAX_VEHICLES),
            full_commands: Vec::with_capacity(MAX_VEHICLES),
            link: None,
        }
    }

    /// The same runner with the vehicles' states passing through `link` (the offline twin
    /// of a faulty radio link, [`super::faulty`]); `None` keeps the perfect link.
    pub fn with_link(mut self, link: Option<FaultyLink>) -> Self {
        self.link = link;
        self
    }

    /// The faulty link, if any (its counts cover the last episode run).
    pub fn link(&self) -> Option<&FaultyLink> {
        self.link.as_ref()
    }

    /// Runs `spec` to its end with `controller` (reset first), writing a trace if asked.
    ///
    /// Each step the controller sees the vehicles still in the scene, in simulator order,
    /// with `key` = simulator index and `cycle` = steps taken so far; its commands go to the
    /// simulator unchanged (the vehicles clip them). With a faulty link the controller sees
    /// instead what arrived by the decision instant, carried forward, and braked or gone
    /// vehicles brake ([`FaultyLink`]).
    pub fn run(
        &mut self,
        controller: &mut dyn Controller,
        spec: &EpisodeSpec,
        mut trace: Option<&mut TraceWriter>,
    ) -> Result<EpisodeResult, EvalError> {
        spec.validate().map_err(|reason| EvalError::BadEpisode {
            seed: spec.seed,
            reason,
        })?;
        controller.reset();
        self.sim.reset(spec);
        if let Some(link) = &mut self.link {
            link.reset(spec.seed, self.sim.vehicles());
        }
        let n = self.sim.vehicles().len();
        if let Some(w) = trace.as_deref_mut() {
            w.write_line(&TraceLine::Episode {
                seed: spec.seed,
                vehicles: spec.vehicles.clone(),
            })?;
        }
        let mut compute_s = Vec::with_capacity(self.sim.params().max_steps as usize);
        let mut reward = 0.0;
        let mut budget_exhausted_steps = 0;
        let outcome = loop {
            let cycle = u64::from(self.sim.steps());
            match &mut self.link {
                Some(link) => link.scene(cycle, self.sim.vehicles(), &mut self.scene),
                None => simulator_scene(self.sim.vehicles(), &mut self.scene),
            }
            self.commands.clear();
            self.commands.resize(self.scene.len(), 0.0);
            let scene = Scene {
                vehicles: &self.scene,
                cycle,
            };
            let started = Instant::now();
            let decided = controller.decide(&scene, &mut self.commands);
            compute_s.push(started.elapsed().as_secs_f64());
            let info = decided.map_err(|source| EvalError::Controller {
                controller: controller.name().to_string(),
                seed: spec.seed,
                step: self.sim.steps() + 1,
                source,
            })?;
            if info.budget_exhausted {
                budget_exhausted_steps += 1;
            }
            self.full_commands.clear();
            self.full_commands.resize(n, 0.0);
            for (sv, a) in self.scene.iter().zip(&self.commands) {
                self.full_commands[sv.key] = *a;
            }
            if let Some(link) = &mut self.link {
                link.apply(cycle, &mut self.full_commands);
            }
            let report = self.sim.step(&self.full_commands);
            reward += report.reward;
            if let Some(w) = trace.as_deref_mut() {
                w.write_line(&self.step_line(report.passed_mask))?;
            }
            if let Some(outcome) = report.outcome {
                break outcome;
            }
        };
        let length_steps = self.sim.steps();
        if let Some(w) = trace {
            w.write_line(&TraceLine::Result {
                outcome,
                length: length_steps,
                reward,
            })?;
        }
        Ok(EpisodeResult {
            seed: spec.seed,
            outcome,
            length_steps,
            reward,
            free_flow_bound_steps: free_flow_bound(spec),
            compute_s,
            budget_exhausted_steps,
        })
    }

    /// The trace line of the step just taken: vehicles that were in the scene before it
    /// (still in, or passed in it) report their state.
    fn step_line(&self, passed_mask: u64) -> TraceLine {
        let vehicles = self.sim.vehicles();
        let was_in = |i: usize| vehicles[i].in_scene || passed_mask & (1 << i) != 0;
        let per = |f: &dyn Fn(usize) -> f64| -> Vec<Option<f64>> {
            (0..vehicles.len())
                .map(|i| was_in(i).then(|| f(i)))
                .collect()
        };
        TraceLine::Step {
            t: self.sim.steps(),
            accel: per(&|i| self.full_commands[i]),
            s: per(&|i| vehicles[i].s_m),
            v: per(&|i| vehicles[i].speed_mps),
            noise: per(&|i| self.sim.last_noise_m()[i]),
            passed: (0..vehicles.len())
                .filter(|&i| passed_mask & (1 << i) != 0)
                .map(|i| vehicles[i].slot)
                .collect(),
            collisions: self
                .sim
                .collisions()
                .iter()
                .map(|&(i, j)| [vehicles[i].slot, vehicles[j].slot])
                .collect(),
        }
    }
}

/// Runs one episode of `spec` in the world `params` with `controller` (see
/// [`EpisodeRunner::run`]; use a runner directly to reuse buffers across episodes).
pub fn run_episode(
    controller: &mut dyn Controller,
    spec: &EpisodeSpec,
    params: &WorldParams,
    trace: Option<&mut TraceWriter>,
) -> Result<EpisodeResult, EvalError> {
    EpisodeRunner::new(*params).run(controller, spec, trace)
}

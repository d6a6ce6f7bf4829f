//! The offline twin of a faulty radio link (`crossway eval --drop --delay-ms
//! --unsynchronised`): the simulator's vehicles publish their states through the fault
//! model of [`crate::control::link::faults`], and the controller decides on the clock from
//! what has arrived by each decision instant, carried forward by
//! [`crate::control::link::estimate`]. No DDS: the same faults, counted over thousands of
//! episodes.
//!
//! Timing (docs/faults.md): the state of cycle `k` (the simulator's state after `k` steps)
//! is published at `k * 0.1 s + phase` and arrives `delay` later, or never; the decision of
//! cycle `k` happens at `k * 0.1 s` and uses, per vehicle, the newest state arrived by then;
//! its commands apply in step `k` (commands themselves are neither lost nor late). The
//! initial states count as received before the first decision (the vehicles announced
//! themselves). Which vehicles are in the scene is the simulator's truth (a vehicle that
//! passed leaves the scene); only their states are estimated.

use super::episode::EpisodeResult;
use super::report::{evaluate_episodes_on, ControllerFactory, ControllerReport, EvalOptions};
use super::trace::TraceWriter;
use super::EvalError;
use crate::control::link::{
    AgeRule, LinkFaultConfig, LinkFaultError, LinkFaults, ReceivedState, Treatment, VehicleLink,
    VehicleTrack, BRAKE_MPS2,
};
use crate::control::SceneVehicle;
use crate::scenario::{EpisodeSpec, VehicleState};

/// A state message on its way: usable from decision cycle `usable_cycle` on.
#[derive(Debug, Clone, Copy)]
struct InFlight {
    usable_cycle: u64,
    key: usize,
    state: ReceivedState,
}

/// Decisions of an episode counted by what the controller saw of each vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounts {
    /// Served vehicle-decisions by the age of their state: 0, 1, 2, 3 cycles.
    pub served_by_age: [u64; 4],
    /// Vehicle-decisions served on an older state (beyond 3 cycles, under a custom rule).
    pub served_older: u64,
    /// Vehicle-decisions braked for an old state.
    pub braked: u64,
    /// Vehicle-decisions with the vehicle gone from the scene.
    pub gone: u64,
}

/// The faulty link of one episode runner: fault model, in-flight messages, and what the
/// coordinator knows of each vehicle. Reset per episode.
#[derive(Debug, Clone)]
pub struct FaultyLink {
    faults: LinkFaults,
    rule: AgeRule,
    links: Vec<VehicleLink>,
    tracks: Vec<VehicleTrack>,
    in_flight: Vec<InFlight>,
    brake: Vec<bool>,
    counts: LinkCounts,
}

impl FaultyLink {
    /// A link with the faults `config` and the age rule `rule`.
    pub fn new(config: LinkFaultConfig, rule: AgeRule) -> Result<Self, LinkFaultError> {
        Ok(Self {
            faults: LinkFaults::new(config, 0)?,
            rule,
            links: Vec::new(),
            tracks: Vec::new(),
            in_flight: Vec::new(),
            brake: Vec::new(),
            counts: LinkCounts::default(),
        })
    }

    /// The fault configuration.
    pub fn config(&self) -> &LinkFaultConfig {
        self.faults.config()
    }

    /// The age rule.
    pub fn rule(&self) -> &AgeRule {
        &self.rule
    }

    /// What the controller saw in the episode so far.
    pub fn counts(&self) -> &LinkCounts {
        &self.counts
    }

    /// Starts the episode `seed` whose vehicles stand at `vehicles`: every initial state
    /// counts as received for cycle 0.
    pub fn reset(&mut self, seed: u64, vehicles: &[VehicleState]) {
        let faults = self.faults.with_seed(seed);
        self.links.clear();
        self.links
            .extend((0..vehicles.len()).map(|k| faults.vehicle(k)));
        self.tracks.clear();
        self.tracks.resize_with(vehicles.len(), VehicleTrack::new);
        for (track, v) in self.tracks.iter_mut().zip(vehicles) {
            track.receive(ReceivedState {
                cycle: 0,
                s_m: v.s_m,
                speed_mps: v.speed_mps,
            });
        }
        self.in_flight.clear();
        self.brake.clear();
        self.brake.resize(vehicles.len(), false);
        self.counts = LinkCounts::default();
    }

    /// The scene of decision `cycle`, the simulator's vehicles standing at their states of
    /// that cycle: each publishes its state, then every message arrived by the decision
    /// instant is delivered, and each vehicle still in the scene and not gone is presented
    /// at its carried-forward state (keyed by its simulator index).
    pub fn scene(&mut self, cycle: u64, vehicles: &[VehicleState], out: &mut Vec<SceneVehicle>) {
        if cycle > 0 {
            for (key, v) in vehicles.iter().enumerate().filter(|(_, v)| v.in_scene) {
                if let Some(usable_cycle) = self.links[key].usable_at_cycle(cycle) {
                    self.in_flight.push(InFlight {
                        usable_cycle,
                        key,
                        state: ReceivedState {
                            cycle,
                            s_m: v.s_m,
                            speed_mps: v.speed_mps,
                        },
                    });
                }
            }
        }
        let tracks = &mut self.tracks;
        self.in_flight.retain(|m| {
            let arrived = m.usable_cycle <= cycle;
            if arrived {
                tracks[m.key].receive(m.state);
            }
            !arrived
        });
        out.clear();
        for (key, v) in vehicles.iter().enumerate() {
            self.brake[key] = false;
            if !v.in_scene {
                continue;
            }
            let Some(e) = self.tracks[key].estimate(cycle, &self.rule) else {
                continue;
            };
            match e.treatment {
                Treatment::Served => match self.counts.served_by_age.get_mut(e.age_cycles as usize)
                {
                    Some(n) => *n += 1,
                    None => self.counts.served_older += 1,
                },
                Treatment::Braked => self.counts.braked += 1,
                Treatment::Gone => self.counts.gone += 1,
            }
            self.brake[key] = e.treatment != Treatment::Served;
            if e.treatment != Treatment::Gone {
                out.push(SceneVehicle {
                    key,
                    route: v.route,
                    s_m: e.s_m,
                    speed_mps: e.speed_mps,
                });
            }
        }
    }

    /// Turns the controller's commands of decision `cycle` (indexed like the simulator's
    /// vehicles) into what the vehicles apply: braked and gone vehicles brake at 5 m/s^2
    /// (a gone vehicle hears nothing and brakes on its own), and records every command for
    /// the carrying forward of later decisions.
    pub fn apply(&mut self, cycle: u64, commands_mps2: &mut [f64]) {
        for (key, a) in commands_mps2.iter_mut().enumerate() {
            if self.brake.get(key).copied().unwrap_or(false) {
                *a = BRAKE_MPS2;
            }
            if let Some(track) = self.tracks.get_mut(key) {
                track.commanded(cycle, *a);
            }
        }
    }
}

/// Runs every episode of `specs` as [`super::evaluate_episodes`] does, with the vehicles'
/// states passing through `link` (cloned per worker, reset per episode).
pub fn evaluate_episodes_under_faults(
    factory: &ControllerFactory<'_>,
    specs: &[EpisodeSpec],
    options: &EvalOptions,
    link: &FaultyLink,
    trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<EpisodeResult>, EvalError> {
    evaluate_episodes_on(factory, specs, options, Some(link), trace, progress)
}

/// Runs every episode of `specs` as [`super::evaluate`] does, with the vehicles' states
/// passing through `link`, and aggregates the figures.
pub fn evaluate_under_faults(
    factory: &ControllerFactory<'_>,
    specs: &[EpisodeSpec],
    options: &EvalOptions,
    link: &FaultyLink,
    trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<ControllerReport, EvalError> {
    let name = factory().map_err(EvalError::Build)?.name().to_string();
    let results = evaluate_episodes_under_faults(factory, specs, options, link, trace, progress)?;
    Ok(ControllerReport::from_results(
        &name,
        &options.params,
        &results,
    ))
}

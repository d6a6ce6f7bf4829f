//! A predictive safety shield around a memoryless controller (the learned policy).
//!
//! Every cycle the wrapped controller decides as usual; then its own closed loop is rolled
//! out on the prior model (no noise) for a few seconds from the measured state, with bodies
//! enlarged by a margin that covers the noise. If that prediction collides, the shield
//! refuses the scene with [`ControlError::CannotServe`], so the next controller of a
//! fallback chain (the reservation controller, VICS, brake) decides instead, and it keeps
//! refusing until the episode resets or every vehicle of the refused scene has left (a
//! coordinator's next episode may begin before its scene ever empties): control does
//! not flip back and forth between incompatible plans.
//!
//! This goes beyond the paper, whose policy has no safety layer. It is the offline
//! controller `policy-shielded` (policy, then `fcfs`) of the results tables; `serve` no
//! longer uses it: its chain runs behind the safety supervisor (`control::supervisor`),
//! which holds for any controller and for open traffic, and behind which the shield only
//! made the paper's episodes longer (docs/serve.md has the figures).

use super::{ControlError, Controller, DecisionInfo, Scene, SceneVehicle};
use crate::scenario::body::inflated_bodies_overlap;
use crate::scenario::params::MAX_VEHICLES;
use crate::scenario::{Simulator, VehicleState, WorldParams};

/// Settings of the shield.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldConfig {
    /// Prediction horizon (steps of 0.1 s).
    pub horizon_steps: u32,
    /// Added to each body's length in the prediction (m).
    pub extra_length_m: f64,
    /// Added to each body's width in the prediction (m).
    pub extra_width_m: f64,
}

impl Default for ShieldConfig {
    /// 4 s ahead (enough for a vehicle at 10 m/s to stop twice over), bodies 0.3 m longer
    /// and 0.15 m wider. Measured on seeds 1000000..1000300 with fcfs behind it: margins of
    /// 0.2/0.1 m and up kept all 300 episodes collision-free (no margin: 1 collision),
    /// 0.8/0.4 m handed 236 of 300 episodes over against 110 here.
    fn default() -> Self {
        Self {
            horizon_steps: 40,
            extra_length_m: 0.3,
            extra_width_m: 0.15,
        }
    }
}

/// The shield. `P` must be memoryless: its decision may depend on the scene only, because
/// the shield also calls it on predicted scenes.
pub struct Shield<P> {
    primary: P,
    config: ShieldConfig,
    model: Simulator,
    states: Vec<VehicleState>,
    predicted: Vec<SceneVehicle>,
    predicted_accel: Vec<f64>,
    accel_by_vehicle: Vec<f64>,
    in_scene_before: Vec<bool>,
    refusing: Option<String>,
    refused_keys: Vec<usize>,
}

impl<P: Controller> Shield<P> {
    /// Wraps `primary`; the prediction uses the prior model of `world`.
    pub fn new(primary: P, world: &WorldParams, config: ShieldConfig) -> Self {
        Self {
            primary,
            config,
            model: Simulator::new(world.prior_model()),
            states: Vec::with_capacity(MAX_VEHICLES),
            predicted: Vec::with_capacity(MAX_VEHICLES),
            predicted_accel: Vec::with_capacity(MAX_VEHICLES),
            accel_by_vehicle: Vec::with_capacity(MAX_VEHICLES),
            in_scene_before: Vec::with_capacity(MAX_VEHICLES),
            refusing: None,
            refused_keys: Vec::with_capacity(MAX_VEHICLES),
        }
    }

    /// The reason the shield is refusing the current episode, if it is.
    pub fn refusing(&self) -> Option<&str> {
        self.refusing.as_deref()
    }

    /// Rolls the primary's closed loop out on the prior model; the step of the first
    /// predicted (inflated) overlap, if any.
    fn predicted_collision(&mut self, scene: &Scene<'_>) -> Result<Option<u32>, ControlError> {
        self.states.clear();
        self.states.extend(
            scene
                .vehicles
                .iter()
                .take(MAX_VEHICLES)
                .enumerate()
                .map(|(i, v)| VehicleState {
                    slot: i,
                    route: v.route,
                    s_m: v.s_m,
                    speed_mps: v.speed_mps,
                    in_scene: true,
                }),
        );
        self.model.reset_states(0, &self.states);
        let n = self.states.len();
        self.accel_by_vehicle.clear();
        self.accel_by_vehicle.resize(n, 0.0);
        for step in 1..=self.config.horizon_steps {
            self.predicted.clear();
            self.in_scene_before.clear();
            for (i, v) in self.model.vehicles().iter().enumerate() {
                self.in_scene_before.push(v.in_scene);
                if v.in_scene {
                    let key = scene.vehicles[i].key;
                    self.predicted.push(SceneVehicle {
                        key,
                        route: v.route,
                        s_m: v.s_m,
                        speed_mps: v.speed_mps,
                    });
                }
            }
            self.predicted_accel.clear();
            self.predicted_accel.resize(self.predicted.len(), 0.0);
            let predicted_scene = Scene {
                vehicles: &self.predicted,
                cycle: scene.cycle + u64::from(step),
            };
            self.primary
                .decide(&predicted_scene, &mut self.predicted_accel)?;
            let mut k = 0;
            for (i, &inside) in self.in_scene_before.iter().enumerate() {
                self.accel_by_vehicle[i] = if inside {
                    k += 1;
                    self.predicted_accel[k - 1]
                } else {
                    0.0
                };
            }
            let report = self.model.step(&self.accel_by_vehicle);
            let poses = self.model.poses();
            for i in 0..n {
                if !self.in_scene_before[i] {
                    continue;
                }
                for j in i + 1..n {
                    if self.in_scene_before[j]
                        && inflated_bodies_overlap(
                            &poses[i],
                            &poses[j],
                            self.config.extra_length_m,
                            self.config.extra_width_m,
                        )
                    {
                        return Ok(Some(step));
                    }
                }
            }
            if report.outcome.is_some() {
                break;
            }
        }
        Ok(None)
    }
}

impl<P: Controller> Controller for Shield<P> {
    /// The primary's name: the shield is transparent when it lets the primary decide.
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn reset(&mut self) {
        self.primary.reset();
        self.refusing = None;
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        if let Some(reason) = &self.refusing {
            let involved = scene
                .vehicles
                .iter()
                .any(|v| self.refused_keys.contains(&v.key));
            if involved {
                return Err(ControlError::CannotServe(reason.clone()));
            }
            self.refusing = None;
        }
        let info = self.primary.decide(scene, accel_mps2)?;
        if let Some(step) = self.predicted_collision(scene)? {
            let reason = format!(
                "{} predicted a collision {:.1} s ahead at cycle {}; the next controller serves the rest of the episode",
                self.primary.name(),
                f64::from(step) * crate::scenario::params::DT_S,
                scene.cycle
            );
            self.refusing = Some(reason.clone());
            self.refused_keys.clear();
            self.refused_keys
                .extend(scene.vehicles.iter().take(MAX_VEHICLES).map(|v| v.key));
            return Err(ControlError::CannotServe(reason));
        }
        Ok(info)
    }
}

/// Two controllers in a chain: the first decides when it can, else the second.
pub struct Fallback<A, B> {
    first: A,
    second: B,
    name: String,
    handovers: u64,
}

impl<A: Controller, B: Controller> Fallback<A, B> {
    /// `first`, falling back to `second` on any error, known as `name`.
    pub fn new(name: &str, first: A, second: B) -> Self {
        Self {
            first,
            second,
            name: name.to_string(),
            handovers: 0,
        }
    }

    /// Cycles the second controller decided since construction.
    pub fn handovers(&self) -> u64 {
        self.handovers
    }
}

impl<A: Controller, B: Controller> Controller for Fallback<A, B> {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.first.reset();
        self.second.reset();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        match self.first.decide(scene, accel_mps2) {
            Ok(info) => Ok(info),
            Err(_) => {
                self.handovers += 1;
                self.second.decide(scene, accel_mps2)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::cruise::Cruise;
    use crate::scenario::{EpisodeSpec, Route};

    /// Cruise (everyone to 10 m/s) is memoryless and collides on every paper episode.
    #[test]
    fn the_shield_refuses_a_controller_heading_for_a_collision_and_stays_refusing() {
        let spec = EpisodeSpec::generate(1_000_000);
        let scene = crate::control::initial_scene(&spec);
        let mut shield = Shield::new(Cruise, &WorldParams::default(), ShieldConfig::default());
        let mut out = vec![0.0; scene.len()];
        let err = shield.decide(
            &Scene {
                vehicles: &scene,
                cycle: 0,
            },
            &mut out,
        );
        assert!(matches!(err, Err(ControlError::CannotServe(_))), "{err:?}");
        assert!(shield.refusing().is_some());
        // A lone vehicle is safe, but the refusal sticks while a vehicle of the refused
        // scene (key 0 here) is still there, until reset.
        let lone = [SceneVehicle {
            key: 0,
            route: Route::DU,
            s_m: 20.0,
            speed_mps: 5.0,
        }];
        assert!(shield
            .decide(
                &Scene {
                    vehicles: &lone,
                    cycle: 1
                },
                &mut out[..1]
            )
            .is_err());
        shield.reset();
        assert!(shield
            .decide(
                &Scene {
                    vehicles: &lone,
                    cycle: 2
                },
                &mut out[..1]
            )
            .is_ok());
        // Once every vehicle of a refused scene has left, new vehicles are served again.
        assert!(shield
            .decide(
                &Scene {
                    vehicles: &scene,
                    cycle: 3
                },
                &mut out
            )
            .is_err());
        let newcomer = [SceneVehicle { key: 42, ..lone[0] }];
        assert!(shield
            .decide(
                &Scene {
                    vehicles: &newcomer,
                    cycle: 4
                },
                &mut out[..1]
            )
            .is_ok());
    }

    #[test]
    fn fallback_uses_the_second_controller_when_the_first_refuses() {
        let spec = EpisodeSpec::generate(1_000_001);
        let params = WorldParams {
            max_steps: 600,
            ..WorldParams::default()
        };
        let shield = Shield::new(Cruise, &params, ShieldConfig::default());
        let mut chain = Fallback::new(
            "cruise-shielded",
            shield,
            crate::control::fcfs::Fcfs::default(),
        );
        let mut sim = Simulator::new(params);
        sim.reset(&spec);
        let mut scene = Vec::new();
        let mut out = Vec::new();
        let mut accel = vec![0.0; spec.vehicles.len()];
        while sim.outcome().is_none() {
            scene.clear();
            scene.extend(
                sim.vehicles()
                    .iter()
                    .filter(|v| v.in_scene)
                    .map(|v| SceneVehicle {
                        key: v.slot,
                        route: v.route,
                        s_m: v.s_m,
                        speed_mps: v.speed_mps,
                    }),
            );
            out.clear();
            out.resize(scene.len(), 0.0);
            chain
                .decide(
                    &Scene {
                        vehicles: &scene,
                        cycle: u64::from(sim.steps()),
                    },
                    &mut out,
                )
                .expect("fcfs serves");
            for (v, a) in scene.iter().zip(&out) {
                accel[v.key] = *a;
            }
            sim.step(&accel);
        }
        assert_eq!(sim.outcome(), Some(crate::scenario::Outcome::Success));
        assert!(chain.handovers() > 0);
    }
}

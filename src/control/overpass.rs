//! `overpass`: the physical limit (Dresner and Stone's "overpass"; docs/scenario.md, "Reference
//! controllers for open traffic"). Vehicles of different entrances ignore each other, as if
//! each entrance had its own level; vehicles of one entrance follow each other in their
//! approach lane by the reference rule with a one-cycle reaction (`t_r = 0.1 s`), heading
//! for 10 m/s. Run it with the open-traffic simulator's collision test between different
//! entrances switched off (its registry entry does): no controller can have less delay.

use super::following::{FollowingRule, LaneScope};
use super::{ControlError, Controller, DecisionInfo, Scene};
use crate::scenario::params::SPEED_MAX_MPS;

/// The overpass controller.
#[derive(Debug, Clone)]
pub struct Overpass {
    rule: FollowingRule,
}

impl Default for Overpass {
    fn default() -> Self {
        Self {
            rule: FollowingRule::automated(),
        }
    }
}

impl Controller for Overpass {
    fn name(&self) -> &str {
        "overpass"
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        super::following::check_command_slots(scene, accel_mps2)?;
        for (i, a) in accel_mps2.iter_mut().enumerate() {
            *a =
                self.rule
                    .accel_in_lane_mps2(scene.vehicles, i, SPEED_MAX_MPS, LaneScope::Approach);
        }
        Ok(DecisionInfo::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::open_traffic::run_controller;
    use crate::control::simulator_scene;
    use crate::scenario::traffic::{Demand, TrafficConfig};
    use crate::scenario::{EpisodeSpec, InitialVehicle, Outcome, Route, Simulator, WorldParams};

    #[test]
    fn a_lane_of_vehicles_follows_without_touching_and_all_pass() {
        // Four vehicles on the south approach closing in on a slow front one: the paper-episode
        // simulator (same entrance only, so the collision test applies fully).
        let routes = [Route::DU, Route::DL, Route::DR, Route::DU];
        let spec = EpisodeSpec {
            seed: 5,
            vehicles: routes
                .iter()
                .enumerate()
                .map(|(k, &route)| InitialVehicle {
                    slot: k,
                    route,
                    s: 40.0 - 13.0 * k as f64,
                    v: if k == 0 { 2.0 } else { 6.0 },
                })
                .collect(),
        };
        let mut sim = Simulator::new(WorldParams::default());
        sim.reset(&spec);
        let mut c = Overpass::default();
        let mut scene = Vec::new();
        let mut accel = vec![0.0; 4];
        while sim.outcome().is_none() {
            simulator_scene(sim.vehicles(), &mut scene);
            let view = Scene {
                vehicles: &scene,
                cycle: u64::from(sim.steps()),
            };
            let mut out = vec![0.0; scene.len()];
            c.decide(&view, &mut out).unwrap();
            accel.iter_mut().for_each(|a| *a = 0.0);
            for (v, a) in scene.iter().zip(&out) {
                accel[v.key] = *a;
            }
            sim.step(&accel);
        }
        assert_eq!(sim.outcome(), Some(Outcome::Success));
    }

    #[test]
    fn open_traffic_without_cross_entrance_collisions_serves_everyone_with_little_delay() {
        let mut config = TrafficConfig::new(Demand::new(2400.0).unwrap(), 3);
        config.warmup_s = 60.0;
        config.window_s = 600.0;
        config.cross_entrance_collisions = false;
        let log = run_controller(&mut Overpass::default(), config, |_, _| {}).unwrap();
        assert!(log.collisions.is_empty(), "{:?}", log.collisions.first());
        assert!(log.deadlock.is_none());
        let measured: Vec<_> = log.vehicles.iter().filter(|r| r.measured).collect();
        assert!(measured.len() > 300);
        assert!(measured.iter().all(|r| r.served()));
        let mean = measured.iter().filter_map(|r| r.delay_s()).sum::<f64>() / measured.len() as f64;
        assert!((0.0..3.0).contains(&mean), "mean delay {mean}");
    }
}

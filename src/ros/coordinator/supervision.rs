//! The safety supervisor in the coordinator: after the deciding chain link and before the
//! output clamp, every cycle, whoever decided (`control::supervisor`, docs/supervisor.md).
//! It runs inline on the cycle's own thread, so it adds its compute time to the cycle's
//! latency and nothing else; that time is read on the cycle's [`Clock`] and published.

use super::clock::Clock;
use super::latency::LatencyHistogram;
use crate::control::supervisor::{Supervisor, SupervisorConfig, SupervisorError};
use crate::control::Scene;

/// What the supervisor did in one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisedCycle {
    /// Vehicles checked.
    pub vehicles: u32,
    /// Commands replaced.
    pub replaced: u32,
    /// Of those, vehicles already outside the safe set (told to brake).
    pub unsafe_vehicles: u32,
    /// Keys of the vehicles whose commands were replaced, in scene order.
    pub replaced_keys: Vec<usize>,
    /// Compute time (s), on the cycle's clock.
    pub compute_s: f64,
}

/// The coordinator's supervisor: one per session, reset with the chain between episodes.
#[derive(Debug, Clone)]
pub struct CycleSupervisor {
    supervisor: Supervisor,
}

impl CycleSupervisor {
    /// A supervisor keeping the property under `config`'s noise bound.
    pub fn new(config: SupervisorConfig) -> Result<Self, SupervisorError> {
        Ok(Self {
            supervisor: Supervisor::new(config)?,
        })
    }

    /// Forgets the pair orders (a new episode).
    pub fn reset(&mut self) {
        self.supervisor.reset();
    }

    /// The priority list after the last supervised cycle (keys, first = cleared first).
    pub fn priority_keys(&self) -> &[usize] {
        self.supervisor.priority_keys()
    }

    /// Says whether the controller that decided this cycle may hold vehicles in the box
    /// (see [`Supervisor::set_decider_may_stall`]).
    pub fn set_decider_may_stall(&mut self, may_stall: bool) {
        self.supervisor.set_decider_may_stall(may_stall);
    }

    /// Replaces, in place, every command of `accel_mps2` (one per scene vehicle) that
    /// would break the property; says what it did and how long it took.
    pub fn supervise(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
        clock: &dyn Clock,
    ) -> SupervisedCycle {
        let started = clock.now();
        let counts = self.supervisor.supervise(scene.vehicles, accel_mps2);
        let compute_s = clock.now().saturating_duration_since(started).as_secs_f64();
        SupervisedCycle {
            vehicles: counts.vehicles,
            replaced: counts.replaced,
            unsafe_vehicles: counts.unsafe_vehicles,
            replaced_keys: self.supervisor.interventions().last_replaced_keys.clone(),
            compute_s,
        }
    }
}

/// A session's supervisor figures, bounded (a histogram of compute times).
#[derive(Debug, Clone, Default)]
pub struct SupervisorSummary {
    /// Cycles supervised.
    pub cycles: u64,
    /// Of those, cycles in which a command was replaced.
    pub cycles_with_intervention: u64,
    /// Commands replaced.
    pub replaced: u64,
    /// Vehicle-cycles outside the safe set.
    pub unsafe_vehicle_cycles: u64,
    /// Compute time per supervised cycle (s).
    pub compute: LatencyHistogram,
}

impl SupervisorSummary {
    /// Counts one supervised cycle.
    pub fn add(&mut self, cycle: &SupervisedCycle) {
        self.cycles += 1;
        self.cycles_with_intervention += u64::from(cycle.replaced > 0);
        self.replaced += u64::from(cycle.replaced);
        self.unsafe_vehicle_cycles += u64::from(cycle.unsafe_vehicles);
        self.compute.add(cycle.compute_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::ros::coordinator::clock::ManualClock;
    use crate::scenario::Route;

    #[test]
    fn a_vehicle_driven_into_a_stopped_leader_is_braked_and_counted() {
        let mut s = CycleSupervisor::new(SupervisorConfig::default()).unwrap();
        // Two vehicles in one lane: the follower at 10 m/s, 12 m behind a stopped leader.
        let vehicles = [
            SceneVehicle {
                key: 4,
                route: Route::DL,
                s_m: 30.0,
                speed_mps: 0.0,
            },
            SceneVehicle {
                key: 9,
                route: Route::DL,
                s_m: 18.0,
                speed_mps: 10.0,
            },
        ];
        let scene = Scene {
            vehicles: &vehicles,
            cycle: 0,
        };
        let mut accel = [0.0, 5.0];
        let clock = ManualClock::new(0);
        let done = s.supervise(&scene, &mut accel, &clock);
        // The follower cannot stop behind the leader any more (outside the property): it
        // brakes and is counted unsafe, and the leader pulls away (the recovery rule).
        assert_eq!(
            (done.vehicles, done.replaced, done.unsafe_vehicles),
            (2, 2, 1),
            "{done:?}"
        );
        assert_eq!(done.replaced_keys, vec![4, 9]);
        assert!(accel[1] < 0.0, "{accel:?}");
        assert!(accel[0] > 0.0, "{accel:?}");
        assert_eq!(done.compute_s, 0.0, "a manual clock does not move");
    }
}

//! Behaviour of `fcfs` on crafted scenes and on evaluation episodes.

use super::*;
use crate::control::simulator_scene;
use crate::scenario::{EpisodeSpec, InitialVehicle, Outcome, Simulator, WorldParams};

/// Runs one episode with `fcfs` on the simulator directly; returns (outcome, steps).
fn run(spec: &EpisodeSpec, params: WorldParams, fcfs: &mut Fcfs) -> (Outcome, u32) {
    let mut sim = Simulator::new(params);
    sim.reset(spec);
    fcfs.reset();
    let mut scene = Vec::new();
    let mut cmd = Vec::new();
    let mut full = vec![0.0; spec.vehicles.len()];
    loop {
        simulator_scene(sim.vehicles(), &mut scene);
        cmd.clear();
        cmd.resize(scene.len(), 0.0);
        fcfs.decide(
            &Scene {
                vehicles: &scene,
                cycle: sim.steps() as u64,
            },
            &mut cmd,
        )
        .unwrap();
        for (c, v) in cmd.iter().zip(&scene) {
            full[v.key] = *c;
        }
        if let Some(o) = sim.step(&full).outcome {
            return (o, sim.steps());
        }
    }
}

#[test]
fn a_lone_vehicle_drives_at_full_acceleration() {
    let spec = EpisodeSpec {
        seed: 1,
        vehicles: vec![InitialVehicle {
            slot: 0,
            route: Route::DL,
            s: 30.0,
            v: 6.0,
        }],
    };
    let (o, steps) = run(
        &spec,
        WorldParams::default().prior_model(),
        &mut Fcfs::default(),
    );
    assert_eq!(o, Outcome::Success);
    assert_eq!(steps, crate::scenario::free_flow_bound(&spec));
}

#[test]
fn crossing_vehicles_take_turns() {
    // Two vehicles that would meet in the box at full acceleration.
    let spec = EpisodeSpec {
        seed: 2,
        vehicles: vec![
            InitialVehicle {
                slot: 0,
                route: Route::DU,
                s: 30.0,
                v: 7.0,
            },
            InitialVehicle {
                slot: 1,
                route: Route::LR,
                s: 30.0,
                v: 7.0,
            },
        ],
    };
    let mut f = Fcfs::default();
    let (o, steps) = run(&spec, WorldParams::default(), &mut f);
    assert_eq!(o, Outcome::Success);
    assert!(steps > crate::scenario::free_flow_bound(&spec));
}

#[test]
fn noisy_evaluation_episodes_end_without_collision_or_timeout() {
    let mut f = Fcfs::default();
    let mut total = 0u64;
    let mut bound = 0u64;
    for seed in 1_000_000..1_001_000u64 {
        let spec = EpisodeSpec::generate(seed);
        let (o, steps) = run(&spec, WorldParams::default(), &mut f);
        assert_eq!(
            o,
            Outcome::Success,
            "seed {seed}: {o:?} after {steps} steps"
        );
        total += steps as u64;
        bound += crate::scenario::free_flow_bound(&spec) as u64;
    }
    eprintln!(
        "fcfs: mean length {:.2}, mean bound {:.2}, hand-overs {}",
        total as f64 / 1000.0,
        bound as f64 / 1000.0,
        f.handovers()
    );
}

/// `per_lane` vehicles on every approach, routes cycling through the entrance's three
/// (so several per route), 5.5 m apart (more than every geometric gap) from 2 m before the
/// box back, slowly rolling: a saturated approach.
fn queued_spec(per_lane: usize) -> EpisodeSpec {
    let mut vehicles = Vec::new();
    for (e, arm) in crate::scenario::Arm::ALL.iter().enumerate() {
        let routes: Vec<Route> = Route::ALL
            .iter()
            .copied()
            .filter(|r| r.entrance() == *arm)
            .collect();
        for k in 0..per_lane {
            vehicles.push(InitialVehicle {
                slot: vehicles.len(),
                route: routes[(k + e) % 3],
                s: crate::scenario::params::APPROACH_M - 2.0 - 5.5 * k as f64,
                v: 1.0,
            });
        }
    }
    EpisodeSpec { seed: 5, vehicles }
}

#[test]
fn thirty_two_queued_vehicles_get_through_without_collision() {
    // Eight per approach lane fill its 44 m (the most a lane holds), two or three per
    // route.
    let spec = queued_spec(8);
    assert_eq!(spec.vehicles.len(), 32);
    assert!(spec.vehicles.iter().all(|v| v.s >= 0.0));
    let mut f = Fcfs::default();
    let (o, steps) = run(&spec, WorldParams::default(), &mut f);
    assert_eq!(o, Outcome::Success, "after {steps} steps");
}

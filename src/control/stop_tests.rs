use super::*;
use crate::control::open_traffic::run_controller;
use crate::control::simulator_scene;
use crate::scenario::traffic::{Demand, TrafficConfig};
use crate::scenario::{EpisodeSpec, InitialVehicle, Outcome, Route, Simulator, WorldParams};

/// Runs an explicit initial state to its end; returns the outcome, the order in which keys
/// arrived at the line (stood in the stop zone), the order in which they were committed,
/// and whether every vehicle stood before entering the box.
fn run_episode(vehicles: &[(Route, f64, f64)]) -> (Option<Outcome>, Vec<usize>, Vec<usize>, bool) {
    let spec = EpisodeSpec {
        seed: 9,
        vehicles: vehicles
            .iter()
            .enumerate()
            .map(|(k, &(route, s, v))| InitialVehicle {
                slot: k,
                route,
                s,
                v,
            })
            .collect(),
    };
    let world = WorldParams {
        max_steps: 3000,
        ..Default::default()
    };
    let mut sim = Simulator::new(world);
    sim.reset(&spec);
    let mut c = AllWayStop::default();
    let (mut scene, mut arrived, mut committed) = (Vec::new(), Vec::new(), Vec::new());
    let mut stood = vec![false; vehicles.len()];
    let mut all_stood = true;
    let mut accel = vec![0.0; vehicles.len()];
    while sim.outcome().is_none() {
        simulator_scene(sim.vehicles(), &mut scene);
        for v in &scene {
            let gap = front_gap_m(v);
            if gap <= STOP_ZONE_M && gap > 0.0 && v.speed_mps < STOPPED_SPEED_MPS {
                stood[v.key] = true;
                if !arrived.contains(&v.key) {
                    arrived.push(v.key);
                }
            }
            if gap <= 0.0 && !stood[v.key] {
                all_stood = false;
            }
        }
        let mut out = vec![0.0; scene.len()];
        c.decide(
            &Scene {
                vehicles: &scene,
                cycle: u64::from(sim.steps()),
            },
            &mut out,
        )
        .unwrap();
        let mut now: Vec<usize> = c
            .committed_keys()
            .filter(|k| !committed.contains(k))
            .collect();
        // Several given the way in one cycle: list them in their order of arrival.
        now.sort_by_key(|k| arrived.iter().position(|a| a == k));
        committed.extend(now);
        accel.iter_mut().for_each(|a| *a = 0.0);
        for (v, a) in scene.iter().zip(&out) {
            accel[v.key] = *a;
        }
        sim.step(&accel);
    }
    (sim.outcome(), arrived, committed, all_stood)
}

#[test]
fn every_vehicle_stops_and_goes_in_order_of_arrival() {
    // One vehicle per entrance, all crossing or merging each other's paths, arriving at
    // different times; a second vehicle behind the first on D.
    let (outcome, arrived, committed, all_stood) = run_episode(&[
        (Route::DU, 30.0, 6.0),
        (Route::LR, 20.0, 6.0),
        (Route::UL, 25.0, 6.0),
        (Route::RD, 10.0, 6.0),
        (Route::DL, 15.0, 6.0),
    ]);
    assert_eq!(outcome, Some(Outcome::Success));
    assert!(all_stood, "a vehicle entered the box without stopping");
    assert_eq!(arrived.len(), 5);
    assert_eq!(committed.len(), 5);
    // Rights of way in exactly the order of arrival.
    assert_eq!(committed, arrived);
    // DL queued behind DU arrives after it.
    let rank = |k: usize| arrived.iter().position(|&a| a == k).unwrap();
    assert!(rank(4) > rank(0));
}

#[test]
fn open_traffic_at_moderate_flow_has_no_collision_and_serves_everyone() {
    let mut config = TrafficConfig::new(Demand::new(600.0).unwrap(), 4);
    config.warmup_s = 60.0;
    config.window_s = 600.0;
    let log = run_controller(&mut AllWayStop::default(), config, |_, _| {}).unwrap();
    assert!(log.collisions.is_empty(), "{:?}", log.collisions.first());
    assert!(log.deadlock.is_none());
    let measured: Vec<_> = log.vehicles.iter().filter(|r| r.measured).collect();
    assert!(measured.len() > 60, "{}", measured.len());
    assert!(measured.iter().all(|r| r.served()));
    // Everyone stops at least once: the stop is all-way.
    assert!(measured.iter().all(|r| r.stops >= 1));
}

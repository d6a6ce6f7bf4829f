//! Behaviour of the open-traffic simulator under simple command rules.

use super::*;
use crate::scenario::params::DT_S;
use crate::scenario::route::Route;
use std::collections::HashMap;

fn short_config(flow_vph: f64, seed: u64) -> TrafficConfig {
    let mut c = TrafficConfig::new(Demand::new(flow_vph).unwrap(), seed);
    c.warmup_s = 30.0;
    c.window_s = 300.0;
    c
}

/// Runs to the end with `rule(vehicle) -> command`; returns the log and every vehicle's noise
/// draws in order.
fn run(
    config: TrafficConfig,
    rule: impl Fn(&RoadVehicle) -> f64,
) -> (TrafficLog, HashMap<usize, Vec<f64>>) {
    let mut sim = TrafficSim::new(config);
    let mut noise: HashMap<usize, Vec<f64>> = HashMap::new();
    let mut accel = Vec::new();
    while !sim.finished() {
        accel.clear();
        accel.extend(sim.vehicles().iter().map(&rule));
        for (key, z) in sim.step(&accel).noise_z {
            noise.entry(key).or_default().push(z);
        }
    }
    (sim.into_log(), noise)
}

#[test]
fn same_seed_same_arrivals_and_noise_under_any_commands() {
    let config = short_config(1200.0, 11);
    let (fast, noise_fast) = run(config, |_| 5.0);
    let (slow, noise_slow) = run(config, |v| if v.s_m < 20.0 { 0.0 } else { 1.0 });
    let arrivals = |log: &TrafficLog| -> Vec<_> {
        log.vehicles
            .iter()
            .map(|r| (r.index, r.route, r.v0_mps, r.join_step))
            .collect()
    };
    assert_eq!(arrivals(&fast), arrivals(&slow));
    assert!(fast.vehicles.len() > 50);
    let mut compared = 0;
    for (key, a) in &noise_fast {
        let b = &noise_slow[key];
        let n = a.len().min(b.len());
        assert!(n > 10);
        assert_eq!(a[..n], b[..n], "vehicle {key}");
        compared += 1;
    }
    assert!(compared > 50);
    // A different seed gives different arrivals.
    let (other, _) = run(short_config(1200.0, 12), |_| 5.0);
    assert_ne!(arrivals(&fast), arrivals(&other));
}

#[test]
fn one_lane_full_speed_has_no_delay_and_counts_add_up() {
    let demand = Demand::with_shares(300.0, [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
    let mut config = TrafficConfig::new(demand, 3);
    config.warmup_s = 30.0;
    config.window_s = 600.0;
    config.world = config.world.prior_model();
    let (log, _) = run(config, |_| 5.0);
    assert!(log.collisions.is_empty() && log.deadlock.is_none());
    let measured: Vec<_> = log.vehicles.iter().filter(|r| r.measured).collect();
    assert!(measured.len() > 30);
    for r in &measured {
        assert_eq!(r.route, Route::DU);
        assert!(r.served());
        let d = r.delay_s().unwrap();
        // Without noise, a vehicle entering at v0 on arrival has no delay at all; one held
        // by the insertion rule or entering slower than v0 only a little.
        assert!((0.0..10.0).contains(&d), "delay {d}");
    }
    assert!(measured.iter().filter(|r| r.delay_s() == Some(0.0)).count() > measured.len() / 2);
    // Throughput: window passes ~ 300 veh/h * 600 s.
    assert!(
        (20..80).contains(&log.window_passes),
        "{}",
        log.window_passes
    );
}

#[test]
fn collisions_are_counted_removed_and_the_run_goes_on() {
    let config = short_config(2400.0, 5);
    let (log, _) = run(config, |_| 5.0);
    assert!(!log.collisions.is_empty());
    assert!(log.deadlock.is_none());
    let collided = log.vehicles.iter().filter(|r| r.collided).count();
    assert!(collided >= 2);
    for c in &log.collisions {
        let [a, b] = c.vehicles;
        assert!(a.key < b.key);
        assert!(log.vehicles[a.key].collided && log.vehicles[b.key].collided);
        assert!(!log.vehicles[a.key].served());
    }
    // Vehicles kept arriving and passing after the first collision.
    let first = log.collisions[0].step;
    assert!(log
        .vehicles
        .iter()
        .any(|r| r.pass_step.is_some_and(|p| p > first + 100)));
    // The overpass switch: no collisions between different entrances.
    let mut overpass = config;
    overpass.cross_entrance_collisions = false;
    let (log, _) = run(overpass, |_| 5.0);
    for c in &log.collisions {
        assert_eq!(
            c.vehicles[0].route.entrance(),
            c.vehicles[1].route.entrance()
        );
    }
}

#[test]
fn standing_traffic_deadlocks_after_the_grace_and_queues_grow() {
    let config = short_config(1800.0, 2);
    let brake = |v: &RoadVehicle| if v.s_m > 30.0 { -5.0 } else { 0.0 };
    let (log, _) = run(config, brake);
    let deadlock = log.deadlock.expect("deadlock");
    let first_entry = log.vehicles[0].entry_step.unwrap();
    assert_eq!(
        deadlock.step,
        first_entry + (DEADLOCK_S / DT_S).round() as u64
    );
    assert!(deadlock.vehicles_in_scene >= 4);
    assert!(log.vehicles.iter().all(|r| !r.served()));
    let mut grace = config;
    grace.deadlock_extra_s = 90.0;
    let (log, _) = run(grace, brake);
    assert_eq!(log.deadlock.unwrap().step, first_entry + 1500);
    let mut long = config;
    long.warmup_s = 0.0;
    long.deadlock_extra_s = 1000.0;
    let (log, _) = run(long, brake);
    assert!(log.longest_queue > 20, "{}", log.longest_queue);
    for r in &log.vehicles {
        if r.entry_step.is_some_and(|e| e > r.join_step) {
            assert!(r.stops >= 1, "{r:?}");
        }
    }
    assert!(log.vehicles.iter().filter(|r| r.stops >= 1).count() > 8);
}

#[test]
fn keys_are_arrival_indices_and_never_reused() {
    // Everyone holds its entry speed; the overpass switch leaves only rear-end collisions.
    let mut config = short_config(3000.0, 9);
    config.cross_entrance_collisions = false;
    let mut sim = TrafficSim::new(config);
    let mut seen_left = std::collections::HashSet::new();
    let mut accel = Vec::new();
    let mut max_scene = 0;
    while !sim.finished() {
        let keys: Vec<usize> = sim.vehicles().iter().map(|v| v.key).collect();
        for k in &keys {
            assert!(!seen_left.contains(k), "key {k} came back");
        }
        max_scene = max_scene.max(keys.len());
        accel.clear();
        accel.resize(sim.vehicles().len(), 0.0);
        let events = sim.step(&accel);
        seen_left.extend(events.passed);
        seen_left.extend(events.collided);
    }
    let log = sim.into_log();
    for (k, r) in log.vehicles.iter().enumerate() {
        assert_eq!(r.index, k);
    }
    // More than the episode simulator's 64 vehicles over the run, dozens at once.
    assert!(log.vehicles.len() > 64);
    assert!(max_scene > 10, "{max_scene}");
    assert!(log.deadlock.is_none());
}

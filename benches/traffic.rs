//! Open-traffic simulator throughput: steps per second with about 30 vehicles in the scene,
//! and the `fcfs` decide time on the same scenes as a reference. Run with
//! `cargo bench --bench traffic`.
//!
//! The scene is kept full by a high flow (9000 veh/h) of vehicles that all creep at 1.5 m/s
//! (command `(1.5 - v) / 1 s`), under the overpass switch so that crossing vehicles do not
//! remove each other: every approach lane then holds about 7 vehicles.

use crossway::control::fcfs::Fcfs;
use crossway::control::{Controller, Scene, SceneVehicle};
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use std::time::{Duration, Instant};

/// Creeping speed that packs the approach lanes (m/s).
const CREEP_MPS: f64 = 1.5;
/// Scenes smaller than this are not measured (the road is still filling).
const MIN_SCENE: usize = 25;
/// fcfs decides on one measured scene in this many.
const FCFS_EVERY: u64 = 10;

fn main() {
    let demand = Demand::new(9000.0).unwrap_or_else(|e| panic!("demand: {e}"));
    let mut config = TrafficConfig::new(demand, 1);
    config.cross_entrance_collisions = false;
    config.warmup_s = 0.0;
    config.window_s = 36_000.0;
    let mut sim = TrafficSim::new(config);
    let mut fcfs = Fcfs::default();
    let mut accel = Vec::new();
    let mut scene: Vec<SceneVehicle> = Vec::new();
    let mut fcfs_out = Vec::new();
    let (mut steps, mut vehicles, mut decisions) = (0u64, 0u64, 0u64);
    let (mut sim_time, mut fcfs_time) = (Duration::ZERO, Duration::ZERO);
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < 5.0 && !sim.finished() {
        accel.clear();
        accel.extend(sim.vehicles().iter().map(|v| CREEP_MPS - v.speed_mps));
        let n = sim.vehicles().len();
        let measured = n >= MIN_SCENE;
        // fcfs decides every tenth measured step (it is much slower than a step).
        if measured && steps % FCFS_EVERY == 0 {
            decisions += 1;
            crossway::eval::traffic::scene_of(sim.vehicles(), &mut scene);
            fcfs_out.clear();
            fcfs_out.resize(n, 0.0);
            let t = Instant::now();
            let _ = fcfs.decide(
                &Scene {
                    vehicles: &scene,
                    cycle: sim.step_index(),
                },
                &mut fcfs_out,
            );
            fcfs_time += t.elapsed();
        }
        let t = Instant::now();
        sim.step(&accel);
        if measured {
            sim_time += t.elapsed();
            steps += 1;
            vehicles += n as u64;
        }
    }
    if steps == 0 {
        println!("traffic: the scene never reached {MIN_SCENE} vehicles");
        return;
    }
    let mean_scene = vehicles as f64 / steps as f64;
    println!(
        "traffic simulator: {:.0} steps/s with {mean_scene:.1} vehicles in the scene on average ({steps} steps measured); fcfs decide on {decisions} of these scenes: {:.1} us mean",
        steps as f64 / sim_time.as_secs_f64(),
        fcfs_time.as_secs_f64() * 1e6 / decisions.max(1) as f64
    );
}

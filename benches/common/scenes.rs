//! Scenes the decision benchmarks time controllers on: dense synthetic 30-vehicle scenes
//! and the largest scenes of an fcfs run of open traffic at a high flow.

use crossway::control::fcfs::Fcfs;
use crossway::control::{Controller, Scene, SceneVehicle};
use crossway::eval::traffic::scene_of;
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crossway::scenario::{Arm, Route};
use rand::{Rng, SeedableRng};

/// Vehicles per benchmarked scene.
pub const SCENE_VEHICLES: usize = 30;
/// Scenes collected.
pub const SCENES: usize = 200;

/// Dense scenes of exactly `SCENE_VEHICLES` vehicles: on each approach six vehicles 7 m
/// apart (routes of that entrance drawn at random), and six more past the box, random speeds.
/// Open traffic on this road rarely holds more than about 26 vehicles at once.
pub fn dense_scenes() -> Vec<Vec<SceneVehicle>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    (0..SCENES)
        .map(|_| {
            let mut scene = Vec::with_capacity(SCENE_VEHICLES);
            for (e, arm) in Arm::ALL.iter().enumerate() {
                let routes: Vec<Route> = Route::ALL
                    .iter()
                    .copied()
                    .filter(|r| r.entrance() == *arm)
                    .collect();
                for k in 0..6 {
                    scene.push(SceneVehicle {
                        key: scene.len(),
                        route: routes[rng.random_range(0..routes.len())],
                        s_m: 42.0 - 7.0 * k as f64,
                        speed_mps: rng.random_range(0.0..10.0),
                    });
                }
                if e < 3 {
                    for _ in 0..2 {
                        let route = Route::ALL[rng.random_range(0..12)];
                        scene.push(SceneVehicle {
                            key: scene.len(),
                            route,
                            s_m: route.box_exit_s_m() + rng.random_range(0.0..25.0),
                            speed_mps: rng.random_range(5.0..10.0),
                        });
                    }
                }
            }
            scene
        })
        .collect()
}

/// The largest scenes (at least 12 vehicles) of an fcfs run at a high flow.
pub fn traffic_scenes() -> Vec<Vec<SceneVehicle>> {
    let demand = Demand::new(6000.0).unwrap_or_else(|e| panic!("{e}"));
    let mut config = TrafficConfig::new(demand, 3);
    config.warmup_s = 0.0;
    config.window_s = 1800.0;
    let mut sim = TrafficSim::new(config);
    let mut fcfs = Fcfs::default();
    let (mut scene, mut accel, mut out) = (Vec::new(), Vec::new(), Vec::new());
    while !sim.finished() && out.len() < SCENES {
        scene_of(sim.vehicles(), &mut scene);
        accel.clear();
        accel.resize(scene.len(), 0.0);
        if !scene.is_empty() {
            let view = Scene {
                vehicles: &scene,
                cycle: sim.step_index(),
            };
            if fcfs.decide(&view, &mut accel).is_err() {
                accel.fill(-5.0);
            }
        }
        if scene.len() >= 12 && sim.step_index().is_multiple_of(5) {
            out.push(scene.clone());
        }
        sim.step(&accel);
    }
    out
}

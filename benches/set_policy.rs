//! Benchmark of the set policy's real-time path: one whole decision (features + batched
//! forward + commands) for scenes of 30 vehicles taken from open traffic, beside the
//! eight-slot policy's decision on its eight-vehicle scenes in the same run (the reference
//! for a loaded machine). Each figure is given by the wall clock and by the thread's CPU
//! time, which leaves out the time the thread was preempted (`common/timing.rs`). Run with
//! `cargo bench --bench set_policy`.
//!
//! The set policy is the shipped `policies/traffic.json` when it loads, else a freshly
//! initialised one of the same sizes (the cost does not depend on the weights).

use crossway::control::fcfs::Fcfs;
use crossway::control::policy::set::{
    SetFeatures, SetPolicy, SetPolicyController, SetPolicyFile, POLICY_SET_SIZES,
};
use crossway::control::policy::PolicyController;
use crossway::control::{initial_scene, Controller, Scene, SceneVehicle};
use crossway::eval::traffic::scene_of;
use crossway::nn::SetSizes;
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crossway::scenario::{Arm, EpisodeSpec, Route, WorldParams};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::path::Path;

#[path = "common/timing.rs"]
mod timing;
use timing::{report, timed, Sample};

/// Vehicles per benchmarked scene.
const SCENE_VEHICLES: usize = 30;
/// Scenes collected.
const SCENES: usize = 200;
/// Timed decisions per controller.
const DECISIONS: usize = 20_000;

/// Dense scenes of exactly `SCENE_VEHICLES` vehicles: on each approach six vehicles 7 m
/// apart (routes of that entrance drawn at random), and six more past the box, random speeds.
/// Open traffic on this road rarely holds more than about 26 vehicles at once.
fn dense_scenes() -> Vec<Vec<SceneVehicle>> {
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
fn traffic_scenes() -> Vec<Vec<SceneVehicle>> {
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

fn time_decisions(ctrl: &mut dyn Controller, scenes: &[Vec<SceneVehicle>]) -> Vec<Sample> {
    let mut accel = vec![0.0; 64];
    for (k, s) in scenes.iter().cycle().take(2_000).enumerate() {
        let view = Scene {
            vehicles: s,
            cycle: k as u64,
        };
        let _ = ctrl.decide(&view, &mut accel[..s.len()]);
    }
    let mut samples = Vec::with_capacity(DECISIONS);
    for (k, s) in scenes.iter().cycle().take(DECISIONS).enumerate() {
        let view = Scene {
            vehicles: s,
            cycle: 2_000 + k as u64,
        };
        samples.push(timed(|| {
            let r = ctrl.decide(black_box(&view), &mut accel[..s.len()]);
            black_box((&r, &accel));
        }));
    }
    samples
}

/// Environment variable: `ENCODER,EMBED,HEAD` hidden sizes of a freshly initialised set
/// policy to time instead of the shipped file (the cost of wider networks before training
/// one, e.g. `CROSSWAY_BENCH_SET_SIZES=64,32,64 cargo bench --bench set_policy`).
const SIZES_VAR: &str = "CROSSWAY_BENCH_SET_SIZES";

/// The shipped `policies/traffic.json`, else a fresh policy of its sizes.
fn shipped_or_fresh(root: &Path, world: &WorldParams) -> SetPolicy {
    match SetPolicyFile::load(&root.join("policies/traffic.json"), world) {
        Ok(f) => {
            println!("set policy: policies/traffic.json");
            f.policy
        }
        Err(e) => {
            println!("set policy: freshly initialised ({e})");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            SetPolicy::new(-0.7, &mut rng).unwrap_or_else(|e| panic!("{e}"))
        }
    }
}

/// A fresh set policy of the hidden sizes `ENCODER,EMBED,HEAD`.
fn fresh_of_sizes(text: &str) -> SetPolicy {
    let n: Vec<usize> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse()
                .unwrap_or_else(|e| panic!("{SIZES_VAR}={text}: {e}"))
        })
        .collect();
    let [encoder_hidden, embed, head_hidden] = n[..] else {
        panic!("{SIZES_VAR}={text}: give three sizes, ENCODER,EMBED,HEAD");
    };
    println!("set policy: freshly initialised, encoder {encoder_hidden} -> {embed}, head {head_hidden} x 2");
    let sizes = SetSizes {
        encoder_hidden,
        embed,
        head_hidden,
        ..POLICY_SET_SIZES
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    SetPolicy::with_sizes(sizes, -0.7, &mut rng).unwrap_or_else(|e| panic!("{e}"))
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let world = WorldParams::default();
    let policy = match std::env::var(SIZES_VAR) {
        Ok(sizes) => fresh_of_sizes(&sizes),
        Err(_) => shipped_or_fresh(root, &world),
    };
    let scenes = dense_scenes();
    let real = traffic_scenes();
    let real_mean = real.iter().map(|s| s.len()).sum::<usize>() as f64 / real.len().max(1) as f64;
    let eight: Vec<Vec<SceneVehicle>> = (0..SCENES as u64)
        .map(|k| initial_scene(&EpisodeSpec::generate(2_000_000 + k)))
        .collect();
    let mut eight_slot = PolicyController::load(&root.join("policies/ma-ppo.json"), &world)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut set = SetPolicyController::new(policy);
    // Interleave the two so both see the same machine load.
    let mut set_times = Vec::new();
    let mut slot_times = Vec::new();
    let mut set_on_eight_times = Vec::new();
    let mut set_real_times = Vec::new();
    for _ in 0..3 {
        set_times.extend(time_decisions(&mut set, &scenes));
        set_real_times.extend(time_decisions(&mut set, &real));
        slot_times.extend(time_decisions(&mut eight_slot, &eight));
        set_on_eight_times.extend(time_decisions(&mut set, &eight));
    }
    report(
        &format!("set policy decide, dense {SCENE_VEHICLES}-vehicle scenes"),
        &set_times,
    );
    report(
        &format!(
            "set policy decide, open traffic (mean {real_mean:.1} veh, {} scenes)",
            real.len()
        ),
        &set_real_times,
    );
    report(
        "set policy decide, paper's 8-vehicle scenes",
        &set_on_eight_times,
    );
    let mut features = SetFeatures::default();
    let mut features_times = Vec::with_capacity(DECISIONS);
    for (k, s) in scenes.iter().cycle().take(DECISIONS).enumerate() {
        features_times.push(timed(|| {
            features.build(black_box(s), k as u64);
            black_box(&features);
        }));
    }
    report(
        &format!("  of which features, dense {SCENE_VEHICLES}-vehicle scenes"),
        &features_times,
    );
    report(
        "eight-slot policy decide, paper's 8-vehicle scenes",
        &slot_times,
    );
}

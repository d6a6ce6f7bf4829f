//! The supervisor's time per cycle with 8 vehicles (paper episodes, the policy deciding)
//! and with 30 (dense random scenes that have the property, everyone commanded to full
//! acceleration), beside the policy's own decision time in the same run. One core, noise
//! c1 = 1/30. Run with `cargo bench --bench supervisor`.

use crossway::control::policy::PolicyController;
use crossway::control::supervisor::{Supervisor, SupervisorConfig};
use crossway::control::{simulator_scene, Controller, Scene, SceneVehicle};
use crossway::scenario::dynamics::step_prior;
use crossway::scenario::{EpisodeSpec, Route, Simulator, WorldParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn report(name: &str, mut samples_s: Vec<f64>) -> (f64, f64) {
    samples_s.sort_by(f64::total_cmp);
    let (p50, p99) = (percentile(&samples_s, 0.5), percentile(&samples_s, 0.99));
    println!(
        "{name:<44} p50 {:>8.2} us   p99 {:>8.2} us   max {:>9.2} us   (n = {})",
        p50 * 1e6,
        p99 * 1e6,
        samples_s[samples_s.len() - 1] * 1e6,
        samples_s.len()
    );
    (p50, p99)
}

/// Paper episodes under the supervised policy: (policy decision times, supervisor times).
fn eight_vehicles(policy_path: &str, episodes: u64) -> (Vec<f64>, Vec<f64>) {
    let world = WorldParams::default();
    let mut policy = match PolicyController::load(std::path::Path::new(policy_path), &world) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("supervisor bench: cannot load {policy_path}: {e}");
            std::process::exit(1);
        }
    };
    let mut sup = Supervisor::new(SupervisorConfig::for_world(&world)).expect("sound default");
    let mut sim = Simulator::new(world);
    let (mut t_policy, mut t_sup) = (Vec::new(), Vec::new());
    let mut scene = Vec::new();
    let mut accel = Vec::new();
    let mut by_slot = vec![0.0; 8];
    for seed in 1_000_000..1_000_000 + episodes {
        sim.reset(&EpisodeSpec::generate(seed));
        sup.reset();
        while sim.outcome().is_none() {
            simulator_scene(sim.vehicles(), &mut scene);
            accel.clear();
            accel.resize(scene.len(), 0.0);
            let s = Scene {
                vehicles: &scene,
                cycle: u64::from(sim.steps()),
            };
            let t0 = Instant::now();
            if policy.decide(&s, &mut accel).is_err() {
                break;
            }
            let t1 = Instant::now();
            sup.supervise(&scene, &mut accel);
            let t2 = Instant::now();
            if scene.len() == 8 {
                t_policy.push((t1 - t0).as_secs_f64());
                t_sup.push((t2 - t1).as_secs_f64());
            }
            by_slot.iter_mut().for_each(|a| *a = 0.0);
            for (v, a) in scene.iter().zip(&accel) {
                by_slot[v.key] = *a;
            }
            sim.step(&by_slot);
        }
    }
    (t_policy, t_sup)
}

/// A dense random scene of up to `n` vehicles that has the property (vehicles drawn one at
/// a time on random routes and positions, kept when the scene keeps it).
fn dense_scene(rng: &mut ChaCha8Rng, checker: &mut Supervisor, n: usize) -> Vec<SceneVehicle> {
    let mut scene = Vec::new();
    let mut key = 0;
    // Dense scenes with the property are rare: give up after a bounded number of draws.
    for _ in 0..20_000 {
        if scene.len() >= n {
            break;
        }
        key += rng.random_range(1..9);
        let route = Route::ALL[rng.random_range(0..12)];
        scene.push(SceneVehicle {
            key,
            route,
            s_m: rng.random_range(0.0..route.passed_s_m()),
            speed_mps: rng.random_range(0.0..10.0),
        });
        if !checker.violations(&scene).is_empty() {
            scene.pop();
        }
    }
    scene
}

/// Supervisor times over cycles with `n - 2` to `n` vehicles, everyone asking for +5 m/s^2.
fn dense(n: usize, scenes: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let config = SupervisorConfig::default();
    let mut checker = Supervisor::new(config).expect("sound default");
    let mut sup = Supervisor::new(config).expect("sound default");
    let mut samples = Vec::new();
    let mut accel = Vec::new();
    for _ in 0..scenes {
        let mut scene = dense_scene(&mut rng, &mut checker, n);
        sup.reset();
        for _ in 0..60 {
            accel.clear();
            accel.resize(scene.len(), 5.0);
            let t0 = Instant::now();
            sup.supervise(&scene, &mut accel);
            let dt = t0.elapsed().as_secs_f64();
            if scene.len() + 2 >= n {
                samples.push(dt);
            }
            for (v, &a) in scene.iter_mut().zip(&accel) {
                (v.s_m, v.speed_mps) = step_prior(v.s_m, v.speed_mps, a);
            }
            scene.retain(|v| v.s_m < v.route.passed_s_m());
        }
    }
    samples
}

fn main() {
    let policy_path =
        std::env::var("SUPERVISOR_BENCH_POLICY").unwrap_or_else(|_| "policies/ma-ppo.json".into());
    // Warm-up.
    let _ = eight_vehicles(&policy_path, 5);
    let (t_policy, t_sup8) = eight_vehicles(&policy_path, 200);
    let (p50_policy, p99_policy) = report("policy decision, 8 vehicles", t_policy);
    let (p50_8, p99_8) = report("supervisor, 8 vehicles (paper episodes)", t_sup8);
    let (p50_30, p99_30) = report("supervisor, 28-30 vehicles (dense scenes)", dense(30, 40));
    println!(
        "supervisor / policy: p50 {:.1}x, p99 {:.1}x at 8 vehicles; 30 vehicles p50 {:.1}x, p99 {:.1}x the policy's",
        p50_8 / p50_policy,
        p99_8 / p99_policy,
        p50_30 / p50_policy,
        p99_30 / p99_policy
    );
}

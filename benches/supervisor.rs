//! The supervisor's time per cycle with 8 vehicles (paper episodes, the policy deciding)
//! and with up to 30 (open traffic at 6000 veh/h, well past capacity, everyone commanded to
//! full acceleration as `cruise` does, so the supervisor alone keeps order), beside the
//! policy's own decision time in the same run. One core, noise c1 = 1/30. Run with
//! `cargo bench --bench supervisor`.

use crossway::control::policy::PolicyController;
use crossway::control::supervisor::{Supervisor, SupervisorConfig};
use crossway::control::{simulator_scene, Controller, Scene};
use crossway::eval::traffic::scene_of;
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crossway::scenario::{EpisodeSpec, Simulator, WorldParams};
use std::time::Instant;

/// Open-traffic flows of the dense scenes (veh/h), 30 minutes each: from near the
/// supervised cruise's capacity to well past it, scenes of 10 to 40 vehicles.
const DENSE_FLOWS_VPH: [f64; 3] = [3000.0, 3600.0, 4200.0];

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

/// Supervisor times per cycle of open traffic at `flow_vph` under supervised `cruise`, for
/// `seconds` of simulated time after a warm-up, with the scene size of each cycle.
fn open_traffic(flow_vph: f64, seconds: f64) -> Vec<(usize, f64)> {
    let demand = match Demand::new(flow_vph) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("supervisor bench: {e}");
            std::process::exit(1);
        }
    };
    let mut config = TrafficConfig::new(demand, 7);
    config.warmup_s = 120.0;
    config.window_s = seconds;
    let mut sim = TrafficSim::new(config.clone());
    let mut sup =
        Supervisor::new(SupervisorConfig::for_world(&config.world)).expect("sound default");
    let mut scene = Vec::new();
    let mut accel = Vec::new();
    let mut samples = Vec::new();
    let start = config.window_start_step();
    let end = config.window_end_step();
    while !sim.finished() && sim.step_index() < end {
        scene_of(sim.vehicles(), &mut scene);
        accel.clear();
        accel.resize(scene.len(), 5.0);
        let t0 = Instant::now();
        sup.supervise(&scene, &mut accel);
        let dt = t0.elapsed().as_secs_f64();
        if sim.step_index() >= start {
            samples.push((scene.len(), dt));
        }
        sim.step(&accel);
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
    let mut dense = Vec::new();
    for flow_vph in DENSE_FLOWS_VPH {
        dense.extend(open_traffic(flow_vph, 1800.0));
    }
    let largest = dense.iter().map(|&(n, _)| n).max().unwrap_or(0);
    println!("open traffic at {DENSE_FLOWS_VPH:?} veh/h, supervised cruise: {} cycles, at most {largest} vehicles", dense.len());
    for (lo, hi) in [(8, 15), (16, 23), (24, 27), (31, 40)] {
        let bucket: Vec<f64> = dense
            .iter()
            .filter(|&&(n, _)| (lo..=hi).contains(&n))
            .map(|&(_, t)| t)
            .collect();
        if !bucket.is_empty() {
            report(&format!("supervisor, {lo}-{hi} vehicles (open traffic)"), bucket);
        }
    }
    let top: Vec<f64> = dense
        .iter()
        .filter(|&&(n, _)| (28..=30).contains(&n))
        .map(|&(_, t)| t)
        .collect();
    if top.is_empty() {
        eprintln!("supervisor bench: no open-traffic cycle with 28 to 30 vehicles");
        std::process::exit(1);
    }
    let (p50_30, p99_30) = report("supervisor, 28-30 vehicles (open traffic)", top);
    println!(
        "supervisor / policy: p50 {:.1}x, p99 {:.1}x at 8 vehicles; 28-30 vehicles p50 {:.1}x, p99 {:.1}x the policy's",
        p50_8 / p50_policy,
        p99_8 / p99_policy,
        p50_30 / p50_policy,
        p99_30 / p99_policy
    );
}

//! The supervisor's time per cycle with 8 vehicles (paper episodes, the policy deciding)
//! and with up to 30 and more (open traffic from 3000 to 4200 veh/h, around and past the
//! supervised cruise's capacity, everyone commanded to full acceleration as `cruise` does,
//! so the supervisor alone keeps order), beside the policy's own decision time in the same
//! run. One core, noise c1 = 1/30. Each figure is given twice: wall clock, and the thread's
//! CPU time (`CLOCK_THREAD_CPUTIME_ID`), which leaves out the time the thread was preempted
//! on a loaded machine. Run with `cargo bench --bench supervisor`.

use crossway::control::policy::PolicyController;
use crossway::control::supervisor::{Supervisor, SupervisorConfig};
use crossway::control::{simulator_scene, Controller, Scene};
use crossway::eval::traffic::scene_of;
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crossway::scenario::{EpisodeSpec, Simulator, WorldParams};

#[path = "common/timing.rs"]
mod timing;
use timing::{report, timed, Sample};

/// Open-traffic flows of the dense scenes (veh/h), 30 minutes each: from near the
/// supervised cruise's capacity to well past it, scenes of 10 to 40 vehicles.
const DENSE_FLOWS_VPH: [f64; 3] = [3000.0, 3600.0, 4200.0];

/// Paper episodes under the supervised policy: (policy decision times, supervisor times).
fn eight_vehicles(policy_path: &str, episodes: u64) -> (Vec<Sample>, Vec<Sample>) {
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
            let mut failed = false;
            let tp = timed(|| failed = policy.decide(&s, &mut accel).is_err());
            if failed {
                break;
            }
            let ts = timed(|| {
                sup.supervise(&scene, &mut accel);
            });
            if scene.len() == 8 {
                t_policy.push(tp);
                t_sup.push(ts);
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
fn open_traffic(flow_vph: f64, seconds: f64) -> Vec<(usize, Sample)> {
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
    let mut sim = TrafficSim::new(config);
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
        let t = timed(|| {
            sup.supervise(&scene, &mut accel);
        });
        if sim.step_index() >= start {
            samples.push((scene.len(), t));
        }
        sim.step(&accel);
    }
    samples
}

/// The samples of scenes of `lo..=hi` vehicles.
fn bucket(samples: &[(usize, Sample)], lo: usize, hi: usize) -> Vec<Sample> {
    samples
        .iter()
        .filter(|&&(n, _)| (lo..=hi).contains(&n))
        .map(|&(_, t)| t)
        .collect()
}

fn main() {
    let policy_path =
        std::env::var("SUPERVISOR_BENCH_POLICY").unwrap_or_else(|_| "policies/ma-ppo.json".into());
    // Warm-up.
    let _ = eight_vehicles(&policy_path, 5);
    let (t_policy, t_sup8) = eight_vehicles(&policy_path, 200);
    let (_, policy) = report("policy decision, 8 vehicles", &t_policy);
    let (_, sup8) = report("supervisor, 8 vehicles (paper episodes)", &t_sup8);
    let mut dense = Vec::new();
    for flow_vph in DENSE_FLOWS_VPH {
        dense.extend(open_traffic(flow_vph, 1800.0));
    }
    let largest = dense.iter().map(|&(n, _)| n).max().unwrap_or(0);
    println!(
        "open traffic at {DENSE_FLOWS_VPH:?} veh/h, supervised cruise: {} cycles, at most {largest} vehicles",
        dense.len()
    );
    for (lo, hi) in [(8, 15), (16, 23), (24, 27), (31, 40)] {
        let b = bucket(&dense, lo, hi);
        if !b.is_empty() {
            report(&format!("supervisor, {lo}-{hi} vehicles"), &b);
        }
    }
    let top = bucket(&dense, 28, 30);
    if top.is_empty() {
        eprintln!("supervisor bench: no open-traffic cycle with 28 to 30 vehicles");
        std::process::exit(1);
    }
    let (_, sup30) = report("supervisor, 28-30 vehicles", &top);
    println!(
        "supervisor / policy (cpu): p50 {:.1}x, p99 {:.1}x at 8 vehicles; 28-30 vehicles p50 {:.1}x, p99 {:.1}x the policy's",
        sup8.p50_s / policy.p50_s,
        sup8.p99_s / policy.p99_s,
        sup30.p50_s / policy.p50_s,
        sup30.p99_s / policy.p99_s
    );
}

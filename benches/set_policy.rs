//! Benchmark of the set policy's real-time path: one whole decision (features + batched
//! forward + commands) for scenes of 30 vehicles taken from open traffic, beside the
//! eight-slot policy's decision on its eight-vehicle scenes in the same run (the reference
//! for a loaded machine). Each figure is given by the wall clock and by the thread's CPU
//! time, which leaves out the time the thread was preempted (`common/timing.rs`). Run with
//! `cargo bench --bench set_policy`.
//!
//! The set policy is the shipped `policies/traffic.json` when it loads, else a freshly
//! initialised one of the same sizes (the cost does not depend on the weights); it is timed
//! as it is and with the list input off (`--ppo-list-input` adds the shadow supervisor's list
//! update each cycle).

use crossway::control::policy::set::{
    SetFeatures, SetPolicy, SetPolicyController, SetPolicyFile, POLICY_SET_SIZES,
};
use crossway::control::policy::PolicyController;
use crossway::control::supervisor::{Supervisor, SupervisorConfig};
use crossway::control::{initial_scene, Controller, Scene, SceneVehicle};
use crossway::nn::SetSizes;
use crossway::scenario::{EpisodeSpec, WorldParams};
use rand::SeedableRng;
use std::hint::black_box;
use std::path::Path;

#[path = "common/scenes.rs"]
mod scenes;
#[path = "common/timing.rs"]
mod timing;
use scenes::{dense_scenes, traffic_scenes, SCENES, SCENE_VEHICLES};
use timing::{report, report_scene_floor, timed, Sample};

/// Timed decisions per controller.
const DECISIONS: usize = 20_000;
// Sample `i` of a dense run timed scene `i % SCENES` (`report_scene_floor`).
const _: () = assert!(2_000_usize.is_multiple_of(SCENES) && DECISIONS.is_multiple_of(SCENES));

/// `DECISIONS` timed decisions of `ctrl` on `scenes` in turn, after 2,000 untimed ones.
/// With `supervisor`, the controller runs behind it (`supervised:policy`, the coordinator's
/// chain): given its priority list before each decision, supervised after it; only the
/// controller's decision is timed, not the supervisor's pass.
fn time_decisions(
    ctrl: &mut dyn Controller,
    scenes: &[Vec<SceneVehicle>],
    mut supervisor: Option<&mut Supervisor>,
) -> Vec<Sample> {
    let mut accel = vec![0.0; 64];
    let mut samples = Vec::with_capacity(DECISIONS);
    for (k, s) in scenes.iter().cycle().take(2_000 + DECISIONS).enumerate() {
        let view = Scene {
            vehicles: s,
            cycle: k as u64,
        };
        if let Some(sup) = supervisor.as_deref() {
            ctrl.observe_priority_list(sup.priority_keys());
        }
        let t = timed(|| {
            let r = ctrl.decide(black_box(&view), &mut accel[..s.len()]);
            black_box((&r, &accel));
        });
        if let Some(sup) = supervisor.as_deref_mut() {
            sup.supervise(s, &mut accel[..s.len()]);
        }
        if k >= 2_000 {
            samples.push(t);
        }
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
    println!(
        "list input (the supervisor's priority list): {}",
        if policy.list_input { "on" } else { "off" }
    );
    let scenes = dense_scenes();
    let real = traffic_scenes();
    let real_mean = real.iter().map(|s| s.len()).sum::<usize>() as f64 / real.len().max(1) as f64;
    let eight: Vec<Vec<SceneVehicle>> = (0..SCENES as u64)
        .map(|k| initial_scene(&EpisodeSpec::generate(2_000_000 + k)))
        .collect();
    let mut eight_slot = PolicyController::load(&root.join("policies/ma-ppo.json"), &world)
        .unwrap_or_else(|e| panic!("{e}"));
    // The same network without the supervisor's list (a file made without
    // `--ppo-list-input`): the shadow supervisor's list update is the difference.
    let mut unlisted = SetPolicyController::new(SetPolicy {
        list_input: false,
        ..policy.clone()
    });
    let mut set = SetPolicyController::new(policy);
    let mut supervisor =
        Supervisor::new(SupervisorConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    // Interleave the two so both see the same machine load.
    let mut set_times = Vec::new();
    let mut slot_times = Vec::new();
    let mut set_on_eight_times = Vec::new();
    let mut set_real_times = Vec::new();
    let (mut unlisted_times, mut unlisted_real_times) = (Vec::new(), Vec::new());
    let (mut given_times, mut given_real_times) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        set_times.extend(time_decisions(&mut set, &scenes, None));
        set_real_times.extend(time_decisions(&mut set, &real, None));
        unlisted_times.extend(time_decisions(&mut unlisted, &scenes, None));
        given_times.extend(time_decisions(&mut set, &scenes, Some(&mut supervisor)));
        given_real_times.extend(time_decisions(&mut set, &real, Some(&mut supervisor)));
        unlisted_real_times.extend(time_decisions(&mut unlisted, &real, None));
        slot_times.extend(time_decisions(&mut eight_slot, &eight, None));
        set_on_eight_times.extend(time_decisions(&mut set, &eight, None));
    }
    report(
        &format!("set policy decide, dense {SCENE_VEHICLES}-vehicle scenes"),
        &set_times,
    );
    report_scene_floor("  the same", &set_times, scenes.len());
    report(
        &format!(
            "set policy decide, open traffic (mean {real_mean:.1} veh, {} scenes)",
            real.len()
        ),
        &set_real_times,
    );
    report(
        &format!(
            "  the same given the list by its supervisor, dense {SCENE_VEHICLES}-vehicle scenes"
        ),
        &given_times,
    );
    report_scene_floor("  the same", &given_times, scenes.len());
    report(
        "  the same given the list by its supervisor, open traffic",
        &given_real_times,
    );
    report(
        &format!("  the same without the list input, dense {SCENE_VEHICLES}-vehicle scenes"),
        &unlisted_times,
    );
    report(
        "  the same without the list input, open traffic",
        &unlisted_real_times,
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

//! Benchmark of `--controller rollout` (the supervised set policy with a lookahead): one
//! whole decision on open-traffic scenes of at least 12 vehicles and on dense 30-vehicle
//! scenes, with no budget (every vehicle tried: the method's full cost) and with the budget
//! `serve` gives it by default (4.5 ms, three quarters of the 6 ms link budget). Beside it,
//! in the same run and interleaved, the supervised set policy and the eight-slot policy's
//! decision (the reference for a loaded machine). Wall clock and thread CPU time
//! (`common/timing.rs`). Run with `cargo bench --bench rollout`.

use crossway::control::policy::set::{SetPolicyController, SetPolicyFile};
use crossway::control::policy::PolicyController;
use crossway::control::rollout::{RolloutController, RolloutSettings};
use crossway::control::supervisor::{Supervised, Supervisor, SupervisorConfig};
use crossway::control::{initial_scene, Controller, Scene, SceneVehicle};
use crossway::scenario::{EpisodeSpec, WorldParams};
use std::hint::black_box;
use std::path::Path;

#[path = "common/scenes.rs"]
mod scenes;
#[path = "common/timing.rs"]
mod timing;
use scenes::{dense_scenes, traffic_scenes, SCENES, SCENE_VEHICLES};
use timing::{report, timed, Sample};

/// Timed decisions per controller and round (rollouts cost milliseconds).
const DECISIONS: usize = 150;
/// Rounds; the controllers take turns within each.
const ROUNDS: usize = 3;
/// The budget `serve` gives the rollout by default (ms).
const SERVE_BUDGET_MS: f64 = 4.5;

fn time_decisions(
    ctrl: &mut dyn Controller,
    scenes: &[Vec<SceneVehicle>],
    n: usize,
) -> Vec<Sample> {
    let mut accel = vec![0.0; 64];
    let mut samples = Vec::with_capacity(n);
    for (k, s) in scenes.iter().cycle().take(n).enumerate() {
        let view = Scene {
            vehicles: s,
            cycle: k as u64,
        };
        samples.push(timed(|| {
            let r = ctrl.decide(black_box(&view), &mut accel[..s.len()]);
            black_box((&r, &accel));
        }));
    }
    samples
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let world = WorldParams::default();
    let file = SetPolicyFile::load(&root.join("policies/traffic.json"), &world)
        .unwrap_or_else(|e| panic!("the rollout needs the shipped set policy: {e}"));
    let supervisor =
        || Supervisor::new(SupervisorConfig::for_world(&world)).unwrap_or_else(|e| panic!("{e}"));
    let rollout = |budget_ms| {
        let settings = RolloutSettings {
            budget_ms,
            ..RolloutSettings::default()
        };
        RolloutController::new(
            SetPolicyController::new(file.policy.clone()),
            supervisor(),
            settings,
        )
    };
    let mut full = rollout(None);
    let mut budgeted = rollout(Some(SERVE_BUDGET_MS));
    let mut policy = Supervised::new(
        Box::new(SetPolicyController::new(file.policy.clone())),
        SupervisorConfig::for_world(&world),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut eight_slot = PolicyController::load(&root.join("policies/ma-ppo.json"), &world)
        .unwrap_or_else(|e| panic!("{e}"));
    let dense = dense_scenes();
    let real = traffic_scenes();
    let real_mean = real.iter().map(|s| s.len()).sum::<usize>() as f64 / real.len().max(1) as f64;
    let eight: Vec<Vec<SceneVehicle>> = (0..SCENES as u64)
        .map(|k| initial_scene(&EpisodeSpec::generate(2_000_000 + k)))
        .collect();
    let (mut t_full, mut t_full_dense, mut t_budget, mut t_budget_dense) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut t_policy, mut t_eight, mut t_eight_rollout) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ROUNDS {
        t_full.extend(time_decisions(&mut full, &real, DECISIONS));
        t_full_dense.extend(time_decisions(&mut full, &dense, DECISIONS / 3));
        t_budget.extend(time_decisions(&mut budgeted, &real, DECISIONS));
        t_budget_dense.extend(time_decisions(&mut budgeted, &dense, DECISIONS));
        t_eight_rollout.extend(time_decisions(&mut full, &eight, DECISIONS));
        t_policy.extend(time_decisions(&mut policy, &real, 20 * DECISIONS));
        t_eight.extend(time_decisions(&mut eight_slot, &eight, 20 * DECISIONS));
    }
    let traffic = format!(
        "open traffic (mean {real_mean:.1} veh, {} scenes)",
        real.len()
    );
    report(&format!("rollout, no budget, {traffic}"), &t_full);
    report(
        &format!("rollout, no budget, dense {SCENE_VEHICLES}-vehicle scenes"),
        &t_full_dense,
    );
    report(
        &format!("rollout, {SERVE_BUDGET_MS} ms budget, {traffic}"),
        &t_budget,
    );
    report(
        &format!("rollout, {SERVE_BUDGET_MS} ms budget, dense {SCENE_VEHICLES}-vehicle scenes"),
        &t_budget_dense,
    );
    report(
        "rollout, no budget, paper's 8-vehicle scenes",
        &t_eight_rollout,
    );
    report(&format!("supervised set policy, {traffic}"), &t_policy);
    report(
        "eight-slot policy decide, paper's 8-vehicle scenes",
        &t_eight,
    );
    println!(
        "budget cut {} of {} budgeted decisions",
        budgeted.cut_cycles(),
        t_budget.len() + t_budget_dense.len()
    );
}

//! Tests of the PPO stage: the reward is the delay, a tiny iteration changes the networks,
//! and virtual rollouts leave the real simulator alone.

use super::actor::{Actor, Decision};
use super::config::PpoConfig;
use super::critic::Critic;
use super::reward::{delay_reward, COLLISION_PENALTY_S};
use super::samples::Samples;
use super::trainer::{InitialPolicy, PpoOptions, PpoTrainer};
use super::virtual_rollout::{extend, VirtualStart, VirtualWorkspace};
use crate::control::fcfs::Fcfs;
use crate::control::policy::set::SetPolicy;
use crate::control::{Controller, Scene, SceneVehicle};
use crate::eval::traffic::scene_of;
use crate::learn::traffic::TrafficTrainConfig;
use crate::learn::Algo;
use crate::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crate::scenario::WorldParams;
use rand::SeedableRng;

#[test]
fn the_reward_of_a_hand_made_scene_and_of_a_run_is_the_time_in_the_system() {
    // Three vehicles on the road, three queued: 0.6 s of delay this step.
    assert!((delay_reward(3, 3, 0) + 0.6).abs() < 1e-12);
    // Two of them collide: the penalty twice on top.
    let r = delay_reward(3, 3, 2);
    assert!((r + 0.6 + 2.0 * COLLISION_PENALTY_S).abs() < 1e-9);
    assert_eq!(delay_reward(0, 0, 0), 0.0);
    // Over a whole run served by fcfs, the rewards sum to minus every vehicle's time from
    // joining its queue to passing.
    let mut config = TrafficConfig::new(Demand::new(1800.0).expect("flow"), 3);
    config.warmup_s = 0.0;
    config.window_s = 20.0;
    let mut sim = TrafficSim::new(config);
    let mut fcfs = Fcfs::default();
    let (mut scene, mut accel, mut sum) = (Vec::new(), Vec::new(), 0.0);
    while !sim.finished() {
        scene_of(sim.vehicles(), &mut scene);
        accel.clear();
        accel.resize(scene.len(), 0.0);
        if !scene.is_empty() {
            let view = Scene {
                vehicles: &scene,
                cycle: sim.step_index(),
            };
            fcfs.decide(&view, &mut accel).expect("fcfs decides");
        }
        let queued: usize = sim.queue_lengths().iter().sum();
        let events = sim.step(&accel);
        sum += delay_reward(scene.len(), queued, events.collided.len());
    }
    let log = sim.into_log();
    assert!(log.collisions.is_empty() && log.vehicles.len() > 5);
    let in_system_s: f64 = log
        .vehicles
        .iter()
        .map(|v| {
            let pass = v.pass_step.expect("every vehicle served");
            (pass - v.join_step) as f64 * 0.1
        })
        .sum();
    assert!((sum + in_system_s).abs() < 1e-6, "{sum} vs {in_system_s}");
}

/// Both settings groups from one command line.
#[derive(clap::Parser)]
struct Cli {
    #[command(flatten)]
    traffic: TrafficTrainConfig,
    #[command(flatten)]
    ppo: PpoConfig,
}

fn tiny_options(algo: Algo) -> PpoOptions {
    let Cli { traffic, ppo } = clap::Parser::parse_from([
        "t",
        "--ppo-episodes",
        "2",
        "--ppo-episode-s",
        "6",
        "--ppo-epochs",
        "1",
        "--ppo-minibatch-steps",
        "16",
        "--ppo-critic-warmup",
        "0",
        "--ppo-depth",
        "5",
        "--ppo-virtual-stride",
        "10",
        "--ppo-lr",
        "1e-3",
        "--ppo-log-std-lr",
        "1e-3",
        "--ppo-target-kl",
        "0",
        "--wave-share",
        "0.5",
        "--train-flow-max-vph",
        "1800",
    ]);
    PpoOptions {
        seed: 4,
        algo,
        traffic,
        ppo,
        world: WorldParams::default(),
        threads: 1,
        out: std::env::temp_dir().join(format!("crossway-ppo-test-{}.json", algo.name())),
        command: vec!["test".into()],
        git_rev: "test".into(),
        git_dirty: false,
    }
}

fn policy() -> SetPolicy {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut p = SetPolicy::new(-0.5, &mut rng).expect("policy");
    p.net = crate::nn::SetNet::new(p.net.sizes(), 0.5, &mut rng).expect("net");
    p
}

#[test]
fn a_tiny_ppo_and_ma_ppo_iteration_runs_and_changes_the_networks() {
    for algo in [Algo::Ppo, Algo::MaPpo] {
        let init = InitialPolicy {
            origin: "test".into(),
            policy: policy(),
            provenance: None,
            hyperparameters: serde_json::json!({}),
        };
        let before = init.policy.clone();
        let mut t = PpoTrainer::new(tiny_options(algo), init).expect("trainer");
        let r = t.train_step().expect("iteration");
        assert_eq!(r.iteration, 1);
        assert!(r.real_steps > 0 && r.real_samples > 0, "{r:?}");
        assert!(r.policy_updated && r.update.steps > 0);
        assert!(r.update.value_loss.is_finite() && r.update.approx_kl.is_finite());
        assert!(t.policy().net != before.net, "{algo:?}: the policy moved");
        assert!(t.policy().log_std != before.log_std);
        match algo {
            Algo::Ppo => assert!(r.virtual_update.is_none() && r.virtual_samples == 0),
            Algo::MaPpo => {
                assert!(r.virtual_starts > 0 && r.virtual_samples > 0, "{r:?}");
                assert!(r.virtual_update.is_some_and(|u| u.steps > 0));
            }
        }
    }
}

#[test]
fn virtual_rollouts_leave_the_real_simulator_alone() {
    let mut config = TrafficConfig::new(Demand::new(2400.0).expect("flow"), 8);
    config.warmup_s = 0.0;
    let mut sim = TrafficSim::new(config);
    for _ in 0..150 {
        let n = sim.vehicles().len();
        sim.step(&vec![1.0; n]);
    }
    let snapshot = sim.clone();
    let p = policy();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let actor = Actor {
        policy: &p,
        critic: &critic,
    };
    let mut scene: Vec<SceneVehicle> = Vec::new();
    scene_of(sim.vehicles(), &mut scene);
    assert!(scene.len() > 3);
    let mut d = Decision::default();
    d.decide(
        &actor,
        &scene,
        sim.step_index(),
        sim.queue_lengths(),
        2400.0,
        &mut rng,
    );
    let start = VirtualStart {
        scene: scene.clone(),
        queues: sim.queue_lengths(),
        flow_vph: 2400.0,
        cycle: sim.step_index(),
        features: d.features.clone(),
        wave: false,
    };
    let mut out = Samples::default();
    let mut ws = VirtualWorkspace::default();
    let steps = extend(&start, &actor, 30, 0.99, 0.95, &mut rng, &mut ws, &mut out);
    assert!(steps >= 30 * 3, "{steps}");
    assert_eq!(out.steps(), 1);
    assert_eq!(out.rows(), scene.len());
    assert!(out.advantage[0].is_finite() && out.advantage[0] != 0.0);
    // The real simulator: same state, and the same future (its noise streams untouched).
    assert_eq!(sim.vehicles(), snapshot.vehicles());
    assert_eq!(sim.step_index(), snapshot.step_index());
    assert_eq!(sim.queue_lengths(), snapshot.queue_lengths());
    let mut twin = snapshot;
    for _ in 0..20 {
        let n = sim.vehicles().len();
        let a = sim.step(&vec![0.5; n]);
        let b = twin.step(&vec![0.5; n]);
        assert_eq!(a, b);
        assert_eq!(sim.vehicles(), twin.vehicles());
    }
    // The start state was copied, not moved: the scene still holds it.
    assert_eq!(start.scene, scene);
}

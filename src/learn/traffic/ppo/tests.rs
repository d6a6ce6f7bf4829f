//! Tests of the PPO stage: the reward is the delay, a tiny iteration changes the networks,
//! and virtual rollouts leave the real simulator alone.

use super::actor::{Actor, Decision};
use super::config::PpoConfig;
use super::credit::{vehicle_gae, vehicle_rewards, EpisodeEnd, VehicleCritic};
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
use crate::scenario::traffic::{Demand, StepEvents, TrafficConfig, TrafficLog, TrafficSim};
use crate::scenario::{Route, WorldParams};
use rand::SeedableRng;

#[test]
fn the_reward_of_a_hand_made_scene_and_of_a_run_is_the_time_in_the_system() {
    // Three vehicles on the road, three queued: 0.6 s of delay this step.
    assert!((delay_reward(3, 3, 0, COLLISION_PENALTY_S) + 0.6).abs() < 1e-12);
    // Two of them collide: the penalty twice on top.
    let r = delay_reward(3, 3, 2, COLLISION_PENALTY_S);
    assert!((r + 0.6 + 2.0 * COLLISION_PENALTY_S).abs() < 1e-9);
    assert_eq!(delay_reward(0, 0, 0, COLLISION_PENALTY_S), 0.0);
    // Over a whole run served by fcfs, the rewards sum to minus every vehicle's time from
    // joining its queue to passing.
    let mut sum = 0.0;
    let log = fcfs_run(1800.0, 3, 20.0, |scene, queues, events| {
        let queued: usize = queues.iter().sum();
        sum += delay_reward(
            scene.len(),
            queued,
            events.collided.len(),
            COLLISION_PENALTY_S,
        );
    });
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

/// A run of open traffic served by fcfs from an empty road; `each` sees every step's scene,
/// the queues at its start and its events. Returns the run's log.
fn fcfs_run(
    flow_vph: f64,
    seed: u64,
    window_s: f64,
    mut each: impl FnMut(&[SceneVehicle], [usize; 4], &StepEvents),
) -> TrafficLog {
    let mut config = TrafficConfig::new(Demand::new(flow_vph).expect("flow"), seed);
    config.warmup_s = 0.0;
    config.window_s = window_s;
    let mut sim = TrafficSim::new(config);
    let mut fcfs = Fcfs::default();
    let (mut scene, mut accel) = (Vec::new(), Vec::new());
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
        let queues = sim.queue_lengths();
        let events = sim.step(&accel);
        each(&scene, queues, &events);
    }
    sim.into_log()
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
    tiny_options_with(algo, &[])
}

fn tiny_options_with(algo: Algo, extra: &[&str]) -> PpoOptions {
    let base = [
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
    ];
    // A key given in `extra` replaces the base's pair.
    let mut args = vec![base[0]];
    for pair in base[1..].chunks(2) {
        if !extra.contains(&pair[0]) {
            args.extend_from_slice(pair);
        }
    }
    args.extend_from_slice(extra);
    let Cli { traffic, ppo } = clap::Parser::parse_from(args);
    PpoOptions {
        seed: 4,
        algo,
        traffic,
        ppo,
        world: WorldParams::default(),
        threads: 1,
        out: std::env::temp_dir().join(format!(
            "crossway-ppo-test-{}-{}.json",
            algo.name(),
            extra.len()
        )),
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

fn initial() -> InitialPolicy {
    InitialPolicy {
        origin: "test".into(),
        policy: policy(),
        provenance: None,
        hyperparameters: serde_json::json!({}),
    }
}

/// An actor with team credit (no per-vehicle critic).
fn team_actor<'a>(policy: &'a SetPolicy, critic: &'a Critic) -> Actor<'a> {
    Actor {
        policy,
        critic,
        vehicle_critic: None,
    }
}

/// 15 s of open traffic at 2400 veh/h with every vehicle accelerating.
fn busy_sim() -> TrafficSim {
    let mut config = TrafficConfig::new(Demand::new(2400.0).expect("flow"), 8);
    config.warmup_s = 0.0;
    let mut sim = TrafficSim::new(config);
    for _ in 0..150 {
        let n = sim.vehicles().len();
        sim.step(&vec![1.0; n]);
    }
    sim
}

#[test]
fn a_tiny_ppo_and_ma_ppo_iteration_runs_and_changes_the_networks() {
    for algo in [Algo::Ppo, Algo::MaPpo] {
        let init = initial();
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
    let mut sim = busy_sim();
    let snapshot = sim.clone();
    let p = policy();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let actor = team_actor(&p, &critic);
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
    let steps = extend(
        &start,
        &actor,
        &virtual_settings(30),
        &mut rng,
        &mut ws,
        &mut out,
    );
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

#[test]
fn vehicle_rewards_charge_each_queue_to_its_last_entered_vehicle_and_sum_to_the_team_reward() {
    let v = |key, route, s_m| SceneVehicle {
        key,
        route,
        s_m,
        speed_mps: 5.0,
    };
    // Two vehicles from D (the one at 5 m entered last), one from L; nobody from R.
    let scene = [
        v(7, Route::DU, 30.0),
        v(8, Route::DL, 5.0),
        v(9, Route::LR, 12.0),
    ];
    let queues = [2, 0, 1, 3];
    let mut r = Vec::new();
    vehicle_rewards(&scene, queues, |k| k == 2, COLLISION_PENALTY_S, &mut r);
    let shared = 0.3 / 3.0;
    let want = [
        -0.1 - shared,
        -0.1 - 0.2 - shared,
        -0.1 - 0.1 - COLLISION_PENALTY_S - shared,
    ];
    for k in 0..3 {
        assert!((f64::from(r[k]) - want[k]).abs() < 1e-5, "{k}: {r:?}");
    }
    let sum: f64 = r.iter().map(|&x| f64::from(x)).sum();
    assert!(
        (sum - delay_reward(3, 6, 1, COLLISION_PENALTY_S)).abs() < 1e-4,
        "{sum}"
    );
    // Empty road: nobody to charge.
    vehicle_rewards(&[], queues, |_| false, COLLISION_PENALTY_S, &mut r);
    assert!(r.is_empty());
}

#[test]
fn per_vehicle_rewards_over_an_fcfs_run_sum_to_the_team_delay() {
    let mut r = Vec::new();
    let (mut team, mut vehicles, mut queued_steps) = (0.0f64, 0.0f64, 0u32);
    fcfs_run(3000.0, 5, 30.0, |scene, queues, events| {
        let queued: usize = queues.iter().sum();
        queued_steps += u32::from(queued > 0);
        let step_team = delay_reward(
            scene.len(),
            queued,
            events.collided.len(),
            COLLISION_PENALTY_S,
        );
        let hit = |k: usize| events.collided.contains(&scene[k].key);
        vehicle_rewards(scene, queues, hit, COLLISION_PENALTY_S, &mut r);
        let step_vehicles: f64 = r.iter().map(|&x| f64::from(x)).sum();
        if !scene.is_empty() {
            assert!(
                (step_team - step_vehicles).abs() < 1e-4,
                "{step_team} {step_vehicles}"
            );
        }
        team += step_team;
        vehicles += step_vehicles;
    });
    assert!(queued_steps > 10, "the queues were used: {queued_steps}");
    // Only a queue in front of an empty road is nobody's (one step per such arrival).
    assert!(
        team < -100.0 && (team - vehicles).abs() < 0.01 * team.abs(),
        "{team} {vehicles}"
    );
}

#[test]
fn per_vehicle_returns_of_a_tiny_scripted_run() {
    // Steps: 0 {1, 2}, 1 {1, 2}, 2 {2, 3}: vehicle 1 leaves after step 1 (terminal), 2 and 3
    // are on the road at the last step.
    let keys = [1, 2, 1, 2, 2, 3];
    let row_start = [0, 2, 4, 6];
    let rewards = [-0.1, -0.3, -0.1, -0.3, -0.1, -100.1];
    let values = [0.0, 0.0, 0.0, 0.0, 2.0, 3.0];
    let gae_of = |end, gamma| {
        let (mut a, mut t) = ([0.0f32; 6], [0.0f32; 6]);
        vehicle_gae(
            &keys, &row_start, &rewards, &values, end, gamma, 1.0, &mut a, &mut t,
        );
        (a, t)
    };
    // gamma = lambda = 1: targets are the undiscounted returns along each vehicle's life.
    let (a, t) = gae_of(EpisodeEnd::Truncated, 1.0);
    // Truncated: vehicles 2 and 3 bootstrap with their value at the last step.
    let want = [
        -0.2,
        -0.3 - 0.3 - 0.1 + 2.0,
        -0.1,
        -0.3 - 0.1 + 2.0,
        -0.1 + 2.0,
        -100.1 + 3.0,
    ];
    for k in 0..6 {
        assert!((t[k] - want[k]).abs() < 1e-5, "target {k}: {t:?}");
        assert!(
            (a[k] - (want[k] - values[k])).abs() < 1e-5,
            "adv {k}: {a:?}"
        );
    }
    // Terminal (a wave's end): no bootstrap.
    let (_, t) = gae_of(EpisodeEnd::Terminal, 1.0);
    let want = [-0.2, -0.7, -0.1, -0.4, -0.1, -100.1];
    for k in 0..6 {
        assert!((t[k] - want[k]).abs() < 1e-5, "terminal target {k}: {t:?}");
    }
    // Discounted: gamma = 0.5, lambda = 1, vehicle 1: -0.1 + 0.5 (-0.1).
    let (_, t) = gae_of(EpisodeEnd::Terminal, 0.5);
    assert!((t[0] + 0.15).abs() < 1e-6, "{t:?}");
}

#[test]
fn a_tiny_ppo_and_ma_ppo_iteration_with_vehicle_credit_runs() {
    for algo in [Algo::Ppo, Algo::MaPpo] {
        let init = initial();
        let before = init.policy.clone();
        let opts = tiny_options_with(algo, &["--ppo-credit", "vehicle"]);
        let mut t = PpoTrainer::new(opts, init).expect("trainer");
        let r = t.train_step().expect("iteration");
        assert!(
            r.real_steps > 0 && r.policy_updated && r.update.steps > 0,
            "{r:?}"
        );
        assert!(r.update.value_loss.is_finite() && r.update.value_loss > 0.0);
        assert!(
            r.update.value_grad_norm > 0.0,
            "the per-vehicle critic is trained"
        );
        assert!(t.policy().net != before.net, "{algo:?}: the policy moved");
        if algo == Algo::MaPpo {
            assert!(r.virtual_starts > 0 && r.virtual_samples > 0, "{r:?}");
            assert!(r
                .virtual_update
                .is_some_and(|u| u.steps > 0 && u.value_loss > 0.0));
        }
        let file = t.policy_file(None);
        let text = serde_json::to_string(&file).expect("file");
        assert!(
            text.contains("\"credit\":\"vehicle\""),
            "recorded in the file"
        );
    }
}

#[test]
fn a_virtual_rollout_with_vehicle_credit_gives_one_advantage_per_start_row() {
    let sim = busy_sim();
    let p = policy();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let vc = VehicleCritic::new(&mut rng).expect("vehicle critic");
    let actor = Actor {
        policy: &p,
        critic: &critic,
        vehicle_critic: Some(&vc),
    };
    let mut scene: Vec<SceneVehicle> = Vec::new();
    scene_of(sim.vehicles(), &mut scene);
    let mut d = Decision::default();
    let (cycle, queues) = (sim.step_index(), sim.queue_lengths());
    d.decide(&actor, &scene, cycle, queues, 2400.0, &mut rng);
    assert_eq!(d.vehicle_values.len(), scene.len());
    let start = VirtualStart {
        scene: scene.clone(),
        queues,
        flow_vph: 2400.0,
        cycle,
        features: d.features.clone(),
        wave: false,
    };
    let mut out = Samples::default();
    let mut ws = VirtualWorkspace::default();
    extend(
        &start,
        &actor,
        &virtual_settings(20),
        &mut rng,
        &mut ws,
        &mut out,
    );
    assert!(out.has_row_advantages() && out.rows() == scene.len());
    assert!(out.row_advantage.iter().all(|a| a.is_finite()));
    // Targets are the advantages plus the start values.
    for k in 0..scene.len() {
        let v0 = out.row_target[k] - out.row_advantage[k];
        assert!((v0 - d.vehicle_values[k]).abs() < 1e-3, "{k}");
    }
    // Rows differ: each vehicle has its own advantage.
    let first = out.row_advantage[0];
    assert!(out.row_advantage.iter().any(|&a| (a - first).abs() > 1e-4));
}

/// `--ppo-supervised`: the same wild policy and noise collide bare but not behind the
/// supervisor, the samples keep the proposed commands, and each replaced command costs
/// the reward the intervention cost says.
#[test]
fn real_rollouts_behind_the_supervisor_do_not_collide_and_pay_for_interventions() {
    use super::real_rollout::{run_real, RealEpisode, RealSettings};
    use crate::control::supervisor::SupervisorConfig;
    use crate::learn::traffic::collect::Source;
    let mut p = policy();
    p.log_std = 1.5; // commands spread over the whole range
    p.net = crate::nn::SetNet::new(
        p.net.sizes(),
        0.01,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(5),
    )
    .expect("net"); // a mean near 0: vehicles keep rolling into each other
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let actor = team_actor(&p, &critic);
    let world = WorldParams::default();
    let ep = RealEpisode {
        source: Source::Traffic {
            flow_vph: 3600.0,
            duration_s: 60.0,
        },
        seed: 3,
        warmup_s: 0.0,
    };
    let settings = |supervisor: Option<SupervisorConfig>, cost: f64| RealSettings {
        supervisor,
        intervention_cost_s: cost,
        ..real_settings(world)
    };
    let run = |s: RealSettings| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        run_real(&ep, &actor, &s, &mut rng).expect("runs")
    };
    let bare = run(settings(None, 0.0));
    assert!(bare.collided > 0, "the wild policy collides bare");
    // `--ppo-collision-penalty-s`: same run, each collided vehicle costs 400 s more.
    let harsh = run(RealSettings {
        collision_penalty_s: COLLISION_PENALTY_S + 400.0,
        ..settings(None, 0.0)
    });
    assert_eq!(harsh.samples.action_mps2, bare.samples.action_mps2);
    let extra = bare.reward_sum - harsh.reward_sum;
    assert!(
        (extra - 400.0 * bare.collided as f64).abs() < 1e-6 * extra.abs().max(1.0),
        "{extra} for {} collided vehicles",
        bare.collided
    );
    let sup = SupervisorConfig::for_world(&world);
    let free = run(settings(Some(sup), 0.0));
    assert_eq!(free.collided, 0, "behind the supervisor nothing collides");
    assert!(free.passed > 0);
    let costly = run(settings(Some(sup), 0.5));
    // Same noise, same proposals, same supervised commands: only the reward differs.
    assert_eq!(costly.samples.action_mps2, free.samples.action_mps2);
    assert_eq!(costly.vehicle_steps, free.vehicle_steps);
    assert!(
        costly.reward_sum < free.reward_sum - 1.0,
        "{} vs {}",
        costly.reward_sum,
        free.reward_sum
    );
    // The proposals are what the policy sampled, not what the supervisor sent: some lie
    // above anything a braking supervisor sends in a crowded scene.
    assert!(free.samples.action_mps2.iter().any(|&a| a > 2.0));
}

/// The virtual rollouts' settings at depth `depth` with the usual discounts and penalty.
fn virtual_settings(depth: u32) -> super::virtual_rollout::VirtualSettings {
    super::virtual_rollout::VirtualSettings {
        depth,
        gamma: 0.99,
        lambda: 0.95,
        collision_penalty_s: COLLISION_PENALTY_S,
    }
}

/// Shield imitation: a shadow supervisor watches a bare rollout without acting (the same
/// commands, the same collisions) and records its replacements per row; the update with
/// `shield_coef` (and no advantage to follow) moves the policy's means toward them.
#[test]
fn a_shadow_supervisor_records_its_replacements_and_the_update_imitates_them() {
    use super::real_rollout::{run_real, RealEpisode, RealSettings};
    use super::update::{update, Optimisers, UpdateSettings, UpdateWorkspace};
    use crate::control::policy::set::MEAN_SCALE_MPS2;
    use crate::learn::traffic::collect::Source;
    use crate::nn::{SetBatch, SetCache};
    let mut p = policy();
    p.log_std = 1.0;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut critic = Critic::new(&mut rng).expect("critic");
    let world = WorldParams::default();
    let ep = RealEpisode {
        source: Source::Traffic {
            flow_vph: 3600.0,
            duration_s: 40.0,
        },
        seed: 4,
        warmup_s: 0.0,
    };
    let settings = |shield_targets: bool| RealSettings {
        shield_targets,
        ..real_settings(world)
    };
    let run = |p: &SetPolicy, critic: &Critic, shield: bool| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        run_real(&ep, &team_actor(p, critic), &settings(shield), &mut rng).expect("runs")
    };
    let plain = run(&p, &critic, false);
    let watched = run(&p, &critic, true);
    assert_eq!(watched.samples.action_mps2, plain.samples.action_mps2);
    assert_eq!(watched.collided, plain.collided);
    assert!(plain.samples.row_shield_mps2.is_empty());
    let s = &watched.samples;
    assert_eq!(s.row_shield_mps2.len(), s.rows());
    let targeted: Vec<usize> = (0..s.rows())
        .filter(|&r| s.row_shield_mps2[r].is_finite())
        .collect();
    assert!(
        !targeted.is_empty() && targeted.len() < s.rows(),
        "{} of {} rows replaced",
        targeted.len(),
        s.rows()
    );
    let distance = |p: &SetPolicy| {
        let mut cache = SetCache::default();
        let batch = SetBatch {
            own: &s.own,
            pairs: &s.pairs,
            owner: &s.owner,
        };
        let y = p.net.forward(batch, &mut cache);
        targeted
            .iter()
            .map(|&r| (MEAN_SCALE_MPS2 * y[(r, 0)] - s.row_shield_mps2[r]).powi(2))
            .sum::<f32>()
            / targeted.len() as f32
    };
    let mut samples = watched.samples.clone();
    samples.advantage.iter_mut().for_each(|a| *a = 0.0);
    let before = distance(&p);
    let mut opt = Optimisers::new(&p, &critic);
    let us = UpdateSettings {
        epochs: 4,
        minibatch_steps: 64,
        clip_eps: 0.2,
        lr_policy: 1e-3,
        lr_critic: 0.0,
        max_grad_norm: 0.5,
        lr_log_std: 0.0,
        target_kl: 0.0,
        shield_coef: 1.0,
        list_lr_scale: 1.0,
    };
    let stats = update(
        &mut p,
        &mut critic,
        &mut opt,
        None,
        &samples,
        &us,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(3),
        &mut UpdateWorkspace::default(),
    );
    assert!(stats.shield_loss > 0.0);
    let after = distance(&p);
    assert!(after < 0.8 * before, "{before} -> {after}");
}

/// Real rollouts' settings for tests: bare, the usual discounts and penalty, no virtual
/// starts, no shield targets.
fn real_settings(world: WorldParams) -> super::real_rollout::RealSettings {
    super::real_rollout::RealSettings {
        world,
        gamma: 0.99,
        lambda: 0.95,
        start_stride: 0,
        supervisor: None,
        intervention_cost_s: 0.0,
        collision_penalty_s: COLLISION_PENALTY_S,
        shield_targets: false,
    }
}

/// A PPO trainer from the tiny options and the test policy, with `base` then `extra` as
/// arguments.
fn tiny_ppo_trainer(base: &[&str], extra: &[&str]) -> PpoTrainer {
    let args: Vec<&str> = base.iter().chain(extra).copied().collect();
    PpoTrainer::new(tiny_options_with(Algo::Ppo, &args), initial()).expect("trainer")
}

#[test]
fn failed_waves_are_replayed_and_an_unused_replay_leaves_the_plans_as_they_were() {
    let waves = ["--wave-share", "1", "--ppo-episodes", "8"];
    let with = |extra: &[&str]| tiny_ppo_trainer(&waves, extra);
    let plain = with(&[]);
    let off = with(&["--ppo-replay-failed-waves", "0"]);
    assert_eq!(plain.plans(2), off.plans(2));

    let mut t = with(&["--ppo-replay-failed-waves", "1"]);
    let first = t.plans(1);
    let r1 = t.train_step().expect("iteration 1");
    assert!(
        r1.failed_waves > 0 && r1.replayed_waves == 0,
        "the untrained network collides in some wave: {r1:?}"
    );
    let second = t.plans(2);
    assert!(second.iter().all(|e| first.contains(e)), "{second:?}");
    let r2 = t.train_step().expect("iteration 2");
    assert_eq!(r2.replayed_waves, 8);
}

#[test]
fn the_near_capacity_window_defaults_to_an_hour_and_refuses_less_than_a_minute() {
    use crate::learn::traffic::flow_bands::BAND_WINDOW_S;
    let opts = tiny_options(Algo::Ppo);
    assert_eq!(opts.ppo.ppo_val_high_flow_window_s, BAND_WINDOW_S);
    let long = tiny_options_with(Algo::Ppo, &["--ppo-val-high-flow-window-s", "36000"]);
    assert_eq!(long.ppo.ppo_val_high_flow_window_s, 36000.0);
    let short = tiny_options_with(Algo::Ppo, &["--ppo-val-high-flow-window-s", "30"]);
    assert!(PpoTrainer::new(short, initial()).is_err());
    // Settings written before the option (checkpoints, policy files) load with an hour.
    let mut v = serde_json::to_value(&opts.ppo).expect("to json");
    if let Some(map) = v.as_object_mut() {
        map.remove("ppo_val_high_flow_window_s");
    }
    let old: PpoConfig = serde_json::from_value(v).expect("old settings");
    assert_eq!(old.ppo_val_high_flow_window_s, BAND_WINDOW_S);
}

#[test]
fn near_capacity_episodes_are_drawn_with_their_warm_up_and_a_zero_share_leaves_the_plans() {
    use crate::learn::traffic::collect::Source;
    let traffic = ["--wave-share", "0", "--ppo-episodes", "16"];
    let with = |extra: &[&str]| tiny_ppo_trainer(&traffic, extra);
    let plain = with(&[]);
    let off = with(&["--ppo-high-flow-share", "0"]);
    assert_eq!(plain.plans(2), off.plans(2));
    assert!(plain.plans(2).iter().all(|e| e.warmup_s == 0.0));

    let near = with(&[
        "--ppo-high-flow-share",
        "1",
        "--ppo-high-flow-warmup-s",
        "30",
    ]);
    for e in near.plans(1) {
        let Source::Traffic { flow_vph, .. } = e.source else {
            panic!("a wave at --wave-share 0: {e:?}");
        };
        assert!((5100.0..=6000.0).contains(&flow_vph), "{e:?}");
        assert_eq!(e.warmup_s, 30.0);
    }
}

#[test]
fn a_warm_up_records_only_the_stretch_after_it_on_a_road_already_full() {
    use super::real_rollout::{run_real, RealEpisode};
    use crate::learn::traffic::collect::Source;
    let p = policy();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let actor = team_actor(&p, &critic);
    let settings = real_settings(WorldParams::default());
    let run = |warmup_s: f64| {
        let ep = RealEpisode {
            source: Source::Traffic {
                flow_vph: 3600.0,
                duration_s: 20.0,
            },
            seed: 5,
            warmup_s,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        run_real(&ep, &actor, &settings, &mut rng).expect("runs")
    };
    let (cold, warm) = (run(0.0), run(30.0));
    assert_eq!(cold.samples.steps(), 200);
    assert_eq!(warm.samples.steps(), 200);
    // From an empty road the first seconds hold few vehicles; after the warm-up the
    // stretch starts in traffic.
    assert!(
        warm.samples.rows() > cold.samples.rows() + 200,
        "{} rows warm, {} cold",
        warm.samples.rows(),
        cold.samples.rows()
    );
}

#[test]
fn an_iterate_below_a_floor_costs_a_thousand_and_no_floor_costs_nothing() {
    use super::trainer::floors_cost;
    let plain = tiny_options_with(Algo::Ppo, &[]).ppo;
    assert_eq!(floors_cost(&plain, 0.5, Some(2.0)), 0.0);
    let floors = tiny_options_with(
        Algo::Ppo,
        &[
            "--ppo-val-min-wave-success",
            "0.99",
            "--ppo-val-low-flow-weight-s",
            "60",
            "--ppo-val-low-flow-max-ratio",
            "1",
        ],
    )
    .ppo;
    assert_eq!(floors_cost(&floors, 0.991, Some(0.999)), 0.0);
    assert_eq!(floors_cost(&floors, 0.989, Some(0.999)), 1e3);
    assert_eq!(floors_cost(&floors, 0.991, Some(1.001)), 1e3);
    assert_eq!(floors_cost(&floors, 0.989, Some(f64::NAN)), 2e3);
}

/// `--ppo-supervised-traffic` puts open traffic behind the supervisor and leaves the waves
/// bare (`--ppo-supervised-traffic-share 0.5` half of it); `--ppo-list-input` rollouts carry the list (some pairs +-1), rollouts without it 0.
#[test]
fn supervised_traffic_leaves_the_waves_bare_and_list_rollouts_carry_the_list() {
    use super::real_rollout::{run_real, RealEpisode, RealSettings};
    use super::trainer::episode_settings;
    use crate::control::policy::set::PAIR_DIM;
    use crate::control::supervisor::SupervisorConfig;
    use crate::learn::traffic::collect::Source;
    let world = WorldParams::default();
    let bare = real_settings(world);
    let sup = RealSettings {
        supervisor: Some(SupervisorConfig::for_world(&world)),
        ..bare
    };
    let traffic = Source::Traffic {
        flow_vph: 3600.0,
        duration_s: 30.0,
    };
    let on = tiny_options_with(Algo::Ppo, &["--ppo-supervised-traffic"]).ppo;
    let off = tiny_options_with(Algo::Ppo, &[]).ppo;
    let half = tiny_options_with(Algo::Ppo, &["--ppo-supervised-traffic-share", "0.5"]).ppo;
    let behind = |p: &super::config::PpoConfig, source: Source, draw: f64| {
        episode_settings(p, source, draw, &bare, &sup)
            .supervisor
            .is_some()
    };
    for draw in [0.0, 0.49, 0.51, 0.999] {
        assert!(behind(&on, traffic, draw));
        assert!(!behind(&on, Source::Wave, draw));
        assert!(!behind(&off, traffic, draw));
        assert_eq!(behind(&half, traffic, draw), draw < 0.5);
        assert!(!behind(&half, Source::Wave, draw));
    }
    let mut p = policy();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let critic = Critic::new(&mut rng).expect("critic");
    let ep = RealEpisode {
        source: traffic,
        seed: 4,
        warmup_s: 0.0,
    };
    let list_entries = |p: &SetPolicy, s: &RealSettings| -> Vec<f32> {
        let actor = team_actor(p, &critic);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let out = run_real(&ep, &actor, s, &mut rng).expect("runs");
        out.samples
            .pairs
            .chunks_exact(PAIR_DIM)
            .map(|row| row[PAIR_DIM - 1])
            .collect()
    };
    assert!(list_entries(&p, &sup).iter().all(|&x| x == 0.0));
    p.list_input = true;
    for s in [&bare, &sup] {
        let entries = list_entries(&p, s);
        assert!(entries.iter().all(|&x| [-1.0, 0.0, 1.0].contains(&x)));
        assert!(entries.contains(&1.0) && entries.contains(&-1.0));
    }
}

/// `--ppo-list-lr-scale K`: the list input's weights (the encoder's last input column) move K
/// times the step, every other weight as it was.
#[test]
fn the_list_step_scale_moves_only_the_list_weights_k_times() {
    use super::update::{list_column, scale_list_step};
    let mut net = policy().net;
    let range = list_column(&net);
    assert_eq!(range.len(), net.sizes().encoder_hidden);
    let before: Vec<f32> = net.encoder().params().to_vec();
    // A step of +0.01 on every encoder weight, then the list's scaled by 5.
    let (encoder, _) = net.parts_mut();
    encoder.params_mut().iter_mut().for_each(|w| *w += 0.01);
    scale_list_step(&mut net, &before[range.clone()], 5.0);
    for (k, (&after, &b)) in net.encoder().params().iter().zip(&before).enumerate() {
        let want = if range.contains(&k) { 0.05 } else { 0.01 };
        assert!((after - b - want).abs() < 1e-6, "weight {k}: {}", after - b);
    }
    // The column is the last pair feature's: in the layer's weights, input own + pair - 1.
    let s = net.sizes();
    let w = net.encoder().layer_weights(0);
    assert_eq!(w.ncols(), s.own_dim + s.pair_dim);
    let last = w.column(s.own_dim + s.pair_dim - 1);
    let flat = &net.encoder().params()[range];
    assert!(last.iter().zip(flat).all(|(a, b)| a == b));
}

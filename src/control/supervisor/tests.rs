//! Property tests: random scenes (any number of vehicles, any routes, keys not contiguous,
//! new vehicles entering at s = 0), random and adversarial commands, noise at its bound:
//! after every supervised step the property holds and no bodies overlap, or the test
//! prints the state that breaks it.

use super::envelope::NoiseBound;
use super::{Supervisor, SupervisorConfig};
use crate::control::SceneVehicle;
use crate::scenario::body::bodies_overlap;
use crate::scenario::dynamics::applied_accel_mps2;
use crate::scenario::params::{DT_S, SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use crate::scenario::{Arm, EpisodeSpec, Route};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// How the commands of a run are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Commands {
    /// Uniform in [-8, 8] m/s^2, fresh every step.
    Random,
    /// Everyone at full acceleration (the `cruise` adversary).
    Full,
    /// Extremes: +-30 m/s^2, sometimes NaN or infinite.
    Wild,
    /// Each vehicle keeps a random command for a random number of steps.
    Sticky,
}

/// How the noise of a run is drawn (always within the stated bound).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Noise {
    /// Normal, truncated at the bound.
    Truncated,
    /// At the bound, with a random sign every step.
    Extreme,
}

/// Totals of a property run.
#[derive(Debug, Default)]
struct RunStats {
    steps: u64,
    vehicle_steps: u64,
    passed: u64,
    entered: u64,
    refused_entries: u64,
    replaced: u64,
}

/// The property tests' `k`: the default, or `CROSSWAY_PROPERTY_K` (e.g. 4, to check the
/// stronger bound `--supervisor-k 4` gives).
fn property_k() -> f64 {
    std::env::var("CROSSWAY_PROPERTY_K")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|k: &f64| k.is_finite() && *k >= 0.0)
        .unwrap_or(super::K_SIGMA_DEFAULT)
}

fn noise_bound(c1: f64) -> NoiseBound {
    NoiseBound {
        k_sigma: property_k(),
        noise_c1: c1,
        noise_c2_m: 2e-7,
    }
}

fn dump(vs: &[SceneVehicle]) -> String {
    vs.iter()
        .map(|v| {
            format!(
                "  #{} {} s={:.4} v={:.4}\n",
                v.key, v.route, v.s_m, v.speed_mps
            )
        })
        .collect()
}

fn routes_of(arm: Arm) -> Vec<Route> {
    Route::ALL
        .into_iter()
        .filter(|r| r.entrance() == arm)
        .collect()
}

/// A random scene that has the property: vehicles drawn one at a time, kept when the
/// scene with them still has it.
fn random_scene(
    rng: &mut ChaCha8Rng,
    sup: &mut Supervisor,
    next_key: &mut usize,
) -> Vec<SceneVehicle> {
    let target = rng.random_range(1..=30);
    let mut scene = Vec::new();
    if rng.random_bool(0.3) {
        // A paper episode's initial state, vehicle by vehicle.
        let spec = EpisodeSpec::generate(rng.random());
        for v in spec.vehicles {
            *next_key += rng.random_range(1..5);
            scene.push(SceneVehicle {
                key: *next_key,
                route: v.route,
                s_m: v.s,
                speed_mps: v.v,
            });
            if !sup.violations(&scene).is_empty() {
                scene.pop();
            }
        }
        return scene;
    }
    for _ in 0..4 * target {
        if scene.len() >= target {
            break;
        }
        let route = Route::ALL[rng.random_range(0..12)];
        *next_key += rng.random_range(1..5);
        scene.push(SceneVehicle {
            key: *next_key,
            route,
            s_m: rng.random_range(0.0..route.passed_s_m()),
            speed_mps: rng.random_range(0.0..=SPEED_MAX_MPS),
        });
        if !sup.violations(&scene).is_empty() {
            scene.pop();
        }
    }
    scene
}

/// Open-traffic entry (docs/scenario.md): at most one vehicle per entrance per step, its centre
/// at s = 0, when the last vehicle of the entrance has its rear at least 2 m + v_in * 1 s
/// ahead of the new front. Returns whether an entry was attempted and whether it was kept.
fn try_entry(
    rng: &mut ChaCha8Rng,
    scene: &mut Vec<SceneVehicle>,
    sup: &mut Supervisor,
    next_key: &mut usize,
    stats: &mut RunStats,
) {
    for arm in [Arm::D, Arm::R, Arm::U, Arm::L] {
        if !rng.random_bool(0.08) {
            continue;
        }
        let v0: f64 = rng.random_range(20.0..30.0) / 3.6;
        let last = scene
            .iter()
            .filter(|v| v.route.entrance() == arm)
            .min_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let v_in = match last {
            Some(l) if l.s_m <= 50.0 => v0.min(l.speed_mps),
            _ => v0,
        };
        if let Some(l) = last {
            let rear_gap = (l.s_m - VEHICLE_LENGTH_M / 2.0) - VEHICLE_LENGTH_M / 2.0;
            if rear_gap < 2.0 + v_in {
                continue;
            }
        }
        let routes = routes_of(arm);
        *next_key += rng.random_range(1..1000);
        scene.push(SceneVehicle {
            key: *next_key,
            route: routes[rng.random_range(0..routes.len())],
            s_m: 0.0,
            speed_mps: v_in,
        });
        if sup.violations(scene).is_empty() {
            stats.entered += 1;
        } else {
            scene.pop();
            stats.refused_entries += 1;
        }
    }
}

fn command(rng: &mut ChaCha8Rng, mode: Commands, sticky: &mut (f64, u32)) -> f64 {
    match mode {
        Commands::Random => rng.random_range(-8.0..8.0),
        Commands::Full => 5.0,
        Commands::Wild => match rng.random_range(0..10) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2..=5 => 30.0,
            _ => -30.0 * rng.random::<f64>(),
        },
        Commands::Sticky => {
            if sticky.1 == 0 {
                *sticky = (rng.random_range(-5.0..5.0), rng.random_range(1..30));
            }
            sticky.1 -= 1;
            sticky.0
        }
    }
}

/// One property run: `episodes` random scenes of `steps` supervised steps each.
fn property_run(
    seed: u64,
    episodes: usize,
    steps: usize,
    c1: f64,
    mode: Commands,
    noise: Noise,
    entries: bool,
    box_stall_after_cycles: Option<u32>,
) -> RunStats {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let bound = noise_bound(c1);
    let config = SupervisorConfig {
        noise: bound,
        box_stall_after_cycles,
        ..SupervisorConfig::default()
    };
    let mut sup = Supervisor::new(config).expect("sound bound");
    let mut checker = Supervisor::new(config).expect("sound bound");
    // Follows the same proposals without deciding: must hold the same list throughout.
    let mut shadow = Supervisor::new(config).expect("sound bound");
    let mut stats = RunStats::default();
    let mut next_key = 0usize;
    let mut accel = Vec::new();
    let mut sticky: Vec<(f64, u32)> = Vec::new();
    for _ in 0..episodes {
        sup.reset();
        checker.reset();
        shadow.reset();
        let mut scene = random_scene(&mut rng, &mut checker, &mut next_key);
        for step in 0..steps {
            if entries {
                try_entry(&mut rng, &mut scene, &mut sup, &mut next_key, &mut stats);
            }
            if scene.is_empty() {
                break;
            }
            sticky.resize(scene.len(), (0.0, 0));
            accel.clear();
            for st in sticky.iter_mut().take(scene.len()) {
                accel.push(command(&mut rng, mode, st));
            }
            let before = scene.clone();
            shadow.follow(&scene, &accel);
            let done = sup.supervise(&scene, &mut accel);
            stats.replaced += u64::from(done.replaced);
            assert_eq!(
                shadow.priority_keys(),
                sup.priority_keys(),
                "a shadow's list differs at step {step}:\n{}",
                dump(&before)
            );
            assert_waits_follow_the_list(&sup, &scene);
            for (v, &a) in scene.iter_mut().zip(&accel) {
                let v0 = v.speed_mps;
                let a = applied_accel_mps2(a, v0);
                let e = bound.full_step_m(v0);
                let psi = match noise {
                    Noise::Truncated => {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        (z * (c1 * v0 * DT_S + bound.noise_c2_m)).clamp(-e, e)
                    }
                    Noise::Extreme => {
                        if rng.random_bool(0.5) {
                            e
                        } else {
                            -e
                        }
                    }
                };
                v.s_m += v0 * DT_S + 0.5 * a * DT_S * DT_S + psi;
                v.speed_mps = (v0 + a * DT_S).clamp(0.0, SPEED_MAX_MPS);
            }
            stats.steps += 1;
            stats.vehicle_steps += scene.len() as u64;
            for i in 0..scene.len() {
                for j in i + 1..scene.len() {
                    let (a, b) = (&scene[i], &scene[j]);
                    assert!(
                        !bodies_overlap(&a.route.pose(a.s_m), &b.route.pose(b.s_m)),
                        "collision of #{} and #{} at step {step} (seed {seed}, {mode:?}, {noise:?}, c1 {c1})\nbefore:\n{}commands {accel:?}\nafter:\n{}",
                        a.key, b.key, dump(&before), dump(&scene)
                    );
                }
            }
            let before_len = scene.len();
            scene.retain(|v| v.s_m < v.route.passed_s_m());
            stats.passed += (before_len - scene.len()) as u64;
            // The checker sees the orders the supervisor used (its own copy of them).
            checker.orders.clone_from(&sup.orders);
            let broken = checker.violations(&scene);
            assert!(
                broken.is_empty(),
                "property broken after step {step} (seed {seed}, {mode:?}, {noise:?}, c1 {c1}):\n{}\nbefore:\n{}commands {accel:?}\nafter:\n{}",
                broken.iter().map(|v| v.to_string()).collect::<Vec<_>>().join("\n"),
                dump(&before),
                dump(&scene)
            );
        }
    }
    stats
}

/// No cycle of waits: every follower's leader comes before it in the priority list (so the
/// relation "waits for" is a strict total order on the vehicles it involves).
fn assert_waits_follow_the_list(sup: &Supervisor, scene: &[SceneVehicle]) {
    let list = sup.priority_keys();
    let rank = |key: usize| list.iter().position(|&k| k == key);
    for p in &sup.pairs {
        let (f, l) = (scene[p.follower].key, scene[p.leader].key);
        match (rank(l), rank(f)) {
            (Some(rl), Some(rf)) => assert!(rl < rf, "#{f} waits for #{l} behind it in {list:?}"),
            _ => panic!("#{f} or #{l} missing from the priority list {list:?}"),
        }
    }
}

fn suite(scale: usize, box_stall_after_cycles: Option<u32>) -> RunStats {
    let mut total = RunStats::default();
    let mut seed = 1;
    for c1 in [1.0 / 30.0, 1.0 / 15.0] {
        for mode in [
            Commands::Random,
            Commands::Full,
            Commands::Wild,
            Commands::Sticky,
        ] {
            for noise in [Noise::Truncated, Noise::Extreme] {
                for entries in [false, true] {
                    let s = property_run(
                        seed,
                        scale,
                        200,
                        c1,
                        mode,
                        noise,
                        entries,
                        box_stall_after_cycles,
                    );
                    seed += 1;
                    total.steps += s.steps;
                    total.vehicle_steps += s.vehicle_steps;
                    total.passed += s.passed;
                    total.entered += s.entered;
                    total.refused_entries += s.refused_entries;
                    total.replaced += s.replaced;
                }
            }
        }
    }
    total
}

/// Scenes per configuration of the property test: 16 by default (about 1e5 supervised
/// steps, seconds); `CROSSWAY_PROPERTY_SCENES=500` gives the long run of millions of steps
/// (about 20 minutes on 2 cores) quoted in docs/supervisor.md.
fn property_scenes() -> usize {
    std::env::var("CROSSWAY_PROPERTY_SCENES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n: &usize| n > 0)
        .unwrap_or(16)
}

#[test]
fn the_property_holds_after_every_supervised_step() {
    // 32 configurations x `property_scenes()` scenes x up to 200 steps.
    let scenes = property_scenes();
    let s = suite(scenes, None);
    eprintln!("{s:?}");
    let scenes = scenes as u64;
    assert!(s.steps > 3_000 * scenes, "{s:?}");
    assert!(
        s.passed > 60 * scenes,
        "vehicles must get through, not just stop: {s:?}"
    );
    assert!(
        s.replaced > 60 * scenes,
        "the adversaries must have been overruled: {s:?}"
    );
    assert!(s.entered > 60 * scenes, "{s:?}");
}

#[test]
fn a_lone_vehicle_is_never_overruled_and_non_numbers_brake() {
    let mut sup = Supervisor::new(SupervisorConfig::default()).expect("default is sound");
    let lone = [SceneVehicle {
        key: 9,
        route: Route::DL,
        s_m: 40.0,
        speed_mps: 10.0,
    }];
    let mut a = [5.0];
    sup.supervise(&lone, &mut a);
    assert_eq!(a, [5.0]);
    let mut a = [f64::NAN];
    sup.supervise(&lone, &mut a);
    assert_eq!(a, [-5.0]);
    assert_eq!(sup.interventions().totals.replaced, 1);
    assert_eq!(sup.interventions().of_vehicle(9), 1);
}

#[test]
fn crossing_vehicles_at_full_speed_one_yields() {
    let mut sup = Supervisor::new(SupervisorConfig::default()).expect("default is sound");
    let mut scene = vec![
        SceneVehicle {
            key: 100,
            route: Route::DU,
            s_m: 20.0,
            speed_mps: 10.0,
        },
        SceneVehicle {
            key: 7,
            route: Route::LR,
            s_m: 20.5,
            speed_mps: 10.0,
        },
    ];
    let mut replaced = [0u64; 2];
    for _ in 0..100 {
        let mut a = [5.0, 5.0];
        sup.supervise(&scene, &mut a);
        for (v, a) in scene.iter_mut().zip(a) {
            replaced[usize::from(v.key == 7)] += u64::from(a != 5.0);
            let (s, speed) = crate::scenario::dynamics::step_prior(v.s_m, v.speed_mps, a);
            (v.s_m, v.speed_mps) = (s, speed);
        }
        scene.retain(|v| v.s_m < v.route.passed_s_m());
    }
    // DU's stretch starts 4 m earlier on its route than LR's on its: DU goes first.
    assert_eq!(
        replaced[0], 0,
        "the one closer to the crossing leads: {replaced:?}"
    );
    assert!(replaced[1] > 0, "the other yields: {replaced:?}");
    assert!(scene.is_empty(), "both got through: {scene:?}");
}

#[test]
fn an_unsound_bound_is_refused() {
    let config = SupervisorConfig {
        noise: noise_bound(1.0 / 6.0),
        ..SupervisorConfig::default()
    };
    assert!(Supervisor::new(config).is_err());
}

/// The paper's spawn rule can start a follower outside the property (7 m behind a slower
/// vehicle in its lane): seed 9199, whose UL starts 7.1 m behind UD at 8.0 against 5.6 m/s,
/// is the one supervised-policy collision in 10,000 episodes at both noise levels.
#[test]
fn some_paper_spawns_are_outside_the_property() {
    let mut sup = Supervisor::new(SupervisorConfig::default()).expect("default is sound");
    let scene = crate::control::initial_scene(&EpisodeSpec::generate(9199));
    let broken = sup.violations(&scene);
    assert!(
        broken
            .iter()
            .any(|v| v.follower.route == Route::UL && v.leader.route == Route::UD),
        "{broken:?}"
    );
    let outside = (0..10_000u64)
        .filter(|&seed| {
            let scene = crate::control::initial_scene(&EpisodeSpec::generate(seed));
            !sup.violations(&scene).is_empty()
        })
        .count();
    eprintln!("paper initial states outside the property, seeds 0..10000: {outside}");
    assert!(outside < 10_000);
}

/// Liveness: supervised `cruise` (everyone at full acceleration, nobody ever yields of its
/// own accord) at c1 = 1/15 on paper episodes that deadlocked under the earlier per-pair
/// clearance rule (in seed 69, DL, LU and UD stopped just inside the box, each waiting for
/// another, with DR, LD and UL queued behind them until the step limit). With one priority
/// list, the first vehicle of the list is never held, and every episode finishes.
#[test]
fn supervised_cruise_finishes_the_episodes_that_deadlocked_before() {
    use crate::control::simulator_scene;
    use crate::scenario::{Outcome, Simulator, WorldParams};
    let world = WorldParams {
        noise_c1: 1.0 / 15.0,
        ..WorldParams::default()
    };
    let mut sup = Supervisor::new(SupervisorConfig::for_world(&world)).expect("sound bound");
    let mut sim = Simulator::new(world);
    let (mut scene, mut accel) = (Vec::new(), Vec::new());
    for seed in [69, 424, 585, 1369, 1448, 1784, 1806, 1830] {
        sim.reset(&EpisodeSpec::generate(seed));
        sup.reset();
        let mut by_slot = vec![0.0; 8];
        while sim.outcome().is_none() {
            simulator_scene(sim.vehicles(), &mut scene);
            accel.clear();
            accel.resize(scene.len(), 5.0);
            sup.supervise(&scene, &mut accel);
            assert_waits_follow_the_list(&sup, &scene);
            let head = sup.priority_keys()[0];
            let i = scene
                .iter()
                .position(|v| v.key == head)
                .expect("head in scene");
            assert_eq!(
                accel[i], 5.0,
                "seed {seed}: the head of the list #{head} was held"
            );
            by_slot.iter_mut().for_each(|a| *a = 0.0);
            for (v, a) in scene.iter().zip(&accel) {
                by_slot[v.key] = *a;
            }
            sim.step(&by_slot);
        }
        assert_eq!(
            sim.outcome(),
            Some(Outcome::Success),
            "seed {seed} after {} steps",
            sim.steps()
        );
    }
}

/// A cycle of waits cannot be asked for: three vehicles stopped just inside the box on
/// DL, LU and UD (seed 69's deadlock), and a controller that sends all three in. Whatever
/// their keys, exactly one is the head of the list and keeps its command; it leaves, then
/// the next, and all three are through within 15 s.
#[test]
fn three_vehicles_stopped_in_the_box_cannot_wait_for_each_other() {
    for keys in [[1, 2, 3], [3, 2, 1], [2, 3, 1]] {
        let mut sup = Supervisor::new(SupervisorConfig::default()).expect("default is sound");
        let mut scene = vec![
            SceneVehicle {
                key: keys[0],
                route: Route::DL,
                s_m: 46.79,
                speed_mps: 0.0,
            },
            SceneVehicle {
                key: keys[1],
                route: Route::LU,
                s_m: 44.49,
                speed_mps: 0.0,
            },
            SceneVehicle {
                key: keys[2],
                route: Route::UD,
                s_m: 44.79,
                speed_mps: 0.0,
            },
        ];
        assert!(
            sup.violations(&scene).is_empty(),
            "{:?}",
            sup.violations(&scene)
        );
        for _ in 0..150 {
            if scene.is_empty() {
                break;
            }
            let mut a = vec![5.0; scene.len()];
            sup.supervise(&scene, &mut a);
            assert_waits_follow_the_list(&sup, &scene);
            let kept = a.iter().filter(|&&x| x == 5.0).count();
            assert!(kept >= 1, "nobody may go: {scene:?} {a:?}");
            for (v, a) in scene.iter_mut().zip(&a) {
                (v.s_m, v.speed_mps) =
                    crate::scenario::dynamics::step_prior(v.s_m, v.speed_mps, *a);
            }
            scene.retain(|v| v.s_m < v.route.passed_s_m());
        }
        assert!(scene.is_empty(), "keys {keys:?}: still waiting {scene:?}");
    }
}

/// The progress rule: the first vehicle of the list, held standing by its controller, is
/// moved once it has stood `PROGRESS_AFTER_CYCLES_DEFAULT` cycles, and only it (the one
/// behind it in its lane keeps its command); full braking is left alone; with the rule off
/// nothing is moved.
#[test]
fn a_standing_head_of_the_list_is_moved_after_the_progress_time() {
    use super::{PROGRESS_ACCEL_MPS2, PROGRESS_AFTER_CYCLES_DEFAULT};
    let scene = [
        SceneVehicle {
            key: 3,
            route: Route::DL,
            s_m: 30.0,
            speed_mps: 0.0,
        },
        SceneVehicle {
            key: 5,
            route: Route::DL,
            s_m: 10.0,
            speed_mps: 0.0,
        },
    ];
    let mut sup = Supervisor::new(SupervisorConfig::default()).expect("sound");
    for cycle in 1..PROGRESS_AFTER_CYCLES_DEFAULT {
        let mut a = [0.0, 0.0];
        sup.supervise(&scene, &mut a);
        assert_eq!(a, [0.0, 0.0], "cycle {cycle}: not yet");
    }
    let mut a = [0.0, 0.0];
    sup.supervise(&scene, &mut a);
    assert_eq!(
        a,
        [PROGRESS_ACCEL_MPS2, 0.0],
        "the head goes, the follower waits"
    );
    assert_eq!(sup.interventions().of_vehicle(3), 1);
    let mut a = [4.0, 0.0];
    sup.supervise(&scene, &mut a);
    assert_eq!(a, [4.0, 0.0], "a harder command is kept");
    let mut a = [-5.0, -5.0];
    sup.supervise(&scene, &mut a);
    assert_eq!(a, [-5.0, -5.0], "full braking is a deliberate hold");

    let mut off = Supervisor::new(SupervisorConfig {
        progress_after_cycles: None,
        ..SupervisorConfig::default()
    })
    .expect("sound");
    for _ in 0..3 * PROGRESS_AFTER_CYCLES_DEFAULT {
        let mut a = [0.0, 0.0];
        off.supervise(&scene, &mut a);
        assert_eq!(a, [0.0, 0.0]);
    }
}

/// The same property, the shadow's list and the absence of waiting cycles with the box-stall
/// rule on (a short allowance, so that it acts often): its moves and raised commands keep
/// every guarantee.
#[test]
fn the_property_holds_with_the_box_stall_rule() {
    let scenes = (property_scenes() / 2).max(4);
    let s = suite(scenes, Some(3));
    eprintln!("{s:?}");
    assert!(s.steps > 3_000 * scenes as u64, "{s:?}");
}

/// The box-stall rule's scene: key 1 deeper in the box and moving (the head of the list),
/// key 2 standing in the box on the opposite straight (no conflict with the head).
pub(crate) fn standing_in_the_box() -> [SceneVehicle; 2] {
    [
        SceneVehicle {
            key: 1,
            route: Route::DU,
            s_m: 50.0,
            speed_mps: 5.0,
        },
        SceneVehicle {
            key: 2,
            route: Route::UD,
            s_m: 46.0,
            speed_mps: 0.0,
        },
    ]
}

/// The library default with the box-stall rule on at 1 s (10 cycles), as the CLI runs it.
pub(crate) fn box_stall_config() -> SupervisorConfig {
    SupervisorConfig {
        box_stall_after_cycles: Some(10),
        ..SupervisorConfig::default()
    }
}

/// The box-stall rule: a vehicle standing in the box, second in the list, held by its
/// controller, has its command raised once it has crawled the allowance, and only then and
/// only with the rule on (the progress rule leaves it alone: it is not the head).
#[test]
fn a_vehicle_standing_in_the_box_is_raised_after_the_stall_time() {
    use super::PROGRESS_ACCEL_MPS2;
    let scene = standing_in_the_box();
    let config = box_stall_config();
    let mut on = Supervisor::new(config).expect("sound");
    let mut off = Supervisor::new(SupervisorConfig::default()).expect("sound");
    for cycle in 1..=30 {
        let mut a = [1.0, -0.1];
        on.supervise(&scene, &mut a);
        assert_eq!(on.priority_keys(), &[1, 2]);
        let expect = if cycle < 10 {
            -0.1
        } else {
            PROGRESS_ACCEL_MPS2
        };
        assert_eq!(a, [1.0, expect], "cycle {cycle}");
        let mut b = [1.0, -0.1];
        off.supervise(&scene, &mut b);
        assert_eq!(b, [1.0, -0.1], "cycle {cycle}, rule off");
    }
    // Full braking is a deliberate hold, as for the progress rule.
    let mut a = [1.0, -5.0];
    on.supervise(&scene, &mut a);
    assert_eq!(a, [1.0, -5.0]);
}

/// The box-stall rule's scope: with the default scope it moves a stalled vehicle only while
/// the deciding controller may hold vehicles in the box, though the watch counts every
/// cycle (so the rule acts the first cycle such a controller decides again); scoped to
/// every controller it acts whoever decides.
#[test]
fn the_box_stall_rule_applies_only_while_a_controller_that_may_stall_decides() {
    use super::{BoxStallScope, PROGRESS_ACCEL_MPS2};
    let scene = standing_in_the_box();
    let holders = box_stall_config();
    assert_eq!(holders.box_stall_scope, BoxStallScope::Holders);
    let every = SupervisorConfig {
        box_stall_scope: BoxStallScope::Every,
        ..holders
    };
    let mut scoped = Supervisor::new(holders).expect("sound");
    let mut everyone = Supervisor::new(every).expect("sound");
    scoped.set_decider_may_stall(false);
    everyone.set_decider_may_stall(false);
    for cycle in 1..=20 {
        let mut a = [1.0, -0.1];
        scoped.supervise(&scene, &mut a);
        assert_eq!(
            a,
            [1.0, -0.1],
            "cycle {cycle}: a planner decides, not moved"
        );
        let mut b = [1.0, -0.1];
        everyone.supervise(&scene, &mut b);
        let expect = if cycle < 10 {
            -0.1
        } else {
            PROGRESS_ACCEL_MPS2
        };
        assert_eq!(b, [1.0, expect], "cycle {cycle}: scope every");
    }
    // A controller that may stall takes over: the vehicle has crawled 20 cycles already.
    scoped.set_decider_may_stall(true);
    let mut a = [1.0, -0.1];
    scoped.supervise(&scene, &mut a);
    assert_eq!(a, [1.0, PROGRESS_ACCEL_MPS2]);
}

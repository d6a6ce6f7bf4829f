//! The shipped policies' commands, as the real-time controllers compute them (fast tanh,
//! batched products, pooling), on fixed scenes:
//!
//! - against the commands recorded with the exact code of commit f6636a0 (before the set
//!   policy's compute work, `tests/data/shipped_commands.json`; the files added later,
//!   recorded with the code they were added at): within 1e-5 m/s^2 on every vehicle;
//! - against a plain f64 evaluation of the same networks with the standard `tanh`: within
//!   5e-5 m/s^2 (f32 arithmetic alone is 1.8e-5 away on `traffic.json`, at f6636a0 too).
//!
//! `CROSSWAY_RECORD_COMMANDS=1 cargo test --release --test shipped_commands` rewrites the
//! recorded file from the code at hand (keep the entries of files that did not change).

use crossway::control::policy::guard::is_past_exit;
use crossway::control::policy::observation::{clear_slots, write_slot};
use crossway::control::policy::set::{SetFeatures, SetPolicyController, SetPolicyFile};
use crossway::control::policy::{slot_of_route, PolicyController, PolicyFile, OBS_DIM};
use crossway::control::{initial_scene, Controller, Scene, SceneVehicle};
use crossway::nn::Mlp;
use crossway::scenario::{EpisodeSpec, Route, WorldParams};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::Path;

/// Largest allowed difference from the recorded commands (m/s^2).
const RECORDED_TOLERANCE_MPS2: f64 = 1e-5;
/// Largest allowed difference from the f64 evaluation (m/s^2).
const EXACT_TOLERANCE_MPS2: f64 = 5e-5;
/// The recorded commands.
const RECORDED: &str = "tests/data/shipped_commands.json";
/// The policies checked.
const SET_POLICIES: [&str; 16] = [
    "policies/traffic.json",
    "policies/traffic-stage13.json",
    "policies/traffic-stage12.json",
    "policies/traffic-stage11.json",
    "policies/traffic-stage10.json",
    "policies/traffic-stage9.json",
    "policies/traffic-stage8.json",
    "policies/traffic-stage7.json",
    "policies/traffic-stage6.json",
    "policies/traffic-stage5.json",
    "policies/traffic-bigppo.json",
    "policies/traffic-vbc-ppo.json",
    "policies/traffic-wave-bc.json",
    "policies/traffic-vics-bc.json",
    "policies/traffic-fcfs-bc.json",
    "policies/traffic-vics-bc-s3.json",
];
/// The eight-slot policy checked.
const SLOT_POLICY: &str = "policies/ma-ppo.json";

/// `x` through `net` in f64: tanh hidden layers, linear output.
fn mlp_f64(net: &Mlp, x: &[f64]) -> Vec<f64> {
    let mut a = x.to_vec();
    for l in 0..net.num_layers() {
        let (w, b) = (net.layer_weights(l), net.layer_bias(l));
        let mut y: Vec<f64> = b.iter().map(|&v| f64::from(v)).collect();
        for (o, yo) in y.iter_mut().enumerate() {
            for (i, &ai) in a.iter().enumerate() {
                *yo += f64::from(w[(o, i)]) * ai;
            }
        }
        if l + 1 < net.num_layers() {
            y.iter_mut().for_each(|v| *v = v.tanh());
        }
        a = y;
    }
    a
}

/// Random scenes of 1 to 30 vehicles anywhere on the road, and the paper's initial scenes.
fn scenes() -> Vec<Vec<SceneVehicle>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    let mut out: Vec<Vec<SceneVehicle>> = (0..60)
        .map(|k| {
            (0..1 + k % 30)
                .map(|i| SceneVehicle {
                    key: 10 + i,
                    route: Route::ALL[rng.random_range(0..12)],
                    s_m: rng.random_range(0.0..75.0),
                    speed_mps: rng.random_range(0.0..10.0),
                })
                .collect()
        })
        .collect();
    out.extend((0..40).map(|k| initial_scene(&EpisodeSpec::generate(2_000_000 + k))));
    out
}

/// The controller's commands on [`scenes`], and the worst difference from the f64 network.
fn set_policy_commands(file: &str) -> (Vec<f64>, f64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let loaded = SetPolicyFile::load(&root.join(file), &WorldParams::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let net = loaded.policy.net.clone();
    let (own_dim, pair_dim, embed) = (net.sizes().own_dim, net.sizes().pair_dim, net.sizes().embed);
    let mut ctrl = SetPolicyController::new(loaded.policy);
    let mut features = SetFeatures::default();
    let (mut worst, mut commands) = (0.0f64, Vec::new());
    for (k, scene) in scenes().iter().enumerate() {
        let mut accel = vec![f64::NAN; scene.len()];
        let view = Scene {
            vehicles: scene,
            cycle: k as u64,
        };
        ctrl.reset();
        ctrl.decide(&view, &mut accel)
            .unwrap_or_else(|e| panic!("{e}"));
        features.reset();
        features.build(scene, k as u64);
        for (i, &got) in accel.iter().enumerate() {
            let own: Vec<f64> = features.own[i * own_dim..(i + 1) * own_dim]
                .iter()
                .map(|&v| f64::from(v))
                .collect();
            let embeddings: Vec<Vec<f64>> = (0..features.owner.len())
                .filter(|&p| features.owner[p] as usize == i)
                .map(|p| {
                    let pair = &features.pairs[p * pair_dim..(p + 1) * pair_dim];
                    let input: Vec<f64> = own
                        .iter()
                        .copied()
                        .chain(pair.iter().map(|&v| f64::from(v)))
                        .collect();
                    mlp_f64(net.encoder(), &input)
                })
                .collect();
            let mut mean = vec![0.0; embed];
            let mut max = vec![0.0; embed];
            for h in 0..embed {
                let column = embeddings.iter().map(|e| e[h]);
                if !embeddings.is_empty() {
                    mean[h] = column.clone().sum::<f64>() / embeddings.len() as f64;
                    max[h] = column.fold(f64::NEG_INFINITY, f64::max);
                }
            }
            let head_in: Vec<f64> = own.iter().chain(&mean).chain(&max).copied().collect();
            let expected = f64::from(crossway::control::policy::set::MEAN_SCALE_MPS2)
                * mlp_f64(net.head(), &head_in)[0];
            worst = worst.max((got - expected).abs());
        }
        commands.extend(&accel);
    }
    (commands, worst)
}

/// The eight-slot controller's commands on paper scenes (vehicles past their exit left
/// out), and the worst difference from the f64 network.
fn slot_policy_commands() -> (Vec<f64>, f64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = PolicyFile::load(&root.join(SLOT_POLICY), &WorldParams::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let (net, normalizer) = (file.policy.clone(), file.obs_normalizer.clone());
    let mut ctrl = PolicyController::from_file(file);
    let (mut worst, mut commands) = (0.0f64, Vec::new());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    for k in 0..200u64 {
        let mut scene = initial_scene(&EpisodeSpec::generate(2_000_000 + k));
        // Later in an episode: vehicles further along, other speeds.
        for v in &mut scene {
            v.s_m += rng.random_range(0.0..30.0) * (k % 3) as f64;
            v.speed_mps = rng.random_range(0.0..10.0);
        }
        let mut accel = vec![f64::NAN; scene.len()];
        let view = Scene {
            vehicles: &scene,
            cycle: 0,
        };
        if ctrl.decide(&view, &mut accel).is_err() {
            continue;
        }
        let mut obs = [0.0f32; OBS_DIM];
        clear_slots(&mut obs);
        for v in scene.iter().filter(|v| !is_past_exit(v)) {
            if let Some(slot) = slot_of_route(v.route) {
                write_slot(&mut obs, slot, v.route, v.s_m, v.speed_mps);
            }
        }
        let mut norm = [0.0f32; OBS_DIM];
        normalizer.normalize_one(&obs, &mut norm);
        let x: Vec<f64> = norm.iter().map(|&v| f64::from(v)).collect();
        let out = mlp_f64(&net, &x);
        for (v, &got) in scene.iter().zip(&accel) {
            if is_past_exit(v) {
                continue;
            }
            let slot = slot_of_route(v.route).expect("a slot route");
            worst = worst.max((got - out[slot]).abs());
            commands.push(got);
        }
    }
    (commands, worst)
}

#[test]
fn shipped_policies_give_the_recorded_commands_and_those_of_the_exact_network() {
    let mut all: Vec<(&str, (Vec<f64>, f64))> = SET_POLICIES
        .iter()
        .map(|&f| (f, set_policy_commands(f)))
        .collect();
    all.push((SLOT_POLICY, slot_policy_commands()));
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(RECORDED);
    if std::env::var_os("CROSSWAY_RECORD_COMMANDS").is_some() {
        let map: BTreeMap<&str, &Vec<f64>> = all.iter().map(|(f, (c, _))| (*f, c)).collect();
        let text = serde_json::to_string(&map).expect("serialise");
        std::fs::write(&path, text).expect("write the recorded commands");
    }
    let text = std::fs::read_to_string(&path).expect("the recorded commands");
    let recorded: BTreeMap<String, Vec<f64>> = serde_json::from_str(&text).expect("parse");
    for (file, (commands, exact_worst)) in &all {
        let old = &recorded[*file];
        assert_eq!(old.len(), commands.len(), "{file}: commands recorded");
        assert!(commands.len() > 1000, "{file}: {} commands", commands.len());
        let worst = old
            .iter()
            .zip(commands)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!("{file}: {worst:e} m/s^2 from recorded, {exact_worst:e} from exact");
        assert!(
            worst <= RECORDED_TOLERANCE_MPS2,
            "{file}: {worst} from recorded"
        );
        assert!(
            *exact_worst < EXACT_TOLERANCE_MPS2,
            "{file}: {exact_worst} from exact"
        );
    }
}

//! Tests of the trainer as a whole: a short smoke run, checkpoints, resume and the policy file.

use super::config::{Algo, TrainConfig};
use super::trainer::{TrainOptions, Trainer};
use crate::control::policy::{PolicyController, PolicyFile, PolicyFileError};
use crate::scenario::{VehicleState, WorldParams, SLOT_ROUTES};
use std::path::PathBuf;

/// One simulator state for unit tests: a vehicle on every slot route at `s_m`, `speed_mps`.
pub(super) fn slot_states(s_m: f64, speed_mps: f64) -> Vec<VehicleState> {
    SLOT_ROUTES
        .iter()
        .enumerate()
        .map(|(slot, &route)| VehicleState {
            slot,
            route,
            s_m,
            speed_mps,
            in_scene: true,
        })
        .collect()
}

fn tiny(algo: Algo, dir: &str) -> TrainOptions {
    let mut hp = TrainConfig::paper(algo);
    hp.iterations = 3;
    hp.workers = 4;
    hp.steps_per_worker = 64;
    hp.minibatch_per_worker = 16;
    hp.epochs = 2;
    hp.depth = 5;
    hp.virtual_batch = Some(100);
    hp.buffer_capacity = Some(1000);
    let dir = std::env::temp_dir().join(format!("crossway-learn-{}-{dir}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    TrainOptions {
        hp,
        world: WorldParams::default(),
        threads: 2,
        out: dir.join("tiny.json"),
        command: vec!["crossway".into(), "train".into(), "--test".into()],
        git_rev: "unknown".into(),
        git_dirty: false,
        checkpoint_every: 2,
        eval_every: 0,
    }
}

fn log_lines(p: &PathBuf) -> Vec<serde_json::Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn smoke_run_writes_log_checkpoint_and_loadable_policy() {
    for algo in [Algo::Ppo, Algo::MaPpo] {
        let opts = tiny(algo, algo.name());
        let mut t = Trainer::new(opts.clone()).unwrap();
        let before = t.controller();
        t.run(|_| {}).unwrap();
        assert_eq!(t.iterations_done(), 3);
        assert_eq!(t.real_samples(), 3 * 4 * 64);
        if algo == Algo::MaPpo {
            // 100 starts x up to 5 steps per iteration; episodes end early on terminals.
            assert!(t.virtual_samples() > 0 && t.virtual_samples() <= 3 * 100 * 5);
        } else {
            assert_eq!(t.virtual_samples(), 0);
        }
        let lines = log_lines(&opts.log_path());
        assert_eq!(lines.len(), 3);
        for (k, l) in lines.iter().enumerate() {
            assert_eq!(l["iteration"].as_u64(), Some(k as u64 + 1));
            for key in [
                "real_samples",
                "virtual_samples",
                "mean_episode_reward",
                "mean_episode_length",
                "success_rate",
                "wall_s",
            ] {
                assert!(l[key].is_number(), "{key} missing in {l}");
            }
        }
        let file = PolicyFile::load(&opts.out, &WorldParams::default()).unwrap();
        assert_eq!(file.training_config["algo"], algo.name());
        assert_eq!(file.provenance.real_samples, 3 * 4 * 64);
        assert_eq!(file.evaluation.as_ref().map(|e| e.episodes), Some(1000));
        // Training changed the network.
        let after = PolicyController::from_file(file);
        let mut a = [0.0f32; 8];
        let mut b = [0.0f32; 8];
        let obs = [
            20.0f32, 6.0, 22.0, 7.0, 25.0, 5.0, 18.0, 6.5, 27.0, 7.5, 16.0, 6.0, 21.0, 5.5, 29.0,
            8.0,
        ];
        before.clone().mean_action(&obs, &mut a);
        after.clone().mean_action(&obs, &mut b);
        assert_ne!(a, b);
    }
}

#[test]
fn resume_continues_from_checkpoint() {
    let mut opts = tiny(Algo::MaPpo, "resume");
    opts.hp.iterations = 2;
    let mut t = Trainer::new(opts.clone()).unwrap();
    t.run(|_| {}).unwrap();
    let mut more = opts.clone();
    more.hp.iterations = 3;
    let mut r = Trainer::resume(
        more.clone(),
        &opts.checkpoint_path(),
        &["iterations"],
        false,
    )
    .unwrap();
    assert_eq!(r.iterations_done(), 2);
    r.run(|_| {}).unwrap();
    assert_eq!(r.iterations_done(), 3);
    assert_eq!(log_lines(&opts.log_path()).len(), 3);
    let file = PolicyFile::load(&opts.out, &WorldParams::default()).unwrap();
    assert_eq!(file.provenance.earlier_commands.len(), 1);
    // A checkpoint of another algorithm, or another worker count, is refused; a setting
    // not given keeps the checkpoint's.
    let mut other = opts.clone();
    other.hp.algo = Algo::Ppo;
    other.hp.workers = 8;
    let refused = |given: &[&str]| {
        Trainer::resume(other.clone(), &opts.checkpoint_path(), given, false)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    assert!(refused(&["algo"]).contains("--algo cannot change on --resume"));
    assert!(refused(&["workers"]).contains("--workers cannot change on --resume"));
    let kept = Trainer::resume(other.clone(), &opts.checkpoint_path(), &["out"], false).unwrap();
    assert_eq!(
        (kept.options().hp.algo, kept.options().hp.workers),
        (Algo::MaPpo, 4)
    );
}

#[test]
fn resume_overrides_are_recorded_and_the_extensions_run() {
    let mut opts = tiny(Algo::MaPpo, "overrides");
    opts.hp.iterations = 1;
    let mut t = Trainer::new(opts.clone()).unwrap();
    t.run(|_| {}).unwrap();
    let mut more = opts.clone();
    more.hp.iterations = 3;
    more.hp.entropy_coef = 0.01;
    more.hp.lr_start = 1e-4;
    more.hp.exploration.noise_correlation = 0.9;
    more.hp.following_guide.guide_coef = 1.0;
    more.hp.yield_guide.yield_guide_coef = 0.5;
    more.hp.yield_guide.yield_guide_horizon_steps = 20;
    more.hp.yield_guide.yield_guide_epochs = 2;
    more.hp.yield_guide.yield_guide_nudge_mps2 = 0.5;
    more.hp.yield_guide.yield_guide_margin_m = 0.3;
    more.hp.max_grad_norm = 0.25;
    let given = [
        "iterations",
        "entropy_coef",
        "lr_start",
        "noise_correlation",
        "guide_coef",
        "yield_guide_coef",
        "yield_guide_horizon_steps",
        "yield_guide_epochs",
        "yield_guide_nudge_mps2",
        "yield_guide_margin_m",
    ];
    let mut r = Trainer::resume(more, &opts.checkpoint_path(), &given, true).unwrap();
    let hp = &r.options().hp;
    assert_eq!(
        (
            hp.entropy_coef,
            hp.lr_start,
            hp.exploration.noise_correlation,
            hp.following_guide.guide_coef
        ),
        (0.01, 1e-4, 0.9, 1.0)
    );
    assert_eq!(hp.lr_schedule_start, 1);
    assert_eq!(
        (
            hp.yield_guide.yield_guide_coef,
            hp.yield_guide.yield_guide_horizon_steps
        ),
        (0.5, 20)
    );
    // Not given: the checkpoint's.
    assert_eq!(hp.max_grad_norm, 0.5);
    let mut records = Vec::new();
    r.run(|rec| records.push(rec.clone())).unwrap();
    assert_eq!(records.len(), 2);
    // The schedule restarted at the checkpoint: 1e-4 at iteration 1, half of it at 2.
    assert!((records[0].lr - 1e-4).abs() < 1e-9 && (records[1].lr - 5e-5).abs() < 1e-9);
    // With both guides on, the following rule joins the yield guide's update: no separate
    // following update.
    assert!(records.iter().all(|rec| rec.guide.is_none()));
    // So did the yield guide, on every real state of these tiny iterations (fewer than its
    // 8192): the untrained policy's predictions collide in some of them.
    assert!(records
        .iter()
        .all(|rec| rec.yield_guide.is_some_and(|y| y.flagged >= y.states)));
    assert!(records
        .iter()
        .any(|rec| rec.yield_guide.is_some_and(|y| y.states > 0)));
    let file = PolicyFile::load(&opts.out, &WorldParams::default()).unwrap();
    assert_eq!(file.training_config["guide_coef"], 1.0);
    assert_eq!(file.training_config["yield_guide_margin_m"], 0.3);
    assert_eq!(file.provenance.earlier_commands.len(), 1);
    // The following guide alone runs its own update (it reports its states even when the
    // rule never fired).
    let mut once_more = opts.clone();
    once_more.hp.iterations = 4;
    once_more.hp.yield_guide.yield_guide_coef = 0.0;
    let given = ["iterations", "yield_guide_coef"];
    let mut f = Trainer::resume(once_more, &opts.checkpoint_path(), &given, false).unwrap();
    let mut records = Vec::new();
    f.run(|rec| records.push(rec.clone())).unwrap();
    assert_eq!(records.len(), 1);
    assert!(records[0].guide.is_some() && records[0].yield_guide.is_none());
    // An override out of range is refused with the reason.
    let mut bad = opts.clone();
    bad.hp.exploration.noise_correlation = 1.5;
    let e = Trainer::resume(bad, &opts.checkpoint_path(), &["noise_correlation"], false)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("noise_correlation"), "{e}");
}

#[test]
fn corrupt_or_mismatching_policy_files_are_refused() {
    let opts = tiny(Algo::Ppo, "corrupt");
    let t = Trainer::new(opts.clone()).unwrap();
    let file = t.policy_file();
    let world = WorldParams::default();
    let text = serde_json::to_string(&file).unwrap();
    // Round trip.
    let back = PolicyFile::from_json(&text, "mem", &world).unwrap();
    assert_eq!(back.policy, file.policy);
    assert_eq!(back.training_config, file.training_config);
    // Truncated.
    let e = PolicyFile::from_json(&text[..text.len() / 2], "mem", &world).unwrap_err();
    assert!(matches!(e, PolicyFileError::Parse { .. }), "{e}");
    // Wrong world (different noise).
    let noisy = WorldParams {
        noise_c1: 1.0 / 6.0,
        ..world
    };
    let e = PolicyFile::from_json(&text, "mem", &noisy).unwrap_err();
    assert!(
        e.to_string().contains("scenario parameters mismatch"),
        "{e}"
    );
    // Future version and foreign format.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["format_version"] = 99.into();
    let e = PolicyFile::from_json(&v.to_string(), "mem", &world).unwrap_err();
    assert!(e.to_string().contains("format_version mismatch"), "{e}");
    let e = PolicyFile::from_json("{\"format\":\"other\"}", "mem", &world).unwrap_err();
    assert!(e.to_string().contains("format mismatch"), "{e}");
    // Corrupt weights (one value missing).
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["policy"]["layers"][0]["weights"]
        .as_array_mut()
        .unwrap()
        .pop();
    let e = PolicyFile::from_json(&v.to_string(), "mem", &world).unwrap_err();
    assert!(e.to_string().contains("layer 0 weights"), "{e}");
    // Changed slot order.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["observation"]["slots"][0] = "DU".into();
    let e = PolicyFile::from_json(&v.to_string(), "mem", &world).unwrap_err();
    assert!(e.to_string().contains("observation layout mismatch"), "{e}");
    // The training configuration is provenance: loading never validates it (a setting out
    // of today's trainer's range, or one it no longer knows, still loads).
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["hyperparameters"]["train_seed_limit"] = 2_000_000.into();
    v["hyperparameters"]["focus_failures"] = 0.5.into();
    v["hyperparameters"]["epochs"] = (-1).into();
    assert!(PolicyFile::from_json(&v.to_string(), "mem", &world).is_ok());
    // Missing file.
    let e = PolicyFile::load(&opts.out.with_file_name("missing.json"), &world).unwrap_err();
    assert!(matches!(e, PolicyFileError::Io { .. }));
}

/// Every shipped policy file loads, and its validation-set figures, evaluated again through
/// the trainer's evaluation (the `eval` harness), are the ones the file records.
#[test]
fn shipped_policies_load_and_give_their_recorded_figures() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with(".json") || name.ends_with(".ckpt.json") {
            continue;
        }
        // Set policies have their own check (learn::traffic::tests).
        let text = std::fs::read_to_string(&path).unwrap();
        if text.contains("\"kind\": \"set\"") {
            continue;
        }
        let world = WorldParams::default();
        let file = PolicyFile::load(&path, &world).unwrap_or_else(|e| panic!("{name}: {e}"));
        let recorded = file.evaluation.clone().expect("evaluated");
        let ctrl = PolicyController::from_file(file);
        let now = super::evaluate::evaluate_on_validation_set(&ctrl, world, 2).unwrap();
        assert_eq!(
            (
                now.first_seed,
                now.episodes,
                now.success_rate,
                now.collision_rate
            ),
            (
                recorded.first_seed,
                recorded.episodes,
                recorded.success_rate,
                recorded.collision_rate
            ),
            "{name}"
        );
        assert_eq!(now.timeout_rate, recorded.timeout_rate, "{name}");
        assert_eq!(
            now.mean_episode_length, recorded.mean_episode_length,
            "{name}"
        );
        // Summed in episode order now (per thread share before): the same to rounding.
        let ratio_gap =
            (now.mean_length_ratio_free_flow - recorded.mean_length_ratio_free_flow).abs();
        assert!(ratio_gap < 1e-12, "{name}: {now:?} vs {recorded:?}");
        checked += 1;
    }
    assert!(checked >= 7, "only {checked} policy files");
}

/// Every shipped checkpoint resumes (its configuration is read as recorded).
#[test]
fn shipped_checkpoints_resume() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies");
    for name in ["ma-ppo.ckpt.json", "ppo.ckpt.json"] {
        let path = dir.join(name);
        let text = std::fs::read_to_string(&path).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let algo = if v["hp"]["algo"] == "ppo" {
            Algo::Ppo
        } else {
            Algo::MaPpo
        };
        let out = std::env::temp_dir().join(format!(
            "crossway-learn-{}-shipped-{name}",
            std::process::id()
        ));
        let mut opts = tiny(algo, "shipped");
        opts.out = out;
        let t = Trainer::resume(opts, &path, &["algo"], false)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let hp = &t.options().hp;
        assert_eq!(
            u64::from(t.iterations_done()),
            v["iterations_done"].as_u64().unwrap()
        );
        assert_eq!((hp.workers, hp.steps_per_worker), (16, 2048), "{name}");
        assert_eq!(
            u64::from(hp.iterations),
            v["hp"]["iterations"].as_u64().unwrap()
        );
        assert_eq!(
            f64::from(hp.yield_guide.yield_guide_coef),
            v["hp"]["yield_guide_coef"].as_f64().unwrap_or(0.0)
        );
    }
}

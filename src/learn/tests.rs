//! Tests of the trainer as a whole: a short smoke run, checkpoints, resume and the policy file.

use super::trainer::{ResumeOverrides, TrainOptions, Trainer};
use crate::control::policy::{
    Algo, Hyperparameters, PolicyController, PolicyFile, PolicyFileError,
};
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
    let mut hp = Hyperparameters::paper(algo);
    hp.iterations = 3;
    hp.workers = 4;
    hp.steps_per_worker = 64;
    hp.minibatch_per_worker = 16;
    hp.epochs = 2;
    hp.depth = 5;
    hp.virtual_batch = 100;
    hp.buffer_capacity = 1000;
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
        assert_eq!(file.hyperparameters.algo, algo);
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
    let mut r =
        Trainer::resume(more.clone(), &opts.checkpoint_path(), &Default::default()).unwrap();
    assert_eq!(r.iterations_done(), 2);
    r.run(|_| {}).unwrap();
    assert_eq!(r.iterations_done(), 3);
    assert_eq!(log_lines(&opts.log_path()).len(), 3);
    let file = PolicyFile::load(&opts.out, &WorldParams::default()).unwrap();
    assert_eq!(file.provenance.earlier_commands.len(), 1);
    // A checkpoint of another algorithm is refused.
    let mut other = opts.clone();
    other.hp.algo = Algo::Ppo;
    assert!(Trainer::resume(other, &opts.checkpoint_path(), &Default::default()).is_err());
}

#[test]
fn resume_overrides_are_recorded_and_the_extensions_run() {
    let mut opts = tiny(Algo::MaPpo, "overrides");
    opts.hp.iterations = 1;
    let mut t = Trainer::new(opts.clone()).unwrap();
    t.run(|_| {}).unwrap();
    let mut more = opts.clone();
    more.hp.iterations = 3;
    let overrides = ResumeOverrides {
        entropy_coef: Some(0.01),
        focus_failures: Some(0.5),
        lr_start: Some(1e-4),
        noise_correlation: Some(0.9),
        guide_coef: Some(1.0),
        yield_guide_coef: Some(0.5),
        yield_guide_horizon_steps: Some(20),
        yield_guide_epochs: Some(2),
        yield_guide_nudge_mps2: Some(0.5),
        yield_guide_margin_m: Some(0.3),
        replay_failures: Some(0.5),
        restart_lr_schedule: true,
    };
    let mut r = Trainer::resume(more, &opts.checkpoint_path(), &overrides).unwrap();
    let hp = &r.options().hp;
    assert_eq!(
        (
            hp.entropy_coef,
            hp.focus_failures,
            hp.lr_start,
            hp.noise_correlation,
            hp.guide_coef
        ),
        (0.01, 0.5, 1e-4, 0.9, 1.0)
    );
    assert_eq!(hp.lr_schedule_start, 1);
    assert_eq!(
        (hp.yield_guide_coef, hp.yield_guide_horizon_steps),
        (0.5, 20)
    );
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
    assert_eq!(file.hyperparameters.guide_coef, 1.0);
    assert_eq!(file.provenance.earlier_commands.len(), 1);
    // The following guide alone runs its own update (it reports its states even when the
    // rule never fired).
    let mut once_more = opts.clone();
    once_more.hp.iterations = 4;
    let following_only = ResumeOverrides {
        yield_guide_coef: Some(0.0),
        ..Default::default()
    };
    let mut f = Trainer::resume(once_more, &opts.checkpoint_path(), &following_only).unwrap();
    let mut records = Vec::new();
    f.run(|rec| records.push(rec.clone())).unwrap();
    assert_eq!(records.len(), 1);
    assert!(records[0].guide.is_some() && records[0].yield_guide.is_none());
    // An override out of range is refused with the reason.
    let bad = ResumeOverrides {
        focus_failures: Some(1.5),
        ..Default::default()
    };
    let e = Trainer::resume(opts.clone(), &opts.checkpoint_path(), &bad)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("focus_failures"), "{e}");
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
    assert_eq!(back.hyperparameters, file.hyperparameters);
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
    // Training seeds reaching into the held-out range.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["hyperparameters"]["train_seed_limit"] = 2_000_000.into();
    let e = PolicyFile::from_json(&v.to_string(), "mem", &world).unwrap_err();
    assert!(e.to_string().contains("held-out"), "{e}");
    // Missing file.
    let e = PolicyFile::load(&opts.out.with_file_name("missing.json"), &world).unwrap_err();
    assert!(matches!(e, PolicyFileError::Io { .. }));
}

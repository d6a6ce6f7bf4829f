//! Tests of set-policy training: collection labels what the teacher does, and the
//! regression fits the labels.

use super::bc::{regress, BcLoss, BcWorkspace, RegressSettings, SetAdam};
use super::collect::{collect, Driver, EpisodePlan, Source};
use super::dataset::Dataset;
use super::{BcTeacher, SetTeacher, SetTeacherMode, TeacherSpec, DEFAULT_VICS_TEACHER_ITERATIONS};
use crate::control::policy::set::SetPolicy;
use crate::scenario::WorldParams;
use rand::SeedableRng;

fn policy() -> SetPolicy {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    SetPolicy::new(-0.7, &mut rng).expect("policy")
}

/// The set-policy training settings `crossway train --world traffic ARGS...` would give.
fn config_from(args: &[&str]) -> super::TrafficTrainConfig {
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        traffic: super::TrafficTrainConfig,
    }
    let Cli { traffic } =
        clap::Parser::parse_from(std::iter::once("t").chain(args.iter().copied()));
    traffic
}

/// One episode from `source` (seed 11, every second step recorded) driven by the teacher
/// of `spec`: checks that nothing collided, vehicles passed, rows were recorded and every
/// label is within the scaled command range.
fn teacher_episode(p: &SetPolicy, spec: &TeacherSpec, source: Source) -> super::collect::Collected {
    let plan = EpisodePlan {
        source,
        driver: Driver::Teacher,
        seed: 11,
    };
    let c = collect(&plan, p, &WorldParams::default(), 2, spec).expect("collects");
    assert_eq!(c.collisions, 0, "{source:?}");
    assert!(c.passed > 0 && c.chunk.rows() > 0, "{source:?}");
    assert!(c.chunk.data.target.iter().all(|t| (-1.0..=1.0).contains(t)));
    c
}

#[test]
fn the_teacher_drives_waves_and_traffic_without_collisions_and_labels_every_recorded_vehicle() {
    let p = policy();
    for source in [
        Source::Wave,
        Source::Traffic {
            flow_vph: 2400.0,
            duration_s: 30.0,
        },
    ] {
        let c = teacher_episode(&p, &TeacherSpec::FCFS, source);
        // Every second step recorded: about half the vehicle-steps.
        let rows = c.chunk.rows() as u64;
        assert!(rows * 2 >= c.vehicle_steps - 40 && rows * 2 <= c.vehicle_steps + 40);
    }
}

#[test]
fn regression_fits_the_teachers_commands() {
    let world = WorldParams::default();
    let mut p = policy();
    let mut data = Dataset::new(100_000);
    for seed in 0..3 {
        let plan = EpisodePlan {
            source: Source::Traffic {
                flow_vph: 1800.0,
                duration_s: 40.0,
            },
            driver: Driver::Teacher,
            seed,
        };
        data.push(
            collect(&plan, &p, &world, 1, &TeacherSpec::FCFS)
                .expect("collects")
                .chunk,
        );
    }
    let mut adam = SetAdam::new(&p);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut ws = BcWorkspace::default();
    let settings = |updates| RegressSettings {
        updates,
        minibatch: 256,
        lr: 1e-3,
        loss: BcLoss::Mse,
    };
    let first = regress(&mut p, &mut adam, &data, settings(20), &mut rng, &mut ws);
    regress(&mut p, &mut adam, &data, settings(400), &mut rng, &mut ws);
    let last = regress(&mut p, &mut adam, &data, settings(20), &mut rng, &mut ws);
    assert!(last < 0.7 * first, "loss {first} -> {last}");
}

/// The saturating loss charges nothing where target and output both sit at or past the
/// same command limit, and is the squared error everywhere else.
#[test]
fn the_saturating_loss_ignores_outputs_past_a_limit_the_target_is_at() {
    let (mse, sat) = (BcLoss::Mse, BcLoss::Saturating);
    assert_eq!(sat.error(-3.0, -1.0), 0.0);
    assert_eq!(sat.error(1.5, 1.0), 0.0);
    assert_eq!(mse.error(-3.0, -1.0), -2.0);
    // Inside the limits, or past the other limit, or on the wrong side: the plain error.
    for (y, t) in [
        (0.2, 0.5),
        (-3.0, 1.0),
        (0.5, -1.0),
        (0.9, 1.0),
        (-0.5, -1.0),
    ] {
        assert_eq!(sat.error(y, t), mse.error(y, t), "{y} {t}");
        assert_ne!(sat.error(y, t), 0.0);
    }
}

/// The shipped set policy loads, and its recorded test-set figures come out again: the
/// paper's test set bare, and the supervised open-traffic run at 1800 veh/h.
#[test]
fn the_shipped_set_policy_gives_its_recorded_test_figures() {
    use crate::control::policy::set::SetPolicyFile;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic.json");
    let world = WorldParams::default();
    let file = SetPolicyFile::load(&path, &world).expect("the shipped set policy loads");
    let recorded = file.evaluation.clone().expect("evaluated");
    assert_eq!(recorded.set, "test");
    let specs = crate::eval::test_set();
    let now = super::evaluate::episodes(
        &file.policy,
        &world,
        false,
        &specs,
        crate::eval::TEST_FIRST_SEED,
        2,
    )
    .expect("runs");
    assert_eq!(Some(now), recorded.episodes);
    let run = recorded
        .traffic
        .iter()
        .find(|f| f.controller == "policy" && f.flow_vph == 1800.0)
        .expect("a bare run at 1800 veh/h");
    // The bare run: the supervised figures in the file were made with the supervisor of
    // the commit the policy was trained at (its `git_rev`), which has changed since.
    let again = super::evaluate::traffic_run(
        &file.policy,
        &world,
        false,
        run.flow_vph,
        run.seed,
        60.0,
        run.window_s,
    )
    .expect("runs");
    assert_eq!(
        (again.served, again.collisions),
        (run.served, run.collisions)
    );
    assert!((again.delay_mean_s - run.delay_mean_s).abs() < 1e-9);
}

/// The VICS teacher (supervised, an iteration cap instead of a wall budget) drives a wave and a short stretch of
/// traffic without collisions, labels every recorded vehicle, gives the same labels twice
/// (its work is bounded by iterations, not by the clock) and not fcfs's labels.
#[test]
fn the_vics_teacher_labels_reproducibly_and_differs_from_fcfs() {
    let world = WorldParams::default();
    let p = policy();
    for source in [
        Source::Wave,
        Source::Traffic {
            flow_vph: 1800.0,
            duration_s: 15.0,
        },
    ] {
        let plan = EpisodePlan {
            source,
            driver: Driver::Teacher,
            seed: 11,
        };
        let vics = TeacherSpec {
            kind: BcTeacher::Vics,
            vics_max_iterations: DEFAULT_VICS_TEACHER_ITERATIONS,
            wave_policy: None,
            set_policy: None,
        };
        let c = collect(&plan, &p, &world, 2, &vics).expect("collects");
        assert_eq!(c.collisions, 0, "{source:?}");
        assert!(c.passed > 0 && c.chunk.rows() > 0, "{source:?}");
        assert!(c.chunk.data.target.iter().all(|t| (-1.0..=1.0).contains(t)));
        let again = collect(&plan, &p, &world, 2, &vics).expect("collects");
        assert_eq!(c.chunk.data.target, again.chunk.data.target, "{source:?}");
        let fcfs = collect(&plan, &p, &world, 2, &TeacherSpec::FCFS).expect("collects");
        assert_ne!(c.chunk.data.target, fcfs.chunk.data.target, "{source:?}");
    }
}

/// `--bc-wave-policy`: the eight-slot policy labels the paper's waves (without a collision,
/// and not as fcfs would), while open traffic keeps the `--bc-teacher`'s labels.
#[test]
fn the_wave_policy_teaches_the_waves_only() {
    let world = WorldParams::default();
    let p = policy();
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/ma-ppo.json");
    let config = config_from(&["--bc-wave-policy", file.to_str().expect("utf-8 path")]);
    let spec = TeacherSpec::of(&config, &world).expect("loads the eight-slot file");
    assert!(spec.wave_policy.is_some() && spec.kind == BcTeacher::Fcfs);
    for (source, same_as_fcfs) in [
        (Source::Wave, false),
        (
            Source::Traffic {
                flow_vph: 1800.0,
                duration_s: 15.0,
            },
            true,
        ),
    ] {
        let plan = EpisodePlan {
            source,
            driver: Driver::Teacher,
            seed: 11,
        };
        let c = collect(&plan, &p, &world, 2, &spec).expect("collects");
        assert_eq!(c.collisions, 0, "{source:?}");
        assert!(c.passed > 0, "{source:?}");
        let fcfs = collect(&plan, &p, &world, 2, &TeacherSpec::FCFS).expect("collects");
        assert_eq!(
            c.chunk.data.target == fcfs.chunk.data.target,
            same_as_fcfs,
            "{source:?}"
        );
    }
    // A set-policy file is refused with a message that says what to give.
    let mut bad = config.clone();
    bad.bc_wave_policy =
        Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic.json"));
    let err = TeacherSpec::of(&bad, &world).expect_err("a set file is refused");
    assert!(err.to_string().contains("eight-slot"), "{err}");
}

/// One DAgger round with the VICS teacher, started from the shipped set policy
/// (`--bc-init`), runs: the learner drives from the first round on, rows are added, and the
/// file records the teacher.
#[test]
fn a_round_with_the_vics_teacher_from_an_initial_policy_runs() {
    use super::{TrafficTrainOptions, TrafficTrainer};
    let init = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic.json");
    let traffic = config_from(&[
        "--bc-teacher",
        "vics",
        "--bc-init",
        init.to_str().expect("utf-8 path"),
        "--bc-rounds",
        "1",
        "--bc-episodes",
        "2",
        "--bc-episode-s",
        "10",
        "--bc-updates",
        "20",
        "--wave-share",
        "0.5",
        "--train-flow-max-vph",
        "1800",
        "--val-window-s",
        "5",
    ]);
    let out = std::env::temp_dir().join(format!("crossway-vics-bc-{}.json", std::process::id()));
    let opts = TrafficTrainOptions {
        seed: 5,
        config: traffic,
        world: WorldParams::default(),
        threads: 2,
        out: out.clone(),
        command: vec!["test".into()],
        git_rev: "test".into(),
        git_dirty: false,
    };
    let mut trainer = TrafficTrainer::new(opts).expect("trainer");
    let record = trainer.round().expect("a round runs");
    assert_eq!(record.round, 1);
    assert!(record.new_rows > 0 && record.loss.is_finite());
    let file = trainer.policy_file(None);
    assert_eq!(
        file.training_config["method"],
        serde_json::json!("dagger-bc of supervised:vics")
    );
    assert_eq!(
        file.training_config["bc_teacher"],
        serde_json::json!("vics")
    );
    // The initial file's commands come first in the provenance.
    let init_file =
        crate::control::policy::set::SetPolicyFile::load(&init, &WorldParams::default())
            .expect("initial file");
    assert_eq!(
        file.provenance.earlier_commands.last(),
        Some(&init_file.provenance.command)
    );
    for ext in ["log.jsonl", "ckpt.json"] {
        let _ = std::fs::remove_file(out.with_extension(ext));
    }
}

/// `--val-sweep`: bare and supervised runs at every sweep flow, the supervised one at the
/// top flow reported as before, and a score that starts from the mean supervised delay.
#[test]
fn the_sweep_validation_runs_every_flow_bare_and_supervised() {
    use super::trainer::{validate, VAL_SWEEP_FLOWS_VPH};
    let traffic = config_from(&["--val-sweep", "--val-window-s", "5"]);
    let world = WorldParams::default();
    let policy = shipped_set_policy(&world);
    let v = validate(&policy, &world, &traffic, 2).expect("validates");
    assert_eq!(v.bare.len(), VAL_SWEEP_FLOWS_VPH.len());
    assert_eq!(v.supervised_sweep.len(), VAL_SWEEP_FLOWS_VPH.len());
    assert_eq!(v.supervised_sweep.last(), Some(&v.supervised));
    assert_eq!(v.waves.episodes, 1000);
    let mean = v
        .supervised_sweep
        .iter()
        .map(|f| f.delay_mean_s)
        .sum::<f64>()
        / VAL_SWEEP_FLOWS_VPH.len() as f64;
    assert!(
        mean.is_finite() && v.score >= mean - 1e-12,
        "{} vs {mean}",
        v.score
    );
    assert!(v.supervised_sweep.iter().all(|f| f.collisions == 0));
}

/// `--val-waves N` sets the validation's paper waves, and refuses zero.
#[test]
fn the_validation_runs_as_many_waves_as_asked() {
    use super::trainer::validate;
    let traffic = config_from(&["--val-window-s", "5", "--val-waves", "37"]);
    let world = WorldParams::default();
    let policy = shipped_set_policy(&world);
    let v = validate(&policy, &world, &traffic, 2).expect("validates");
    assert_eq!(v.waves.episodes, 37);
    let zero = config_from(&["--val-waves", "0"]);
    assert!(super::trainer::check_config(&zero).is_err());
}

/// `--bc-teacher-policy`: a set-policy file behind the supervisor labels every episode
/// (waves and traffic, without a collision, not as fcfs would); an eight-slot file, or the
/// option beside `--bc-wave-policy`, is refused with a message that says what to give.
#[test]
fn a_set_policy_file_teaches_every_episode_behind_the_supervisor() {
    let world = WorldParams::default();
    let p = policy();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let set_file = root.join("policies/traffic.json");
    let set_arg = set_file.to_str().expect("utf-8 path");
    let config = config_from(&["--bc-teacher-policy", set_arg]);
    let spec = TeacherSpec::of(&config, &world).expect("loads the set-policy file");
    assert!(spec.set_policy.is_some());
    for source in [
        Source::Wave,
        Source::Traffic {
            flow_vph: 2400.0,
            duration_s: 20.0,
        },
    ] {
        let c = teacher_episode(&p, &spec, source);
        let fcfs = teacher_episode(&p, &TeacherSpec::FCFS, source);
        assert_ne!(c.chunk.data.target, fcfs.chunk.data.target, "{source:?}");
    }
    let eight_slot = root.join("policies/ma-ppo.json");
    let eight_arg = eight_slot.to_str().expect("utf-8 path");
    let err = TeacherSpec::of(&config_from(&["--bc-teacher-policy", eight_arg]), &world)
        .expect_err("an eight-slot file is refused");
    assert!(err.to_string().contains("set-policy file"), "{err}");
    let both = config_from(&[
        "--bc-teacher-policy",
        set_arg,
        "--bc-wave-policy",
        eight_arg,
    ]);
    let err = TeacherSpec::of(&both, &world).expect_err("both teachers are refused");
    assert!(err.to_string().contains("--bc-wave-policy"), "{err}");
}

#[test]
fn fresh_networks_take_the_sizes_of_the_settings_and_refuse_zero() {
    let c = config_from(&[
        "--set-encoder-hidden",
        "40",
        "--set-embed",
        "20",
        "--set-head-hidden",
        "56",
    ]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let p = SetPolicy::with_sizes(c.fresh_sizes(), -0.7, &mut rng).expect("policy");
    let s = p.net.sizes();
    assert_eq!((s.encoder_hidden, s.embed, s.head_hidden), (40, 20, 56));
    assert_eq!(
        (s.own_dim, s.pair_dim, s.out_dim),
        (
            crate::control::policy::set::OWN_DIM,
            crate::control::policy::set::PAIR_DIM,
            1
        )
    );
    p.validate().expect("a valid policy");
    let d = config_from(&[]).fresh_sizes();
    assert_eq!(d, crate::control::policy::set::POLICY_SET_SIZES);
    let zero = config_from(&["--set-embed", "0"]);
    assert!(super::trainer::check_config(&zero).is_err());
}

/// The mode of a spec's set-policy teacher.
fn mode_of(spec: TeacherSpec) -> SetTeacherMode {
    spec.set_policy.expect("a set-policy teacher").mode
}

/// `--bc-teacher-rollout` improves the `--bc-teacher-policy` file by rollouts (full
/// acceleration held 2 s by default) and is refused, with what to give, without one.
#[test]
fn the_rollout_teacher_needs_a_set_policy_and_takes_its_settings() {
    let world = WorldParams::default();
    let err = TeacherSpec::of(&config_from(&["--bc-teacher-rollout"]), &world)
        .expect_err("no policy to improve");
    assert!(err.to_string().contains("--bc-teacher-policy"), "{err}");
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic.json");
    let path = file.to_str().expect("utf-8 path");
    let spec = TeacherSpec::of(
        &config_from(&[
            "--bc-teacher-policy",
            path,
            "--bc-teacher-rollout",
            "--bc-rollout-hold-s",
            "1.5",
        ]),
        &world,
    )
    .expect("loads the set policy");
    let SetTeacherMode::Rollout(rollout, labels) = mode_of(spec) else {
        panic!("a rollout teacher");
    };
    assert_eq!((rollout.hold_steps, rollout.horizon_steps), (15, 60));
    assert_eq!(rollout.candidates_mps2, vec![5.0]);
    assert_eq!(labels, super::RolloutLabels::Sent);
    let changed = TeacherSpec::of(
        &config_from(&[
            "--bc-teacher-policy",
            path,
            "--bc-teacher-rollout",
            "--bc-rollout-labels",
            "changed",
        ]),
        &world,
    )
    .expect("takes the labels");
    assert!(matches!(
        mode_of(changed),
        SetTeacherMode::Rollout(_, super::RolloutLabels::Changed)
    ));
    let raised = TeacherSpec::of(
        &config_from(&["--bc-teacher-policy", path, "--bc-teacher-full-above", "0"]),
        &world,
    )
    .expect("a raised teacher");
    assert_eq!(
        mode_of(raised),
        SetTeacherMode::Raised {
            above_mps2: 0.0,
            labels: super::RaisedLabels::Full
        }
    );
    let bound = TeacherSpec::of(
        &config_from(&[
            "--bc-teacher-policy",
            path,
            "--bc-teacher-full-above",
            "0",
            "--bc-raised-labels",
            "bound",
        ]),
        &world,
    )
    .expect("a raised teacher with bound labels");
    assert!(matches!(
        mode_of(bound),
        SetTeacherMode::Raised {
            labels: super::RaisedLabels::Bound,
            ..
        }
    ));
    for bad in [
        &["--bc-teacher-full-above", "0"][..],
        &[
            "--bc-teacher-policy",
            path,
            "--bc-teacher-rollout",
            "--bc-teacher-full-above",
            "0",
        ],
    ] {
        let err = TeacherSpec::of(&config_from(bad), &world).expect_err("refused");
        assert!(err.to_string().contains("--bc-teacher-full-above"), "{err}");
    }
    let bad = config_from(&[
        "--bc-teacher-policy",
        path,
        "--bc-teacher-rollout",
        "--bc-rollout-hold-s=-1",
    ]);
    assert!(TeacherSpec::of(&bad, &world).is_err());
}

/// The raised teacher's labels: full acceleration above the threshold, or (`bound`) what
/// the supervisor sends there; the same drive either way, the same labels elsewhere.
#[test]
fn raised_labels_are_full_acceleration_or_the_supervisors_bound() {
    let world = WorldParams::default();
    let shipped = shipped_set_policy(&world);
    let spec = |labels| TeacherSpec {
        set_policy: Some(SetTeacher {
            policy: std::sync::Arc::new(shipped.clone()),
            mode: SetTeacherMode::Raised {
                above_mps2: 0.0,
                labels,
            },
        }),
        ..TeacherSpec::FCFS
    };
    let plan = EpisodePlan {
        source: Source::Traffic {
            flow_vph: 3000.0,
            duration_s: 60.0,
        },
        driver: Driver::Teacher,
        seed: 4,
    };
    let full =
        collect(&plan, &shipped, &world, 1, &spec(super::RaisedLabels::Full)).expect("collects");
    let bound = collect(
        &plan,
        &shipped,
        &world,
        1,
        &spec(super::RaisedLabels::Bound),
    )
    .expect("collects");
    assert_eq!(full.vehicle_steps, bound.vehicle_steps, "the same drive");
    assert_eq!(full.collisions, 0);
    let (f, b) = (&full.chunk.data.target, &bound.chunk.data.target);
    assert_eq!(f.len(), b.len());
    let (mut raised, mut lowered) = (0, 0);
    for (&f, &b) in f.iter().zip(b) {
        if f < 1.0 {
            assert_eq!(f, b, "an unraised label changed");
        } else {
            raised += 1;
            assert!(b <= 1.0);
            lowered += usize::from(b < 1.0);
        }
    }
    assert!(
        raised > 0 && lowered > 0,
        "{raised} raised, {lowered} lowered"
    );
}

/// The shipped set policy, `policies/traffic.json`.
fn shipped_set_policy(world: &WorldParams) -> crate::control::policy::set::SetPolicy {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic.json");
    crate::control::policy::set::SetPolicyFile::load(&file, world)
        .expect("the shipped set policy loads")
        .policy
}

#[test]
fn cloning_with_the_list_input_carries_the_list_in_every_driver_and_only_then() {
    use crate::control::policy::set::PAIR_DIM;
    let world = WorldParams::default();
    let source = Source::Traffic {
        flow_vph: 3000.0,
        duration_s: 40.0,
    };
    // The list column of every collected pair row.
    let list_column = |c: &super::collect::Collected| -> Vec<f32> {
        c.chunk
            .data
            .pairs
            .chunks(PAIR_DIM)
            .map(|row| row[PAIR_DIM - 1])
            .collect()
    };
    let mut listed = policy();
    listed.list_input = true;
    for driver in [Driver::Teacher, Driver::Learner, Driver::SupervisedLearner] {
        let plan = EpisodePlan {
            source,
            driver,
            seed: 13,
        };
        let with = collect(&plan, &listed, &world, 1, &TeacherSpec::FCFS).expect("collects");
        let column = list_column(&with);
        assert!(!column.is_empty(), "{driver:?}: no pairs");
        let (ahead, behind) = (
            column.iter().filter(|&&x| x == 1.0).count(),
            column.iter().filter(|&&x| x == -1.0).count(),
        );
        // Both signs appear (each pair is seen from both vehicles), and only +-1 or 0.
        assert!(
            ahead > 0 && behind > 0,
            "{driver:?}: {ahead} ahead, {behind} behind"
        );
        assert!(column.iter().all(|&x| x == 1.0 || x == -1.0 || x == 0.0));
        let without = collect(&plan, &policy(), &world, 1, &TeacherSpec::FCFS).expect("collects");
        assert!(
            list_column(&without).iter().all(|&x| x == 0.0),
            "{driver:?}"
        );
    }
    // The option marks the cloned policy, fresh or from an initial file without the list.
    let init =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic-stage13.json");
    let init_arg = init.to_str().expect("utf-8 path").to_string();
    for args in [
        vec!["--bc-list-input"],
        vec!["--bc-list-input", "--bc-init", &init_arg[..]],
        vec![],
    ] {
        let opts = super::TrafficTrainOptions {
            seed: 5,
            config: config_from(&args),
            world,
            threads: 1,
            out: std::env::temp_dir().join(format!("crossway-bc-list-{}.json", std::process::id())),
            command: vec!["test".into()],
            git_rev: "test".into(),
            git_dirty: false,
        };
        let trainer = super::TrafficTrainer::new(opts).expect("trainer");
        let listed = trainer.policy_file(None).policy.list_input;
        assert_eq!(listed, !args.is_empty(), "{args:?}");
    }
}

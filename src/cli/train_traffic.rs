//! `crossway train --world traffic`: the set policy's training (`learn::traffic`) with a
//! progress bar, then the test-set figures and the policy file. Stages: behaviour cloning
//! (skipped with `--init FILE`), then PPO or MA-PPO on the delay reward (`--algo`; none with
//! `--ppo-iterations 0`). Without `--init` and with PPO iterations, the cloned policy is
//! written to `NAME-bc.json` first and the PPO stage starts from it.

use anyhow::Context;
use crossway::control::policy::set::{SetEvaluation, SetPolicyFile};
use crossway::learn::traffic::ppo::{
    is_ppo_checkpoint, InitialPolicy, IterationRecord, PpoConfig, PpoOptions, PpoTrainer,
};
use crossway::learn::traffic::{TrafficTrainConfig, TrafficTrainOptions, TrafficTrainer};
use crossway::learn::Algo;
use crossway::scenario::WorldParams;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// What `crossway train --world traffic` was given.
pub struct TrafficArgs<'a> {
    /// PPO or MA-PPO (the stage after behaviour cloning).
    pub algo: Algo,
    /// Behaviour cloning and workload settings.
    pub config: &'a TrafficTrainConfig,
    /// PPO stage settings.
    pub ppo: &'a PpoConfig,
    /// Initial policy file of the PPO stage (skips behaviour cloning).
    pub init: Option<&'a Path>,
    /// Run seed.
    pub seed: u64,
    /// The world.
    pub world: WorldParams,
    /// Threads.
    pub threads: usize,
    /// Policy file to write.
    pub out: &'a Path,
    /// Checkpoint to continue from (either stage's).
    pub resume: Option<&'a Path>,
    /// No progress bar.
    pub no_progress: bool,
}

/// Runs the stages `args` ask for and writes `args.out` (figures: test set).
pub fn run(args: &TrafficArgs<'_>, git: (String, bool)) -> anyhow::Result<()> {
    let ppo_resume = match args.resume {
        Some(ckpt) => is_ppo_checkpoint(ckpt)?,
        None => false,
    };
    if ppo_resume || args.init.is_some() {
        return run_ppo(args, None, git);
    }
    if args.ppo.ppo_iterations == 0 {
        return run_bc(args.config, args, args.out, git);
    }
    let bc_out = bc_path(args.out);
    run_bc(args.config, args, &bc_out, git.clone())?;
    run_ppo(args, Some(&bc_out), git)
}

/// `NAME-bc.json` beside `NAME.json`.
fn bc_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "policy".into());
    out.with_file_name(format!("{stem}-bc.json"))
}

fn log_test_figures(figures: &SetEvaluation) {
    for f in &figures.traffic {
        tracing::info!(
            "test {} {:.0} veh/h: delay {:.2} s (p95 {:.2}), served {}/{}, collisions {}{}",
            f.controller,
            f.flow_vph,
            f.delay_mean_s,
            f.delay_p95_s,
            f.served,
            f.arrivals,
            f.collisions,
            if f.deadlock { ", deadlock" } else { "" }
        );
    }
    for (name, e) in [
        ("bare", &figures.episodes),
        ("supervised", &figures.supervised_episodes),
    ] {
        if let Some(e) = e {
            tracing::info!(
                "test episodes {name}: success {:.1}%, collisions {:.1}%, mean length {:.2}",
                100.0 * e.success_rate,
                100.0 * e.collision_rate,
                e.mean_episode_length
            );
        }
    }
}

fn iteration_message(r: &IterationRecord) -> String {
    let v = r
        .validation
        .as_ref()
        .map(|v| {
            let bare: Vec<String> = v
                .bare
                .iter()
                .map(|f| {
                    format!(
                        "{:.0}: {:.2}s {}c",
                        f.flow_vph, f.delay_mean_s, f.collisions
                    )
                })
                .collect();
            let band = |name: &str, ratio: Option<f64>| {
                ratio.map_or(String::new(), |r| format!(" | {name} x{r:.4}"))
            };
            format!(
                " | val bare {} | sup {:.0}: {:.2}s{} | waves succ {:.2}%{}{} | score {:.2}",
                bare.join(" "),
                v.supervised.flow_vph,
                v.supervised.delay_mean_s,
                if v.supervised.deadlock { " D" } else { "" },
                100.0 * v.waves.success_rate,
                band("low flows", v.low_flow_ratio),
                band("near capacity", v.high_flow_ratio),
                v.score
            )
        })
        .unwrap_or_default();
    format!(
        "real {} virt {} | rew/step {:.3} collided {} | log_std {:.2} kl {:.4} clip {:.2} vloss {:.4}{v}",
        r.real_samples,
        r.virtual_samples,
        r.reward_per_step,
        r.collided,
        r.log_std,
        r.update.approx_kl,
        r.update.clip_fraction,
        r.update.value_loss,
    )
}

/// The PPO stage: from `--resume` (a PPO checkpoint), `--init`, or the cloned policy at
/// `bc_out`.
fn run_ppo(
    args: &TrafficArgs<'_>,
    bc_out: Option<&Path>,
    (git_rev, git_dirty): (String, bool),
) -> anyhow::Result<()> {
    let opts = PpoOptions {
        seed: args.seed,
        algo: args.algo,
        traffic: args.config.clone(),
        ppo: args.ppo.clone(),
        world: args.world,
        threads: args.threads,
        out: args.out.to_path_buf(),
        command: std::env::args().collect(),
        git_rev,
        git_dirty,
    };
    let mut trainer = match (args.resume, args.init.or(bc_out)) {
        (Some(ckpt), _) if is_ppo_checkpoint(ckpt)? => {
            PpoTrainer::resume(opts, ckpt, Some(args.ppo.ppo_iterations))?
        }
        (_, Some(init)) => {
            let file = SetPolicyFile::load(init, &args.world)
                .with_context(|| format!("loading the initial policy {}", init.display()))?;
            let init = InitialPolicy {
                origin: init.display().to_string(),
                policy: file.policy,
                provenance: Some(file.provenance),
                hyperparameters: file.training_config,
            };
            PpoTrainer::new(opts, init)?
        }
        _ => anyhow::bail!("the PPO stage needs --init FILE or a PPO checkpoint to --resume"),
    };
    tracing::info!(
        "{} stage of the set policy, seed {}, {} iterations ({} done), log {}",
        trainer.options().algo.name(),
        trainer.options().seed,
        trainer.iterations(),
        trainer.iterations_done(),
        trainer.options().log_path().display()
    );
    let no_progress = args.no_progress;
    let bar = if no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(u64::from(trainer.iterations()))
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} it | {msg} | ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(trainer.iterations_done()));
    trainer.run(|r| {
        let msg = iteration_message(r);
        if no_progress {
            eprintln!("it {} {msg} | wall {:.0}s", r.iteration, r.wall_s);
        } else {
            bar.set_message(msg);
            bar.set_position(u64::from(r.iteration));
        }
    })?;
    bar.finish();
    let (it, _) = trainer.shipped();
    tracing::info!("shipping iteration {it}; test-set figures ...");
    let figures = trainer.test_figures().context("test-set evaluation")?;
    log_test_figures(&figures);
    trainer.policy_file(Some(figures)).save(args.out)?;
    tracing::info!("wrote {}", args.out.display());
    Ok(())
}

/// Behaviour cloning (DAgger), written to `out`.
fn run_bc(
    config: &TrafficTrainConfig,
    args: &TrafficArgs<'_>,
    out: &Path,
    (git_rev, git_dirty): (String, bool),
) -> anyhow::Result<()> {
    let (seed, world, threads, resume, no_progress) = (
        args.seed,
        args.world,
        args.threads,
        args.resume,
        args.no_progress,
    );
    let opts = TrafficTrainOptions {
        seed,
        config: config.clone(),
        world,
        threads,
        out: out.to_path_buf(),
        command: std::env::args().collect(),
        git_rev,
        git_dirty,
    };
    let mut trainer = match resume {
        Some(ckpt) => TrafficTrainer::resume(opts, ckpt, Some(config.bc_rounds))?,
        None => TrafficTrainer::new(opts)?,
    };
    tracing::info!(
        "training the set policy, seed {seed}, {} rounds ({} done), log {}",
        trainer.rounds(),
        trainer.rounds_done(),
        trainer.options().log_path().display()
    );
    let bar = if no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(u64::from(trainer.rounds()))
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} rounds | {msg} | ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(trainer.rounds_done()));
    trainer.run(|r| {
        let v = &r.validation;
        let bare: Vec<String> = v
            .bare
            .iter()
            .map(|f| {
                format!(
                    "{:.0}: {:.2}s {}c",
                    f.flow_vph, f.delay_mean_s, f.collisions
                )
            })
            .collect();
        let msg = format!(
            "rows {} loss {:.4} | bare {} | sup {:.0}: {:.2}s | waves succ {:.1}% | score {:.2}",
            r.rows,
            r.loss,
            bare.join(" "),
            v.supervised.flow_vph,
            v.supervised.delay_mean_s,
            100.0 * v.waves.success_rate,
            v.score
        );
        if no_progress {
            eprintln!("round {} {msg} | wall {:.0}s", r.round, r.wall_s);
        } else {
            bar.set_message(msg);
            bar.set_position(u64::from(r.round));
        }
    })?;
    bar.finish();
    let (round, _) = trainer.shipped();
    tracing::info!("shipping round {round}; test-set figures ...");
    let figures = trainer.test_figures().context("test-set evaluation")?;
    log_test_figures(&figures);
    trainer.policy_file(Some(figures)).save(out)?;
    tracing::info!("wrote {}", out.display());
    Ok(())
}

//! `crossway train`: PPO / MA-PPO training with a progress bar, a JSON Lines log beside the
//! policy file, periodic checkpoints and `--resume`.

use anyhow::{bail, Context};
use clap::parser::ValueSource;
use clap::{ArgMatches, Args, CommandFactory};
use crossway::learn::{TrainConfig, TrainOptions, Trainer};
use crossway::scenario::WorldParams;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `crossway train`: the training configuration (recorded in the checkpoint and
/// the policy file) and how to run it.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The training configuration (the paper's settings by default).
    #[command(flatten)]
    config: TrainConfig,
    /// What to train: `paper` (the eight-slot policy on the paper's episodes, PPO/MA-PPO)
    /// or `traffic` (the set policy for any scene, docs/set-policy.md: DAgger behaviour
    /// cloning of supervised fcfs, unless --init gives the cloned policy, then the PPO or
    /// MA-PPO stage on the delay reward as --algo says, unless --ppo-iterations is 0).
    #[arg(long, value_enum, default_value_t = World::Paper, help_heading = "Run")]
    world: World,
    /// Settings of `--world traffic`.
    #[command(flatten)]
    traffic: crossway::learn::traffic::TrafficTrainConfig,
    /// Settings of the PPO / MA-PPO stage of `--world traffic`.
    #[command(flatten)]
    ppo: crossway::learn::traffic::ppo::PpoConfig,
    /// With --world traffic: the set policy file the PPO stage starts from (no behaviour
    /// cloning then; e.g. policies/traffic.json).
    #[arg(long, value_name = "FILE", help_heading = "Run")]
    init: Option<PathBuf>,
    /// Noise gain c1 of the simulator (default 1/30).
    #[arg(long, help_heading = "Run")]
    noise: Option<f64>,
    /// Threads (the training's figures depend on it: the gradient of each minibatch is
    /// split into this many shares).
    #[arg(long, default_value_t = 2, help_heading = "Run")]
    threads: usize,
    /// Policy file to write (log: NAME.log.jsonl, checkpoint: NAME.ckpt.json beside it).
    #[arg(long, help_heading = "Run")]
    out: PathBuf,
    /// Continue from a checkpoint: its configuration is kept except the settings given on
    /// this command line (workers, steps per worker, epochs, minibatch, depth, seed, algo and
    /// the output gains cannot change).
    #[arg(long, help_heading = "Run")]
    resume: Option<PathBuf>,
    /// With --resume: restart the linear learning-rate schedule at the checkpoint's
    /// iteration (from --lr-start, or the checkpoint's, down to --lr-end at --iterations).
    #[arg(long, requires = "resume", help_heading = "Run")]
    restart_lr: bool,
    /// Checkpoint every N iterations.
    #[arg(long, default_value_t = 10, help_heading = "Run")]
    checkpoint_every: u32,
    /// Validation-set evaluation (1000 episodes from seed 1000000, mean action) every N
    /// iterations (0: at the end).
    #[arg(long, default_value_t = 10, help_heading = "Run")]
    eval_every: u32,
    /// No progress bar (one log line per iteration on stderr instead).
    #[arg(long, help_heading = "Run")]
    no_progress: bool,
}

/// The workload `crossway train` trains for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum World {
    /// The paper's eight-vehicle episode, eight-slot policy.
    Paper,
    /// Open traffic and the paper's waves, set policy.
    Traffic,
}

/// The ids of the arguments of `crossway train` that the command line gave explicitly.
/// `TrainArgs` does not carry where a value came from, so the command line is parsed again
/// (the same parse that produced `TrainArgs`).
fn given_ids() -> anyhow::Result<Vec<String>> {
    let matches = super::Cli::command()
        .try_get_matches_from(std::env::args_os())
        .context("parsing the command line again")?;
    let train = matches
        .subcommand_matches("train")
        .context("not a train command line")?;
    Ok(explicit_ids(train))
}

/// The ids of the arguments in `matches` whose value came from the command line.
fn explicit_ids(matches: &ArgMatches) -> Vec<String> {
    matches
        .ids()
        .filter(|id| matches.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .map(|id| id.as_str().to_string())
        .collect()
}

/// Output of `git ARGS` in the current directory, `None` when it fails.
pub(super) fn git(args: &[&str]) -> Option<String> {
    let out = std::process::Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The revision a training run records: the binary's own (`build_info`), since that is the
/// code that trains; a checkout at another revision is only where it runs, said in the log.
pub(super) fn build_revision() -> (String, bool) {
    let (rev, dirty) = crossway::build_info::provenance_revision();
    if let Some(here) = git(&["rev-parse", "HEAD"]).filter(|h| *h != rev) {
        tracing::warn!(
            "this binary was built at {rev}; the checkout it runs in is at {here}: the files \
             written record the binary's revision"
        );
    }
    if dirty {
        tracing::warn!("this binary's code differed from {rev} when it was built (git_dirty)");
    }
    (rev, dirty)
}

/// Runs `crossway train`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let algo = args.config.algo;
    let mut world = WorldParams::default();
    if let Some(c1) = args.noise {
        if !(c1.is_finite() && c1 >= 0.0) {
            bail!("--noise must be a finite number >= 0, got {c1}");
        }
        world.noise_c1 = c1;
    }
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let (git_rev, git_dirty) = build_revision();
    if args.world == World::Traffic {
        return super::train_traffic::run(
            &super::train_traffic::TrafficArgs {
                algo,
                config: &args.traffic,
                ppo: &args.ppo,
                init: args.init.as_deref(),
                seed: args.config.seed,
                world,
                threads: args.threads,
                out: &args.out,
                resume: args.resume.as_deref(),
                no_progress: args.no_progress,
            },
            (git_rev, git_dirty),
        );
    }
    let opts = TrainOptions {
        hp: args.config.clone(),
        world,
        threads: args.threads,
        out: args.out.clone(),
        command: std::env::args().collect(),
        git_rev,
        git_dirty,
        checkpoint_every: args.checkpoint_every,
        eval_every: args.eval_every,
    };
    let mut trainer = match &args.resume {
        Some(ckpt) => Trainer::resume(opts, ckpt, &given_ids()?, args.restart_lr)?,
        None => Trainer::new(opts)?,
    };
    let total = trainer.options().hp.iterations;
    let done = trainer.iterations_done();
    tracing::info!(
        "training {} seed {} for {} iterations ({} done), log {}",
        algo.name(),
        trainer.options().hp.seed,
        total,
        done,
        trainer.options().log_path().display()
    );
    let bar = if args.no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(u64::from(total))
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} it | {msg} | ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(done));
    let quiet = args.no_progress;
    let started = std::time::Instant::now();
    let samples_at_start = trainer.real_samples() + trainer.virtual_samples();
    trainer.run(|r| {
        let done = (r.real_samples + r.virtual_samples).saturating_sub(samples_at_start);
        let sps = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
        let held = r
            .validation
            .as_ref()
            .map(|e| {
                format!(
                    " | validation success {:.1}% len {:.1}",
                    100.0 * e.success_rate,
                    e.mean_episode_length
                )
            })
            .unwrap_or_default();
        let msg = format!(
            "real {} virt {} | rew {:.1} succ {:.1}% len {:.1} | {:.0} samples/s{}",
            r.real_samples,
            r.virtual_samples,
            r.mean_episode_reward,
            100.0 * r.success_rate,
            r.mean_episode_length,
            sps,
            held
        );
        if quiet {
            eprintln!("it {} {msg} | wall {:.0}s", r.iteration, r.wall_s);
        } else {
            bar.set_message(msg);
            bar.set_position(u64::from(r.iteration));
        }
    })?;
    bar.finish();
    let file = trainer.policy_file();
    if let Some(e) = &file.evaluation {
        tracing::info!(
            "wrote {}: validation-set success {:.1}%, collisions {:.1}%, timeouts {:.1}%, mean length {:.1} ({:.2} x free flow)",
            args.out.display(),
            100.0 * e.success_rate,
            100.0 * e.collision_rate,
            100.0 * e.timeout_rate,
            e.mean_episode_length,
            e.mean_length_ratio_free_flow
        );
    }
    Ok(())
}

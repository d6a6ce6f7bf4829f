//! `crossway train`: PPO / MA-PPO training with a progress bar, a JSON Lines log beside the
//! policy file, periodic checkpoints and `--resume`.

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use crossway::control::policy::{Algo, Hyperparameters};
use crossway::learn::{ResumeOverrides, TrainOptions, Trainer};
use crossway::scenario::WorldParams;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Algorithm names on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum AlgoArg {
    /// Model-accelerated PPO (paper Algorithm 1).
    #[value(name = "ma-ppo")]
    MaPpo,
    /// Plain PPO.
    Ppo,
}

/// Arguments of `crossway train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training algorithm.
    #[arg(long, value_enum)]
    algo: AlgoArg,
    /// Run seed (network init, action noise, training episode draws in [0, 1000000)).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Iterations (the learning rate falls linearly to 0 over them).
    #[arg(long, default_value_t = 500)]
    iterations: u32,
    /// Parallel environments ("workers").
    #[arg(long, default_value_t = 16)]
    workers: usize,
    /// Real steps per worker per iteration (B).
    #[arg(long, default_value_t = 2048)]
    steps_per_worker: usize,
    /// Minibatch per worker (global minibatch = workers x this).
    #[arg(long, default_value_t = 64)]
    minibatch: usize,
    /// Epochs per update (U).
    #[arg(long, default_value_t = 10)]
    epochs: u32,
    /// Model rollout depth D (MA-PPO).
    #[arg(long, default_value_t = 50)]
    depth: u32,
    /// Buffer states extended per iteration (MA-PPO; default workers x steps per worker).
    #[arg(long)]
    virtual_batch: Option<usize>,
    /// Noise gain c1 of the simulator (default 1/30).
    #[arg(long)]
    noise: Option<f64>,
    /// Threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Policy file to write (log: NAME.log.jsonl, checkpoint: NAME.ckpt.json beside it).
    #[arg(long)]
    out: PathBuf,
    /// Continue from a checkpoint.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Checkpoint every N iterations.
    #[arg(long, default_value_t = 10)]
    checkpoint_every: u32,
    /// Held-out evaluation (1000 episodes, mean action) every N iterations (0: at the end).
    #[arg(long, default_value_t = 10)]
    eval_every: u32,
    /// Entropy bonus coefficient (paper: 0). With --resume, replaces the checkpoint's.
    #[arg(long)]
    entropy_coef: Option<f32>,
    /// MA-PPO: fraction of the virtual batch drawn from real states that preceded a
    /// collision (within 30 steps) instead of uniformly from the buffer (paper: 0).
    /// With --resume, replaces the checkpoint's.
    #[arg(long, value_name = "FRACTION")]
    focus_failures: Option<f64>,
    /// Correlation of the exploration noise from one step to the next, in [0, 1), in real
    /// and virtual rollouts (paper: 0, white noise; 0.9 explores deviations lasting about a
    /// second). With --resume, replaces the checkpoint's.
    #[arg(long, value_name = "RHO")]
    noise_correlation: Option<f32>,
    /// Weight of the following guide: each iteration, regress the policy's means of rear
    /// vehicles that could not stop behind the one ahead in their lane towards full braking
    /// (see src/learn/guide.rs; paper: 0, off). With --resume, replaces the checkpoint's.
    #[arg(long, value_name = "WEIGHT")]
    guide_following: Option<f32>,
    /// Weight of the yield guide: each iteration, roll the policy's mean actions out on the
    /// prior model from 8192 real states and, where the prediction collides, regress the
    /// mean of the vehicle that should yield (the one that can still stop short, else the
    /// one farther behind the conflict point) towards braking, every other mean of those
    /// states anchored where it was (see src/learn/yield_guide.rs; paper: 0, off). With --resume, replaces the
    /// checkpoint's.
    #[arg(long, value_name = "WEIGHT")]
    guide_yield: Option<f32>,
    /// Prediction horizon of the yield guide, in steps of 0.1 s (default 30). With
    /// --resume, replaces the checkpoint's.
    #[arg(long, value_name = "STEPS")]
    guide_yield_horizon: Option<u32>,
    /// Passes of the yield guide's regression per iteration over its predicted states
    /// (default 10). With --resume, replaces the checkpoint's.
    #[arg(long, value_name = "N")]
    guide_yield_epochs: Option<u32>,
    /// Yield guide target: lower the flagged mean by this much (m/s^2) per iteration
    /// instead of pulling it to full braking (default 0: full braking). With --resume,
    /// replaces the checkpoint's.
    #[arg(long, value_name = "MPS2")]
    guide_yield_nudge: Option<f32>,
    /// The yield guide predicts with bodies this much longer (m) and half this much wider
    /// (default 0), so that it also flags following closer than the noise allows. With
    /// --resume, replaces the checkpoint's.
    #[arg(long, value_name = "M")]
    guide_yield_margin: Option<f32>,
    /// Probability that a new training episode replays the initial state of one of the
    /// worker's 64 most recent failed episodes (paper: 0, every episode fresh). With
    /// --resume, replaces the checkpoint's.
    #[arg(long, value_name = "P")]
    replay_failures: Option<f64>,
    /// Initial learning rate (paper: 3e-4). With --resume, replaces the checkpoint's.
    #[arg(long)]
    lr_start: Option<f32>,
    /// With --resume: restart the linear learning-rate schedule at the checkpoint's
    /// iteration (from --lr-start, or the checkpoint's, down to 0 at --iterations).
    #[arg(long, requires = "resume")]
    restart_lr: bool,
    /// No progress bar (one log line per iteration on stderr instead).
    #[arg(long)]
    no_progress: bool,
}

fn git(args: &[&str]) -> Option<String> {
    let out = std::process::Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Runs `crossway train`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let algo = match args.algo {
        AlgoArg::MaPpo => Algo::MaPpo,
        AlgoArg::Ppo => Algo::Ppo,
    };
    let mut hp = Hyperparameters::paper(algo);
    hp.seed = args.seed;
    hp.iterations = args.iterations;
    hp.workers = args.workers;
    hp.steps_per_worker = args.steps_per_worker;
    hp.minibatch_per_worker = args.minibatch;
    hp.epochs = args.epochs;
    hp.depth = args.depth;
    hp.virtual_batch = args
        .virtual_batch
        .unwrap_or(args.workers * args.steps_per_worker);
    hp.buffer_capacity = 8 * args.workers * args.steps_per_worker;
    let overrides = ResumeOverrides {
        entropy_coef: args.entropy_coef,
        focus_failures: args.focus_failures,
        lr_start: args.lr_start,
        noise_correlation: args.noise_correlation,
        guide_coef: args.guide_following,
        yield_guide_coef: args.guide_yield,
        yield_guide_horizon_steps: args.guide_yield_horizon,
        yield_guide_epochs: args.guide_yield_epochs,
        yield_guide_nudge_mps2: args.guide_yield_nudge,
        yield_guide_margin_m: args.guide_yield_margin,
        replay_failures: args.replay_failures,
        restart_lr_schedule: args.restart_lr,
    };
    // A fresh run takes them as its settings (validated by the trainer); a resumed one
    // applies them to the checkpoint's.
    overrides.apply(&mut hp, 0);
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
    let git_rev = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let git_dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let opts = TrainOptions {
        hp,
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
        Some(ckpt) => Trainer::resume(opts, ckpt, &overrides)?,
        None => Trainer::new(opts)?,
    };
    let total = trainer.options().hp.iterations;
    let done = trainer.iterations_done();
    tracing::info!(
        "training {} seed {} for {} iterations ({} done), log {}",
        algo.name(),
        args.seed,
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
            .held_out
            .as_ref()
            .map(|e| {
                format!(
                    " | held-out success {:.1}% len {:.1}",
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
            "wrote {}: held-out success {:.1}%, collisions {:.1}%, timeouts {:.1}%, mean length {:.1} ({:.2} x free flow)",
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

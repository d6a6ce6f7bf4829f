//! `crossway experiment`: grids of training runs. `noise-depth` is the paper's fourth
//! experiment (Fig. 9): PPO and MA-PPO at several noise levels and rollout depths.

use anyhow::Context;
use crossway::experiment::noise_depth::{
    c1_label, parse_c1, run_grid, summarise_dir, summary_path, Budget, GridEvent, GridSpec,
    RunSettings,
};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `crossway experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    kind: ExperimentKind,
}

/// The experiments.
#[derive(Debug, clap::Subcommand)]
enum ExperimentKind {
    /// The paper's Fig. 9: PPO and MA-PPO trained at each noise level c1, MA-PPO at each
    /// rollout depth D, every group over several seeds, with a reduced budget. Resumable: a
    /// cell with a result is not run again, one with a checkpoint continues from it.
    NoiseDepth(NoiseDepthArgs),
}

/// Arguments of `crossway experiment noise-depth`.
#[derive(Debug, clap::Args)]
struct NoiseDepthArgs {
    /// Experiment directory (cells/NAME.{json,log.jsonl,ckpt.json,result.json}, summary.json).
    #[arg(long, value_name = "DIR", default_value = "runs/noise-depth")]
    dir: PathBuf,
    /// Noise gains c1 of the simulator to train at (fractions or decimals, comma-separated).
    #[arg(long = "noise", value_name = "C1", value_delimiter = ',', value_parser = parse_c1,
          default_value = "1/60,1/30,1/15,1/6")]
    noise_c1: Vec<f64>,
    /// MA-PPO rollout depths D (the paper's Fig. 9: 5, 15, 30, 50).
    #[arg(
        long,
        value_name = "D",
        value_delimiter = ',',
        default_value = "10,25,50"
    )]
    depths: Vec<u32>,
    /// Run seeds of every group.
    #[arg(long, value_name = "N", value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    /// Leave PPO out (MA-PPO groups only).
    #[arg(long)]
    no_ppo: bool,
    /// Iterations per cell (the paper: 1525 at 16 x 2048 steps).
    #[arg(long, default_value_t = 60, help_heading = "Budget of every cell")]
    iterations: u32,
    /// Parallel environments per cell (paper: 16).
    #[arg(long, default_value_t = 4, help_heading = "Budget of every cell")]
    workers: usize,
    /// Real steps per worker per iteration (paper: 2048).
    #[arg(long, default_value_t = 512, help_heading = "Budget of every cell")]
    steps_per_worker: usize,
    /// Minibatch per worker (paper: 64).
    #[arg(
        long = "minibatch",
        value_name = "MB",
        default_value_t = 64,
        help_heading = "Budget of every cell"
    )]
    minibatch_per_worker: usize,
    /// The final mean episode reward is the mean over this many last iterations.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 10,
        help_heading = "Budget of every cell"
    )]
    tail: u32,
    /// Entropy bonus of every cell (paper: 0; 0.01 learns faster in a small budget,
    /// policies/README.md).
    #[arg(long, default_value_t = 0.01, help_heading = "Budget of every cell")]
    entropy_coef: f32,
    /// Step-to-step correlation of the exploration noise of every cell (paper: 0).
    #[arg(
        long,
        value_name = "RHO",
        default_value_t = 0.95,
        help_heading = "Budget of every cell"
    )]
    noise_correlation: f32,
    /// Threads of each cell's trainer (its figures depend on it).
    #[arg(long, default_value_t = 1, help_heading = "Run")]
    threads: usize,
    /// Cells trained at once (each with --threads; the figures do not depend on it).
    #[arg(long, default_value_t = 1, help_heading = "Run")]
    jobs: usize,
    /// Train nothing: write summary.json from the cells the directory holds (a grid stopped
    /// early, or run in parts).
    #[arg(long, help_heading = "Run")]
    summary_only: bool,
    /// No progress bar (one line per finished cell on stderr).
    #[arg(long, help_heading = "Run")]
    no_progress: bool,
}

/// Runs `crossway experiment`.
pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    match args.kind {
        ExperimentKind::NoiseDepth(a) => noise_depth(a),
    }
}

fn noise_depth(a: NoiseDepthArgs) -> anyhow::Result<()> {
    if a.threads == 0 || a.jobs == 0 {
        anyhow::bail!("--threads and --jobs must be at least 1");
    }
    let grid = GridSpec {
        noise_c1: a.noise_c1,
        depths: a.depths,
        seeds: a.seeds,
        ppo: !a.no_ppo,
        budget: Budget {
            iterations: a.iterations,
            workers: a.workers,
            steps_per_worker: a.steps_per_worker,
            minibatch_per_worker: a.minibatch_per_worker,
            tail_iterations: a.tail,
            entropy_coef: a.entropy_coef,
            noise_correlation: a.noise_correlation,
        },
    };
    if a.summary_only {
        let s = summarise_dir(&a.dir, &grid)
            .with_context(|| format!("experiment in {}", a.dir.display()))?;
        tracing::info!(
            "{} of {} cells done; summary {}",
            s.cells_done,
            s.cells_total,
            summary_path(&a.dir).display()
        );
        return Ok(());
    }
    let (git_rev, git_dirty) = super::train::build_revision();
    let settings = RunSettings {
        threads: a.threads,
        command: std::env::args().collect(),
        git_rev,
        git_dirty,
    };
    let bar = if a.no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} it | {msg} | {elapsed_precise} ETA {eta_precise}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let iterations = u64::from(grid.budget.iterations);
    let quiet = a.no_progress;
    let progress = |event: GridEvent<'_>| match event {
        GridEvent::Planned { done, pending } => {
            tracing::info!(
                "{} cells: {done} done, {pending} to run, in {}",
                done + pending,
                a.dir.display()
            );
            bar.set_length(pending as u64 * iterations);
        }
        GridEvent::Advanced { cell, iterations } => {
            bar.set_message(cell.name());
            bar.inc(u64::from(iterations));
        }
        GridEvent::Finished { result } => {
            let line = format!(
                "{}: final reward {:.1}, validation success {:.1}% (c1 {}), {:.0} s",
                result.name,
                result.final_mean_episode_reward,
                100.0 * result.validation.success_rate,
                c1_label(result.cell.noise_c1),
                result.wall_s
            );
            if quiet || bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        }
    };
    let summary = run_grid(&a.dir, &grid, &settings, a.jobs, &progress)
        .with_context(|| format!("experiment in {}", a.dir.display()))?;
    bar.finish();
    tracing::info!(
        "{} of {} cells done; summary {}",
        summary.cells_done,
        summary.cells_total,
        summary_path(&a.dir).display()
    );
    Ok(())
}

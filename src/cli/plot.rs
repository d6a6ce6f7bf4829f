//! `crossway plot`: figures of one traced episode (the paper's Fig. 5/6), training curves
//! (Fig. 8) or a noise-depth summary (Fig. 9, `crossway plot noise-depth`), as PNG files.

use anyhow::Context;
use crossway::eval::read_trace;
use crossway::experiment::noise_depth::NoiseDepthSummary;
use crossway::plot::{
    plot_episode, plot_noise_depth, plot_throughput_delay_capped, plot_training, read_training_log,
};
use std::path::PathBuf;

/// Arguments of `crossway plot`.
#[derive(Debug, clap::Args)]
#[command(group = clap::ArgGroup::new("input").required(true).args(["trace", "training"]))]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct PlotArgs {
    /// A figure of an experiment's summary instead of a trace or training logs.
    #[command(subcommand)]
    pub figure: Option<PlotFigure>,
    /// Trace written by `crossway eval --trace`.
    #[arg(long, value_name = "PATH", requires = "episode")]
    pub trace: Option<PathBuf>,
    /// Episode of the trace to draw (0 = the first in the file).
    #[arg(long, value_name = "K")]
    pub episode: Option<usize>,
    /// Training log (JSON Lines, one object per iteration); repeat to overlay several.
    #[arg(long = "training", value_name = "LOG.jsonl")]
    pub training: Vec<PathBuf>,
    /// Output: a directory for --trace, a PNG file for --training.
    #[arg(long, value_name = "PATH", required = true)]
    pub out: Option<PathBuf>,
}

/// Figures of experiment summaries.
#[derive(Debug, clap::Subcommand)]
pub enum PlotFigure {
    /// The paper's Fig. 9 from `crossway experiment noise-depth`'s summary.json: final mean
    /// episode reward and validation success per noise level c1, one mark per algorithm and
    /// depth (a tick at the mean over seeds, a whisker from the lowest to the highest seed, a dot
    /// per seed).
    NoiseDepth {
        /// The experiment's summary.json.
        #[arg(value_name = "SUMMARY.json")]
        summary: PathBuf,
        /// PNG file to write.
        #[arg(long, value_name = "PATH")]
        out: PathBuf,
    },
    /// The throughput-delay figure from one or more sweep files written by `crossway traffic
    /// --json`, overlaid (e.g. the baselines' sweep and a policy's), one curve per controller.
    /// The files must share seed, warm-up, window and noise, so the curves are comparable.
    Traffic {
        /// Sweep files (`crossway traffic --json`); a controller found in several is taken
        /// from the first.
        #[arg(value_name = "SWEEP.json", required = true)]
        sweeps: Vec<PathBuf>,
        /// Controllers to draw, in legend order [default: every one, in file order].
        #[arg(long = "controller", value_name = "NAME")]
        controllers: Vec<String>,
        /// Delays above this (s) are drawn at it; e.g. 5 to see the unsaturated flows.
        #[arg(long, value_name = "S", default_value_t = crossway::plot::DELAY_AXIS_MAX_S)]
        delay_max_s: f64,
        /// PNG file to write.
        #[arg(long, value_name = "PATH")]
        out: PathBuf,
    },
}

/// Runs `crossway plot`.
pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    match &args.figure {
        Some(PlotFigure::NoiseDepth { summary, out }) => {
            let s = NoiseDepthSummary::load(summary)?;
            create_parent(out)?;
            plot_noise_depth(&s, out)?;
            println!("{}", out.display());
            return Ok(());
        }
        Some(PlotFigure::Traffic {
            sweeps,
            controllers,
            delay_max_s,
            out,
        }) => {
            let (figures, names) = super::plot_sweeps::merge_sweeps(sweeps, controllers)?;
            create_parent(out)?;
            plot_throughput_delay_capped(&figures, &names, *delay_max_s, out)?;
            println!("{}", out.display());
            return Ok(());
        }
        None => {}
    }
    let out = args.out.context("--out is required")?;
    if let Some(trace) = &args.trace {
        if !args.training.is_empty() {
            anyhow::bail!("give either --trace or --training, not both");
        }
        let k = args.episode.context("--trace needs --episode K")?;
        let episodes = read_trace(trace)?;
        let ep = episodes.get(k).with_context(|| {
            format!(
                "{} holds {} episodes (0..{}); no episode {k}",
                trace.display(),
                episodes.len(),
                episodes.len()
            )
        })?;
        for f in plot_episode(ep, k, &out)? {
            println!("{}", f.display());
        }
        return Ok(());
    }
    let logs = args
        .training
        .iter()
        .map(|p| read_training_log(p))
        .collect::<Result<Vec<_>, _>>()?;
    plot_training(&logs, &out)?;
    println!("{}", out.display());
    Ok(())
}

/// Creates the directory `out` is to be written in.
fn create_parent(out: &std::path::Path) -> anyhow::Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

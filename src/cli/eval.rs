//! `crossway eval`: runs controllers side by side on one evaluation set and prints the
//! comparison table (the paper's Table IV).

use super::controllers::{build_controller, ControllerOptions};
use anyhow::Context;
use crossway::control::ControlError;
use crossway::eval::{self, comparison_table, ControllerReport, EvalOptions, TraceWriter};
use crossway::scenario::params::NOISE_C1_DEFAULT;
use crossway::scenario::{EpisodeSpec, WorldParams};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Arguments of `crossway eval`.
#[derive(Debug, clap::Args)]
#[command(after_help = format!("Controllers:\n{}", super::controllers::controller_list()))]
pub struct EvalArgs {
    /// Controller to evaluate; repeat to compare several on the same set.
    #[arg(long = "controller", value_name = "NAME", required = true)]
    pub controllers: Vec<String>,
    /// Seed of the first episode of the evaluation set [default: the test set, 2000000; the
    /// validation set that training and model selection look at starts at 1000000].
    #[arg(long, default_value_t = eval::TEST_FIRST_SEED, hide_default_value = true)]
    pub first_seed: u64,
    /// Episodes in the evaluation set [default: 1000] (with --scenarios: all of the
    /// file's, or at most this many).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Noise gain c1 (sigma = c1 * v * tau + c2).
    #[arg(long, value_name = "C1", default_value_t = NOISE_C1_DEFAULT)]
    pub noise: f64,
    /// Explicit initial states, one JSON object per line, instead of generated episodes.
    #[arg(long, value_name = "FILE.jsonl")]
    pub scenarios: Option<PathBuf>,
    /// Write the figures as JSON (an array, one object per controller).
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Write a replayable JSON Lines trace (with several controllers: PATH gets the
    /// controller name inserted before its extension, one file each).
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Also print the failures grouped by the order of the vehicles in each approach lane
    /// at the start (e.g. `L:LU>LD`: LU ahead of LD), most failures first.
    #[arg(long)]
    pub by_lane_order: bool,
    /// Run every controller behind the safety supervisor (as if named `supervised:NAME`),
    /// protecting against this run's --noise unless --supervisor-noise says otherwise.
    #[arg(long)]
    pub supervise: bool,
    /// Options of the controllers.
    #[command(flatten)]
    pub options: ControllerOptions,
    /// Faults of the vehicles' radio link (the offline twin; none by default).
    #[command(flatten, next_help_heading = "Link faults (docs/faults.md)")]
    pub faults: super::faults::FaultArgs,
}

/// Default evaluation set size (the test set's).
const DEFAULT_EPISODES: usize = eval::SET_EPISODES;

/// Runs `crossway eval`.
pub fn run(mut args: EvalArgs) -> anyhow::Result<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        anyhow::bail!("--noise must be a finite number >= 0, got {}", args.noise);
    }
    args.options.supervisor_noise.get_or_insert(args.noise);
    if args.supervise {
        for name in &mut args.controllers {
            if !name.starts_with(super::controllers::SUPERVISED_PREFIX) {
                *name = format!("{}{name}", super::controllers::SUPERVISED_PREFIX);
            }
        }
    }
    let params = WorldParams {
        noise_c1: args.noise,
        ..WorldParams::default()
    };
    let (specs, set_name) = match &args.scenarios {
        Some(path) => {
            let mut specs = EpisodeSpec::read_jsonl(path)?;
            if let Some(n) = args.episodes {
                specs.truncate(n);
            }
            if specs.is_empty() {
                anyhow::bail!("{} holds no scenarios", path.display());
            }
            let name = format!("{} ({} episodes)", path.display(), specs.len());
            (specs, name)
        }
        None => {
            let n = args.episodes.unwrap_or(DEFAULT_EPISODES);
            if n == 0 {
                anyhow::bail!("--episodes must be at least 1");
            }
            let last = args
                .first_seed
                .checked_add(n as u64)
                .context("--first-seed + --episodes overflows")?;
            let name = format!("seeds {}..{} ({n} episodes)", args.first_seed, last);
            (eval::evaluation_set(args.first_seed, n), name)
        }
    };
    // Check every name (and its options) before running anything.
    for name in &args.controllers {
        build_controller(name, &args.options)?;
    }
    let link = args.faults.link()?;
    let options = EvalOptions {
        params,
        threads: args.threads.max(1),
    };
    let mut reports: Vec<ControllerReport> = Vec::new();
    for name in &args.controllers {
        let mut trace = match &args.trace {
            Some(p) => {
                let path = trace_path(p, name, args.controllers.len() > 1);
                Some((TraceWriter::create(&path)?, path))
            }
            None => None,
        };
        let bar = ProgressBar::new(specs.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} episodes {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(name.clone());
        let factory = || {
            build_controller(name, &args.options)
                .map_err(|e| ControlError::Failed(format!("{e:#}")))
        };
        let trace_writer = trace.as_mut().map(|(w, _)| w);
        let report = match &link {
            None => eval::evaluate(&factory, &specs, &options, trace_writer, &|| bar.inc(1))?,
            Some(l) => {
                eval::evaluate_under_faults(&factory, &specs, &options, l, trace_writer, &|| {
                    bar.inc(1)
                })?
            }
        };
        bar.finish_and_clear();
        if let Some((_, path)) = &trace {
            eprintln!("{name}: trace written to {}", path.display());
        }
        reports.push(report);
    }
    println!(
        "evaluation set: {set_name}, noise c1 = {:.6}",
        params.noise_c1
    );
    if let Some(l) = &link {
        println!("{}", super::faults::describe(l));
    }
    print!("{}", comparison_table(&reports));
    if args.by_lane_order {
        println!();
        print!(
            "{}",
            eval::lane_order_table(&eval::lane_order_rows(&specs, &reports), &reports)
        );
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&reports)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("figures written to {}", path.display());
    }
    Ok(())
}

/// Trace file of one controller: `PATH` itself, or with several controllers `stem.NAME.ext`.
fn trace_path(path: &Path, name: &str, several: bool) -> PathBuf {
    if !several {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let file = match path.extension() {
        Some(ext) => format!("{stem}.{name}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{name}"),
    };
    path.with_file_name(file)
}

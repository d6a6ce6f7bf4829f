//! `crossway traffic`: open traffic (docs/scenario.md "Open traffic"). Runs every named controller
//! at every flow of a sweep, prints per flow one column per controller, then each capacity;
//! optionally JSON figures, replayable traces and the throughput-delay and time-space figures.

use super::controllers::{
    build_with_inputs, controller_entry, BuildInputs, ControllerEntry, ControllerOptions,
};
use anyhow::Context;
use crossway::control::ControlError;
use crossway::eval::traffic::{
    self, capacity_passed, capacity_table, capacity_vph, sweep_table, TrafficFigures, TrafficJob,
    TrafficRun, TrajectoryWindow,
};
use crossway::scenario::params::NOISE_C1_DEFAULT;
use crossway::scenario::traffic::{config::steps_of, Demand, TrafficConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Flow whose run the time-space diagram shows by default (the sweep flow nearest to it).
const DIAGRAM_FLOW_DEFAULT_VPH: f64 = 1800.0;
/// Length of the time-space diagram, from the start of the measured window (s).
const DIAGRAM_SPAN_S: f64 = 120.0;

/// Arguments of `crossway traffic`.
#[derive(Debug, clap::Args)]
#[command(after_help = format!("Controllers:\n{}", super::controllers::controller_list()))]
pub struct TrafficArgs {
    /// Controller to run; repeat to compare several on the same arrivals.
    #[arg(long = "controller", value_name = "NAME", required = true)]
    pub controllers: Vec<String>,
    /// Total flows Q to run (veh/h, all entrances together; comma-separated or repeated)
    /// [default: 300 to 4800 in steps of 300, carried on upwards by 300 until every
    /// controller has passed its capacity, at most to 9600].
    #[arg(long = "flow", value_name = "VEH_PER_H", value_delimiter = ',')]
    pub flows: Vec<f64>,
    /// Run seed: arrivals and each vehicle's noise (the same under every controller).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Warm-up (s): vehicles arriving in it are not measured.
    #[arg(long, value_name = "S", default_value_t = traffic_defaults::WARMUP_S)]
    pub warmup_s: f64,
    /// Measured window (s); up to 600 s of drain follow, arrivals off.
    #[arg(long, value_name = "S", default_value_t = traffic_defaults::WINDOW_S)]
    pub window_s: f64,
    /// Noise gain c1 (sigma = c1 * v * tau + c2).
    #[arg(long, value_name = "C1", default_value_t = NOISE_C1_DEFAULT)]
    pub noise: f64,
    /// Write the figures as JSON (every run, then the capacities).
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Write a replayable JSON Lines trace of every run (arrival lines, step lines with the
    /// vehicle keys, result): PATH with `.CONTROLLER.Q` inserted before its extension.
    /// About 1 MB per 10 minutes of traffic at 1800 veh/h.
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,
    /// Draw the throughput-delay figure and one run's time-space diagram into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Run of the time-space diagram, `CONTROLLER@Q` [default: the first controller at the
    /// sweep flow nearest 1800 veh/h].
    #[arg(long, value_name = "CONTROLLER@Q")]
    pub diagram: Option<String>,
    /// Worker threads (results do not depend on it, compute times aside).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Options of the controllers.
    #[command(flatten)]
    pub options: ControllerOptions,
}

/// The defaults of the run's phases, as `f64` literals for clap.
mod traffic_defaults {
    /// Warm-up (s).
    pub const WARMUP_S: f64 = crossway::scenario::traffic::WARMUP_S_DEFAULT;
    /// Window (s).
    pub const WINDOW_S: f64 = crossway::scenario::traffic::WINDOW_S_DEFAULT;
}

/// What every job of the command shares.
struct Plan<'a> {
    args: &'a TrafficArgs,
    /// Controller names as given (`supervised:NAME` included), one per entry.
    names: Vec<String>,
    entries: Vec<&'static ControllerEntry>,
    diagram: Option<(usize, f64)>,
}

impl Plan<'_> {
    fn inputs(&self, config: &TrafficConfig) -> BuildInputs<'_> {
        BuildInputs {
            options: &self.args.options,
            entrance_flows_vph: Some(config.demand.entrance_flows_vph()),
        }
    }

    fn job(&self, controller: usize, flow_vph: f64) -> anyhow::Result<TrafficJob> {
        let a = self.args;
        let demand = Demand::new(flow_vph)?;
        let mut config = TrafficConfig::new(demand, a.seed);
        config.warmup_s = a.warmup_s;
        config.window_s = a.window_s;
        config.world.noise_c1 = a.noise;
        let entry = self.entries[controller];
        let inputs = self.inputs(&config);
        tracing::debug!(
            controller = entry.name,
            flows_dulr_vph = ?inputs.entrance_flows_vph,
            "open-traffic run"
        );
        config.cross_entrance_collisions = entry.open_traffic.cross_entrance_collisions;
        config.deadlock_extra_s = (entry.open_traffic.deadlock_extra_s)(&inputs)
            .with_context(|| format!("controller {} at {flow_vph} veh/h", entry.name))?;
        let trace = a
            .trace
            .as_ref()
            .map(|p| trace_path(p, &self.names[controller], flow_vph));
        let keep = (self.diagram == Some((controller, flow_vph))).then(|| {
            let start = config.window_start_step();
            TrajectoryWindow {
                start_step: start,
                end_step: start + steps_of(DIAGRAM_SPAN_S),
            }
        });
        Ok(TrafficJob {
            controller,
            config,
            trace,
            keep,
        })
    }
}

/// Runs `crossway traffic`.
pub fn run(args: TrafficArgs) -> anyhow::Result<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        anyhow::bail!("--noise must be a finite number >= 0, got {}", args.noise);
    }
    for (name, v) in [("--warmup-s", args.warmup_s), ("--window-s", args.window_s)] {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("{name} must be a finite number >= 0, got {v}");
        }
    }
    if args.window_s < 0.1 {
        anyhow::bail!("--window-s must be at least one step (0.1 s)");
    }
    let mut names: Vec<String> = Vec::new();
    for n in &args.controllers {
        if !names.contains(n) {
            names.push(n.clone());
        }
    }
    let entries = names
        .iter()
        .map(|n| controller_entry(n))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let sweep = args.flows.is_empty();
    let flows = if sweep {
        traffic::default_flows()
    } else {
        args.flows.clone()
    };
    for q in &flows {
        Demand::new(*q).with_context(|| format!("--flow {q}"))?;
    }
    let diagram = args
        .plot
        .as_ref()
        .map(|_| diagram_run(args.diagram.as_deref(), &names, &flows))
        .transpose()?;
    let plan = Plan {
        args: &args,
        names: names.clone(),
        entries,
        diagram,
    };
    // Every controller must build (options such as --policy) before anything runs.
    for (k, name) in plan.names.iter().enumerate() {
        let job = plan.job(k, flows[0])?;
        build_with_inputs(name, &plan.inputs(&job.config))?;
    }
    let mut jobs = Vec::new();
    for &q in &flows {
        for k in 0..names.len() {
            jobs.push(plan.job(k, q)?);
        }
    }
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix("traffic");
    let mut runs = execute(&plan, &jobs, &bar)?;
    let mut highest = flows.iter().copied().fold(0.0, f64::max);
    // Without --flow, carry on upwards until every controller has passed its capacity.
    if sweep {
        while let Some((next, pending)) = continuation(&runs, &names, highest) {
            highest = next;
            let more = pending
                .iter()
                .map(|&k| plan.job(k, next))
                .collect::<anyhow::Result<Vec<_>>>()?;
            bar.inc_length(more.len() as u64);
            runs.extend(execute(&plan, &more, &bar)?);
        }
    }
    bar.finish_and_clear();
    report(&args, &names, &runs)
}

/// The next flow of the sweep and the controllers still to run at it (those that have not
/// yet failed the capacity criterion), or `None` when all have or the ceiling is reached.
fn continuation(runs: &[TrafficRun], names: &[String], highest: f64) -> Option<(f64, Vec<usize>)> {
    let figures: Vec<TrafficFigures> = runs.iter().map(TrafficFigures::of_run).collect();
    let pending: Vec<usize> = (0..names.len())
        .filter(|&k| !capacity_passed(&of_controller(&figures, &names[k])))
        .collect();
    if pending.is_empty() {
        return None;
    }
    match traffic::next_flow(highest) {
        Some(next) => Some((next, pending)),
        None => {
            eprintln!("sweep stopped at its ceiling, {highest:.0} veh/h");
            None
        }
    }
}

/// Runs `jobs` on the command's threads, the bar counting them.
fn execute(
    plan: &Plan<'_>,
    jobs: &[TrafficJob],
    bar: &ProgressBar,
) -> anyhow::Result<Vec<TrafficRun>> {
    let factory = |k: usize, config: &TrafficConfig| {
        build_with_inputs(&plan.names[k], &plan.inputs(config))
            .map_err(|e| ControlError::Failed(format!("{e:#}")))
    };
    let done = |run: &TrafficRun| {
        bar.set_message(format!(
            "{} at {:.0} veh/h in {:.1} s",
            run.controller, run.log.config.demand.total_flow_vph, run.wall_s
        ));
        bar.inc(1);
    };
    Ok(traffic::run_jobs(
        jobs,
        &factory,
        plan.args.threads.max(1),
        &done,
    )?)
}

/// Prints the table and capacities, and writes the JSON, the traces' note and the figures.
fn report(args: &TrafficArgs, names: &[String], runs: &[TrafficRun]) -> anyhow::Result<()> {
    let figures: Vec<TrafficFigures> = runs.iter().map(TrafficFigures::of_run).collect();
    println!(
        "open traffic: seed {}, warm-up {:.0} s, window {:.0} s, noise c1 = {:.6}",
        args.seed, args.warmup_s, args.window_s, args.noise
    );
    print!("{}", sweep_table(&figures, names));
    print!("{}", capacity_table(&figures, names));
    for (run, f) in runs.iter().zip(&figures) {
        let inputs = BuildInputs {
            options: &args.options,
            entrance_flows_vph: Some(run.log.config.demand.entrance_flows_vph()),
        };
        if let Some(note) = (controller_entry(&run.controller)?.open_traffic.note)(&inputs)? {
            let simulated = f.delay_mean_s.map_or("n/a".into(), |d| format!("{d:.1} s"));
            println!(
                "{} at {:.0} veh/h: {note}; simulated mean delay {simulated}",
                run.controller, f.flow_vph
            );
        }
    }
    for run in runs.iter().filter(|r| r.failed_cycles > 0) {
        println!(
            "note: {} at {:.0} veh/h failed on {} cycles (vehicles braked); first: {}",
            run.controller,
            run.log.config.demand.total_flow_vph,
            run.failed_cycles,
            run.first_failure.as_deref().unwrap_or("")
        );
    }
    if let Some(path) = &args.json {
        let capacities: serde_json::Map<String, serde_json::Value> = names
            .iter()
            .map(|n| {
                let mine = of_controller(&figures, n);
                let value = match (capacity_vph(&mine), capacity_passed(&mine)) {
                    (q, true) => serde_json::json!(q),
                    (_, false) => serde_json::json!(null),
                };
                (n.clone(), value)
            })
            .collect();
        let doc = serde_json::json!({
            "seed": args.seed,
            "warmup_s": args.warmup_s,
            "window_s": args.window_s,
            "noise_c1": args.noise,
            "runs": figures,
            "capacity_vph": capacities,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("figures written to {}", path.display());
    }
    if let Some(p) = &args.trace {
        eprintln!("traces written next to {}", p.display());
    }
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let file = dir.join("throughput-delay.png");
        crossway::plot::plot_throughput_delay(&figures, names, &file)?;
        eprintln!("wrote {}", file.display());
        if let Some(run) = runs.iter().find(|r| !r.trajectories.is_empty()) {
            let q = run.log.config.demand.total_flow_vph;
            let file = dir.join(format!("time-space-{}-{q:.0}.png", run.controller));
            let title = format!(
                "{} at {q:.0} veh/h: the first {DIAGRAM_SPAN_S:.0} s of the measured window",
                run.controller
            );
            crossway::plot::plot_time_space(&run.trajectories, &title, &file)?;
            eprintln!("wrote {}", file.display());
        }
    }
    Ok(())
}

fn of_controller<'a>(figures: &'a [TrafficFigures], name: &str) -> Vec<&'a TrafficFigures> {
    figures.iter().filter(|f| f.controller == name).collect()
}

/// The run the time-space diagram shows: `CONTROLLER@Q`, or the first controller at the flow
/// nearest 1800 veh/h.
fn diagram_run(
    spec: Option<&str>,
    names: &[String],
    flows: &[f64],
) -> anyhow::Result<(usize, f64)> {
    let Some(spec) = spec else {
        let q = flows
            .iter()
            .copied()
            .min_by(|a, b| {
                (a - DIAGRAM_FLOW_DEFAULT_VPH)
                    .abs()
                    .total_cmp(&(b - DIAGRAM_FLOW_DEFAULT_VPH).abs())
            })
            .unwrap_or(DIAGRAM_FLOW_DEFAULT_VPH);
        return Ok((0, q));
    };
    let (name, q) = spec
        .split_once('@')
        .with_context(|| format!("--diagram {spec:?}: expected CONTROLLER@Q"))?;
    let q: f64 = q
        .parse()
        .with_context(|| format!("--diagram {spec:?}: Q is not a number"))?;
    let k = names
        .iter()
        .position(|n| n == name)
        .with_context(|| format!("--diagram {spec:?}: {name} is not a --controller"))?;
    if !flows.contains(&q) {
        anyhow::bail!("--diagram {spec:?}: {q} veh/h is not a flow of the sweep");
    }
    Ok((k, q))
}

/// Trace file of one run: `stem.CONTROLLER.Q.ext`.
fn trace_path(path: &Path, name: &str, flow_vph: f64) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let file = match path.extension() {
        Some(ext) => format!("{stem}.{name}.{flow_vph:.0}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{name}.{flow_vph:.0}"),
    };
    path.with_file_name(file)
}

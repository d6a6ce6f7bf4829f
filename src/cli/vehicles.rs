//! `crossway vehicles`: the simulated vehicles node (see `crossway::ros::vehicles`).

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use crossway::ros::dds::{DdsConfig, DdsContext, DiscoveryRange};
use crossway::ros::signals::ShutdownSignal;
use crossway::ros::vehicles::{
    run_episodes, run_traffic_vehicles, TrafficVehiclesConfig, VehiclesConfig,
};
use crossway::scenario::params::NOISE_C1_DEFAULT;
use crossway::scenario::traffic::{Demand, RoadVehicle, TrafficConfig};
use crossway::scenario::WorldParams;
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `crossway vehicles`.
#[derive(Debug, clap::Args)]
pub struct VehiclesArgs {
    /// Seed of the first episode (episode k uses first_seed + k).
    #[arg(long, default_value_t = 1_000_000)]
    pub first_seed: u64,
    /// Number of episodes.
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// Noise gain c1 (sigma = c1 * v * tau + c2).
    #[arg(long, value_name = "C1", default_value_t = NOISE_C1_DEFAULT)]
    pub noise: f64,
    /// Write one JSON object per episode (seed, outcome, length, reward, deadline_misses,
    /// states_lost).
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Write every step's vehicle states as JSON Lines (for comparisons with `crossway eval`).
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,
    /// Longest wait for a coordinator per episode (s).
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub match_timeout_s: f64,
    /// DDS discovery range (default: ROS_AUTOMATIC_DISCOVERY_RANGE, else localhost).
    #[arg(long, value_name = "localhost|subnet")]
    pub discovery: Option<DiscoveryRange>,
    /// Episode cut in steps (default: the scenario's 600).
    #[arg(long, value_name = "N", hide = true)]
    pub max_steps: Option<u32>,
    /// Test aid: vehicle SLOT stops publishing from step STEP of every episode ("SLOT:STEP").
    #[arg(long, value_name = "SLOT:STEP", hide = true)]
    pub silence: Option<String>,
    /// Open traffic instead of episodes: the arrivals of `crossway traffic` for --flow and
    /// --seed, one DDS vehicle per arrival (see docs/traffic-ros.md).
    #[arg(long)]
    pub traffic: bool,
    /// With --traffic: total flow Q (veh/h, all entrances together).
    #[arg(
        long,
        value_name = "VEH_PER_H",
        default_value_t = 900.0,
        requires = "traffic"
    )]
    pub flow: f64,
    /// With --traffic: measured window (s); arrivals stop after it, then the road drains.
    #[arg(long, value_name = "S", default_value_t = 120.0, requires = "traffic")]
    pub duration: f64,
    /// With --traffic: warm-up before the window (s; its vehicles are not measured).
    #[arg(long, value_name = "S", default_value_t = 0.0, requires = "traffic")]
    pub warmup_s: f64,
    /// With --traffic: run seed (arrivals and each vehicle's noise, as `crossway traffic`;
    /// also the seed of the link faults).
    #[arg(long, default_value_t = 1, requires = "traffic")]
    pub seed: u64,
    /// Faults of the vehicles' state messages (drawn per episode seed, or per run seed with
    /// --traffic; see docs/faults.md).
    #[command(flatten, next_help_heading = "Link faults (docs/faults.md)")]
    pub faults: super::faults::LinkFaultArgs,
}

fn parse_silence(s: &str) -> anyhow::Result<(usize, u32)> {
    let (a, b) = s.split_once(':').context("--silence expects SLOT:STEP")?;
    Ok((a.trim().parse()?, b.trim().parse()?))
}

/// Runs `crossway vehicles`.
pub fn run(args: VehiclesArgs) -> anyhow::Result<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        anyhow::bail!("--noise must be a finite number >= 0, got {}", args.noise);
    }
    if !(args.match_timeout_s.is_finite() && args.match_timeout_s > 0.0) {
        anyhow::bail!("--match-timeout-s must be > 0");
    }
    let shutdown = ShutdownSignal::install().context("installing signal handling")?;
    if args.traffic {
        return run_traffic(&args, &shutdown);
    }
    let config = VehiclesConfig {
        first_seed: args.first_seed,
        episodes: args.episodes,
        world: WorldParams {
            noise_c1: args.noise,
            max_steps: args.max_steps.unwrap_or(WorldParams::default().max_steps),
            ..WorldParams::default()
        },
        faults: args.faults.config()?.unwrap_or_default(),
        match_timeout: Duration::from_secs_f64(args.match_timeout_s),
        silence: args.silence.as_deref().map(parse_silence).transpose()?,
        ..VehiclesConfig::default()
    };
    let mut json = match &args.json {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let mut trace = match &args.trace {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let ctx = DdsContext::create(DdsConfig::from_env(args.discovery)?)?;
    let mut write_error: Option<std::io::Error> = None;
    let mut on_episode = |r: &crossway::ros::vehicles::EpisodeResult| {
        println!(
            "episode {} seed {}: {} after {} steps, reward {:.1}, deadline misses {}, states lost {}",
            r.episode, r.seed, r.outcome, r.length, r.reward, r.deadline_misses, r.states_lost
        );
        if let Some(w) = json.as_mut() {
            let line = serde_json::json!({
                "seed": r.seed,
                "outcome": r.outcome,
                "length": r.length,
                "reward": r.reward,
                "deadline_misses": r.deadline_misses,
                "states_lost": r.states_lost,
            });
            if let Err(e) = writeln!(w, "{line}").and_then(|_| w.flush()) {
                write_error.get_or_insert(e);
            }
        }
    };
    let mut trace_error: Option<std::io::Error> = None;
    let mut on_step = |s: &crossway::ros::vehicles::StepTrace| {
        if let Some(w) = trace.as_mut() {
            let r = serde_json::to_string(s)
                .map_err(std::io::Error::other)
                .and_then(|line| writeln!(w, "{line}"));
            if let Err(e) = r {
                trace_error.get_or_insert(e);
            }
        }
    };
    let results = run_episodes(&ctx, &config, &shutdown, &mut on_episode, &mut on_step)?;
    if let Some(mut w) = trace {
        w.flush().context("writing --trace")?;
    }
    if let Some(e) = write_error {
        return Err(e).context("writing --json");
    }
    if let Some(e) = trace_error {
        return Err(e).context("writing --trace");
    }
    tracing::info!(episodes = results.len(), "all episodes ran");
    Ok(())
}

/// `crossway vehicles --traffic`: the open traffic of `crossway traffic` over DDS.
fn run_traffic(args: &VehiclesArgs, shutdown: &ShutdownSignal) -> anyhow::Result<()> {
    for (name, v) in [("--duration", args.duration), ("--warmup-s", args.warmup_s)] {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("{name} must be a finite number >= 0, got {v}");
        }
    }
    if args.duration <= 0.0 {
        anyhow::bail!("--duration must be > 0");
    }
    let demand = Demand::new(args.flow).context("--flow")?;
    let mut traffic = TrafficConfig::new(demand, args.seed);
    traffic.world.noise_c1 = args.noise;
    traffic.warmup_s = args.warmup_s;
    traffic.window_s = args.duration;
    let mut config = TrafficVehiclesConfig::new(traffic);
    config.faults = args.faults.config()?.unwrap_or_default();
    config.match_timeout = Duration::from_secs_f64(args.match_timeout_s);
    let ctx = DdsContext::create(DdsConfig::from_env(args.discovery)?)?;
    let end_step = traffic.window_end_step();
    let bar = ProgressBar::new(end_step);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps of arrivals, {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut on_step = |step: u64, road: &[RoadVehicle]| {
        if step.is_multiple_of(10) {
            bar.set_position(step.min(end_step));
            bar.set_message(format!("{} on the road", road.len()));
        }
    };
    let result = run_traffic_vehicles(&ctx, &config, shutdown, &mut on_step)?;
    bar.finish_and_clear();
    let f = &result.figures;
    let d = &result.discovery;
    let opt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    println!(
        "open traffic over DDS: {} veh/h, seed {}, warm-up {} s, window {} s",
        args.flow, args.seed, args.warmup_s, args.duration
    );
    println!(
        "measured arrivals {}, served {}, unserved {}, collided {}, collisions (whole run) {}, deadlocks {}",
        f.arrivals, f.served, f.unserved, f.collided, f.collisions, f.deadlocks
    );
    println!(
        "delay (s): mean {} p50 {} p95 {} max {}; stops/vehicle {}",
        opt(f.delay_mean_s),
        opt(f.delay_p50_s),
        opt(f.delay_p95_s),
        opt(f.delay_max_s),
        opt(f.stops_per_vehicle)
    );
    println!(
        "discovery: ticks before the first command mean {:.2} p50 {} p95 {} max {} over {} vehicles; never commanded {}, braked unheard {}; deadline misses {}; states lost {}; most DDS vehicles at once {}",
        d.mean, d.p50, d.p95, d.max, d.vehicles, d.never_commanded, d.braked_unheard,
        result.deadline_misses, result.states_lost, result.most_vehicles_alive
    );
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&result).context("encoding --json")?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

//! `crossway serve`: the coordinator node (see `crossway::ros::coordinator`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use crossway::record::{RecorderOptions, RecordingTap};
use crossway::ros::coordinator::chain::LAST_RESORT;
use crossway::ros::coordinator::{self, ChainLink, CoordinatorConfig, FallbackChain, MessageTap};
use crossway::ros::dds::{DdsConfig, DdsContext, DiscoveryRange};
use crossway::ros::signals::ShutdownSignal;

use crossway::control::supervisor::SupervisorConfig;
use crossway::ros::coordinator::supervision::CycleSupervisor;

use super::controllers::{build_controller, ControllerOptions};

/// Default policy file of the chain's `policy` link: the set policy for any traffic (the
/// paper's eight-slot policy is `policies/ma-ppo.json`).
const DEFAULT_POLICY: &str = "policies/traffic.json";

/// How the coordinator decides a cycle: shared by `serve` and `replay` (a replay is given
/// what its recording was made with).
#[derive(Debug, Clone, clap::Args)]
#[command(
    mut_arg("policy", |a| a.help("Policy file of the chain's `policy` link: the set policy for any traffic, or the paper's eight-slot `policies/ma-ppo.json` [default: policies/traffic.json]")),
    mut_arg("supervisor_k", |a| a.help(
        "Noise bound of the coordinator's safety supervisor, in standard deviations of one \
         step's position noise (k * c1 must stay below 1/2)")),
    mut_arg("supervisor_noise", |a| a.help(
        "Noise gain c1 of the vehicles the supervisor protects against [default: 1/30, the \
         paper's]")),
)]
pub struct ChainArgs {
    /// Fallback chain, tried in order every cycle (comma-separated controller names). The
    /// default is the learned set policy (`--policy`), VICS when the policy cannot serve, the
    /// reservation controller when VICS overruns its budget, and brake as the last resort. The chain
    /// must end in `brake` (the chain's built-in last resort, which always serves) and name
    /// it only there. Whoever decides, the safety supervisor checks the commands.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "policy,vics,fcfs,brake",
        value_delimiter = ','
    )]
    pub chain: Vec<String>,
    /// How long before each 0.1 s cycle starts its decision runs (ms). Decisions run on the
    /// clock, never waiting for states: each vehicle's newest state is carried forward to
    /// the cycle with the commands it was given. The lead must cover the decision and the
    /// commands' way to the vehicles, which apply the newest command for their tick.
    #[arg(long, value_name = "MS", default_value_t = coordinator::registry::DEFAULT_LEAD_MS as f64)]
    pub lead_ms: f64,
    /// Options of the controllers and of the supervisor (`--policy`, default
    /// policies/traffic.json; `--vics-budget-ms`; `--supervisor-k`, `--supervisor-noise`).
    #[command(flatten)]
    pub options: ControllerOptions,
}

impl ChainArgs {
    /// The decision lead (`--lead-ms`, below one cycle).
    pub fn lead(&self) -> anyhow::Result<Duration> {
        lead(self.lead_ms)
    }

    /// The chain's links with their controllers, and the supervisor behind them unless
    /// `supervised` is false.
    pub fn build(&self, link_budget_ms: f64, supervised: bool) -> anyhow::Result<FallbackChain> {
        let supervisor = supervised.then(|| self.options.supervisor_config());
        build_chain(&self.chain, &self.options, link_budget_ms, supervisor)
    }
}

/// Arguments of `crossway serve`.
#[derive(Debug, clap::Args)]
#[command(after_help = format!("Controllers:\n{}", super::controllers::controller_list()))]
pub struct ServeArgs {
    /// The chain, the decision lead and the controllers' options.
    #[command(flatten)]
    pub decision: ChainArgs,
    /// Largest compute time accepted from a chain link (ms); beyond it
    /// the link's commands are discarded and the next link decides.
    /// 6 ms keeps a cycle's commands within 10 ms of its newest state even when VICS
    /// decides.
    #[arg(long, value_name = "MS", default_value_t = 6.0)]
    pub link_budget_ms: f64,
    /// Run without the safety supervisor (docs/supervisor.md), only to measure what it
    /// costs or prevents: the deciding link's commands then go out as they are (clamped
    /// into [-5, 5] m/s^2).
    #[arg(long)]
    pub no_supervisor: bool,
    /// Also run VICS on every cycle's states on another thread, for timing.
    #[arg(long)]
    pub shadow_vics: bool,
    /// Controller the shadow runs.
    #[arg(long, value_name = "NAME", default_value = "vics")]
    pub shadow_controller: String,
    /// DDS discovery range (default: ROS_AUTOMATIC_DISCOVERY_RANGE, else localhost).
    #[arg(long, value_name = "localhost|subnet")]
    pub discovery: Option<DiscoveryRange>,
    /// Record every Crossway topic seen or sent to this MCAP file.
    #[arg(long, value_name = "PATH.mcap")]
    pub record: Option<PathBuf>,
    /// Cycle latency beyond which a cycle counts as a deadline miss (ms).
    #[arg(long, value_name = "MS", default_value_t = 100.0)]
    pub deadline_ms: f64,
    /// Stop after this many cycles (for tests).
    #[arg(long, hide = true)]
    pub max_cycles: Option<u64>,
}

/// `--lead-ms`: below one cycle.
fn lead(value: f64) -> anyhow::Result<Duration> {
    let lead = ms(value, "lead-ms")?;
    if lead >= Duration::from_millis(100) {
        anyhow::bail!("--lead-ms must be below the 100 ms cycle, got {value}");
    }
    Ok(lead)
}

fn ms(value: f64, name: &str) -> anyhow::Result<Duration> {
    if !(value.is_finite() && value >= 0.0) {
        anyhow::bail!("--{name} must be a finite number >= 0, got {value}");
    }
    Ok(Duration::from_secs_f64(value / 1e3))
}

/// Checks that `chain` ends in braking: `brake` (the chain's built-in last resort) last,
/// and nowhere before (links after it would never run).
pub fn check_chain(chain: &[String]) -> anyhow::Result<()> {
    let listed = chain.join(",");
    match chain.iter().position(|n| n == LAST_RESORT) {
        None => anyhow::bail!(
            "--chain {listed:?} cannot end in braking: its last link must be `{LAST_RESORT}` (the \
             built-in last resort, which always serves), e.g. --chain {listed},{LAST_RESORT}"
        ),
        Some(k) if k + 1 != chain.len() => anyhow::bail!(
            "--chain {listed:?} names `{LAST_RESORT}` before its end: `{LAST_RESORT}` always \
             serves, so {} would never run; put `{LAST_RESORT}` last",
            chain[k + 1..].join(", ")
        ),
        Some(_) => Ok(()),
    }
}

/// The chain's links before the last resort, behind the supervisor when `supervisor` is
/// given; a controller that cannot be built becomes an unavailable link whose reason is
/// published every cycle (a missing policy file is a fallback, not a crash). An unsound
/// supervisor setting is an error: the coordinator does not start unsupervised by mistake.
pub fn build_chain(
    chain: &[String],
    options: &ControllerOptions,
    link_budget_ms: f64,
    supervisor: Option<SupervisorConfig>,
) -> anyhow::Result<FallbackChain> {
    check_chain(chain)?;
    let budget = ms(link_budget_ms, "link-budget-ms")?;
    let mut options = options.clone();
    options
        .policy
        .get_or_insert_with(|| PathBuf::from(DEFAULT_POLICY));
    options.vics_budget_ms = options.vics_budget_ms.min(link_budget_ms);
    // The rollout tries a vehicle only if its tries fit in its budget; a quarter of the
    // link's budget is left for what its estimate misses and for supervising.
    let rollout_cap_ms = 0.75 * link_budget_ms;
    options.rollout_budget_ms = if options.rollout_budget_ms > 0.0 {
        options.rollout_budget_ms.min(rollout_cap_ms)
    } else {
        rollout_cap_ms
    };
    let mut links: Vec<ChainLink> = Vec::new();
    for name in &chain[..chain.len() - 1] {
        let built = build_controller(name, &options);
        if let Err(e) = &built {
            if format!("{e:#}").starts_with("unknown controller") {
                return Err(built
                    .err()
                    .unwrap_or_else(|| anyhow::anyhow!("unknown controller {name}")));
            }
        }
        if links.last().is_some_and(|l| &l.name == name) {
            continue;
        }
        let controller = built.map_err(|e| {
            let why = format!("{e:#}");
            tracing::warn!(link = %name, reason = %why, "chain link unavailable; the next link serves");
            why
        });
        links.push(ChainLink {
            name: name.clone(),
            controller,
            budget: Some(budget),
        });
    }
    let chain = FallbackChain::new(links);
    Ok(match supervisor {
        Some(config) => {
            chain.supervised(CycleSupervisor::new(config).context(
                "cannot start the safety supervisor (--supervisor-k, --supervisor-noise)",
            )?)
        }
        None => chain,
    })
}

/// Runs `crossway serve` until SIGINT/SIGTERM.
pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let shutdown = ShutdownSignal::install().context("installing signal handling")?;
    let chain = args
        .decision
        .build(args.link_budget_ms, !args.no_supervisor)?;
    if args.no_supervisor {
        tracing::warn!("--no-supervisor: the deciding link's commands go out unchecked");
    }
    let shadow = if args.shadow_vics {
        let mut options = args.decision.options.clone();
        options
            .policy
            .get_or_insert_with(|| PathBuf::from(DEFAULT_POLICY));
        match build_controller(&args.shadow_controller, &options) {
            Ok(c) => Some(c),
            Err(e) => {
                tracing::warn!(controller = %args.shadow_controller, error = %format!("{e:#}"), "shadow controller unavailable; --shadow-vics disabled");
                None
            }
        }
    } else {
        None
    };
    let config = CoordinatorConfig {
        deadline: ms(args.deadline_ms, "deadline-ms")?,
        trigger: coordinator::registry::TriggerConfig {
            lead: args.decision.lead()?,
        },
        max_cycles: args.max_cycles,
        ..CoordinatorConfig::default()
    };
    let mut tap = match &args.record {
        Some(path) => match RecordingTap::open(path, RecorderOptions::default()) {
            Ok(tap) => {
                tracing::info!(path = %path.display(), "recording");
                Some(tap)
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot record; the coordinator runs without recording");
                None
            }
        },
        None => None,
    };
    let dds = DdsConfig::from_env(args.discovery)?;
    let ctx = DdsContext::create(dds)?;
    let result = coordinator::run(
        &ctx,
        &config,
        chain,
        shadow,
        tap.as_mut().map(|t| t as &mut dyn MessageTap),
        &shutdown,
    );
    if let Some(tap) = tap {
        match tap.finish() {
            Ok(report) => tracing::info!(
                messages = report.message_count,
                dropped = report.status.dropped,
                "recording finished"
            ),
            Err(e) => tracing::error!(error = %e, "recording could not be finished"),
        }
    }
    let summary = result?;
    let lat = &summary.latency;
    if let (Some(p50), Some(p99)) = (lat.quantile_s(0.5), lat.quantile_s(0.99)) {
        tracing::info!(
            cycles = summary.cycles,
            commanded_cycles = lat.count(),
            p50_ms = p50 * 1e3,
            p99_ms = p99 * 1e3,
            max_ms = lat.max_s() * 1e3,
            clamped_commands = summary.clamped_commands,
            "cycle latency (p50, p99 from a histogram, within 12%; max exact)"
        );
    }
    let sup = &summary.supervisor;
    if let (Some(p50), Some(p99)) = (sup.compute.quantile_s(0.5), sup.compute.quantile_s(0.99)) {
        tracing::info!(
            cycles = sup.cycles,
            cycles_with_intervention = sup.cycles_with_intervention,
            replaced = sup.replaced,
            unsafe_vehicle_cycles = sup.unsafe_vehicle_cycles,
            compute_p50_us = p50 * 1e6,
            compute_p99_us = p99 * 1e6,
            "safety supervisor (compute p50, p99 from a histogram, within 12%)"
        );
    }
    Ok(())
}

//! The controller registry: the one place that maps a controller name to a controller.
//! To add a controller, add one entry to [`CONTROLLERS`] (name, help, builder); every
//! subcommand that takes `--controller` (eval, the ROS 2 coordinator, ...) then knows it.

use anyhow::Context;
use crossway::control::brake::Brake;
use crossway::control::cruise::Cruise;
use crossway::control::fcfs::Fcfs;
use crossway::control::overpass::Overpass;
use crossway::control::shield::{Fallback, Shield, ShieldConfig};
use crossway::control::signal::{Signal, SignalTiming};
use crossway::control::stop::AllWayStop;
use crossway::control::supervisor::envelope::NoiseBound;
use crossway::control::supervisor::{BoxStallScope, Supervised, SupervisorConfig};
use crossway::control::vics::{Vics, VicsConfig};
use crossway::control::Controller;
use crossway::scenario::params::{NOISE_C1_DEFAULT, NOISE_C2_M};
use std::path::PathBuf;

/// Options some controllers need, shared by every subcommand that builds controllers.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerOptions {
    /// Policy file for `--controller policy`.
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// Wall-clock budget per VICS solve (ms).
    #[arg(long, value_name = "MS", default_value_t = 50.0)]
    pub vics_budget_ms: f64,
    /// Most solver iterations per VICS solve [default: the controller's own cap, 800 for
    /// `vics`]; with a large `--vics-budget-ms` the work, and so the commands, no longer
    /// depend on the machine (the set-policy trainer's VICS teacher uses 100).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub vics_iterations: Option<u32>,
    /// Noise bound of `supervised:NAME` controllers, in standard deviations of one step's
    /// position noise (k * c1 must stay below 1/2).
    #[arg(long, value_name = "K", default_value_t = crossway::control::supervisor::K_SIGMA_DEFAULT)]
    pub supervisor_k: f64,
    /// Noise gain c1 the supervisor protects against [default: the run's --noise, else 1/30].
    #[arg(long, value_name = "C1")]
    pub supervisor_noise: Option<f64>,
    /// Seconds the first vehicle of the supervisor's priority list may stand before the
    /// supervisor moves it (nobody yields to it, so it can always go; 0: never move it).
    #[arg(long, value_name = "S", default_value_t = crossway::control::supervisor::PROGRESS_AFTER_CYCLES_DEFAULT as f64 * crossway::scenario::params::DT_S)]
    pub supervisor_progress_s: f64,
    /// Seconds a vehicle may crawl inside the box before the supervisor moves it ahead in
    /// its priority list where that is free and raises its command as for the list's first
    /// vehicle (the box-stall rule, docs/supervisor.md; 0: off). With the default scope it
    /// applies only while the set policy decides.
    #[arg(long, value_name = "S", default_value_t = BOX_STALL_S_DEFAULT)]
    pub supervisor_box_stall_s: f64,
    /// Whose decisions the box-stall rule applies to: `holders`, only while a controller
    /// that may hold vehicles standing in the box decides (the set policy), or `every`.
    #[arg(long, value_enum, value_name = "SCOPE", default_value_t = BoxStallScope::Holders)]
    pub supervisor_box_stall_scope: BoxStallScope,
    /// `rollout` only: how far each candidate command is rolled forward (s).
    #[arg(long, value_name = "S", default_value_t = crossway::control::rollout::HORIZON_S_DEFAULT)]
    pub rollout_horizon_s: f64,
    /// `rollout` only: how long a candidate command is held before the policy takes over (s).
    #[arg(long, value_name = "S", default_value_t = crossway::control::rollout::HOLD_S_DEFAULT)]
    pub rollout_hold_s: f64,
    /// `rollout` only: the commands each vehicle tries besides the policy's (m/s^2).
    #[arg(long, value_name = "A,..", value_delimiter = ',', allow_hyphen_values = true, default_values_t = [5.0])]
    pub rollout_candidates: Vec<f64>,
    /// `rollout` only: rounds over the vehicles per cycle (stops early once a round changes nothing).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub rollout_passes: u32,
    /// `rollout` only: the candidates are offsets from the policy's command, not commands.
    #[arg(long)]
    pub rollout_relative: bool,
    /// `rollout` only: least gain in the rollout cost (s of time in the scene) for which a
    /// vehicle leaves the policy's command.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub rollout_min_gain_s: f64,
    /// `rollout` only: compute budget per cycle (ms); a vehicle is tried only if its tries
    /// fit in what is left, the others keep the policy's commands (0: no budget, every
    /// vehicle is tried; `serve` caps it at three quarters of --link-budget-ms).
    #[arg(long, value_name = "MS", default_value_t = 50.0)]
    pub rollout_budget_ms: f64,
}

impl ControllerOptions {
    /// `base` with the wall-clock budget and, if given, the iteration cap of these options.
    fn vics_config(&self, base: VicsConfig) -> VicsConfig {
        let mut config = base.with_budget_ms(self.vics_budget_ms);
        if let Some(n) = self.vics_iterations {
            config.max_iterations = n;
        }
        config
    }
}

/// What a builder is given: the command-line options and, under open traffic, the run's demand.
#[derive(Debug, Clone, Copy)]
pub struct BuildInputs<'a> {
    /// Options shared by every subcommand.
    pub options: &'a ControllerOptions,
    /// Open traffic only: the run's flow per entrance (veh/h), in D, U, L, R order
    /// (`crossway::scenario::traffic::ENTRANCES`); `None` for the paper's episodes and the
    /// ROS 2 coordinator. A fixed-time signal times its cycle from these.
    pub entrance_flows_vph: Option<[f64; 4]>,
}

/// How the open-traffic simulator must run a controller.
#[derive(Debug, Clone, Copy)]
pub struct OpenTrafficNeeds {
    /// Apply the collision test between vehicles of different entrances (`false` only for
    /// the overpass, whose vehicles of different entrances ignore each other).
    pub cross_entrance_collisions: bool,
    /// Deadlock grace beyond 60 s for a run with these inputs (s): one cycle for a signal.
    pub deadlock_extra_s: fn(&BuildInputs<'_>) -> anyhow::Result<f64>,
    /// A line `crossway traffic` prints for a run with these inputs, if any (the signal's
    /// timing and Webster's analytic delay).
    pub note: fn(&BuildInputs<'_>) -> anyhow::Result<Option<String>>,
}

impl OpenTrafficNeeds {
    /// The common case: every collision tested, no extra deadlock grace.
    pub const STANDARD: OpenTrafficNeeds = OpenTrafficNeeds {
        cross_entrance_collisions: true,
        deadlock_extra_s: |_| Ok(0.0),
        note: |_| Ok(None),
    };
}

impl ControllerOptions {
    /// The supervisor settings these options ask for.
    pub fn supervisor_config(&self) -> SupervisorConfig {
        SupervisorConfig {
            noise: NoiseBound {
                k_sigma: self.supervisor_k,
                noise_c1: self.supervisor_noise.unwrap_or(NOISE_C1_DEFAULT),
                noise_c2_m: NOISE_C2_M,
            },
            progress_after_cycles: cycles_of(self.supervisor_progress_s),
            box_stall_after_cycles: cycles_of(self.supervisor_box_stall_s),
            box_stall_scope: self.supervisor_box_stall_scope,
        }
    }
}

/// `--supervisor-box-stall-s`'s default: on at one second, scoped to the set policy
/// (validation, docs/supervisor.md: a fifth less supervised delay at 5700 veh/h over ten
/// hours, the paper's waves and the flows up to 4800 veh/h unchanged to the digit).
pub const BOX_STALL_S_DEFAULT: f64 = 1.0;

/// A duration in seconds as whole control cycles, `None` below one cycle (a rule that is off).
fn cycles_of(seconds: f64) -> Option<u32> {
    let cycles = (seconds / crossway::scenario::params::DT_S).round();
    (cycles >= 1.0).then_some(cycles.min(u32::MAX as f64) as u32)
}

/// Prefix of a supervised controller's name: `supervised:NAME` is NAME behind the supervisor.
pub const SUPERVISED_PREFIX: &str = "supervised:";

/// One registered controller.
pub struct ControllerEntry {
    /// Name given to `--controller`.
    pub name: &'static str,
    /// One-line description.
    pub help: &'static str,
    /// Builds a fresh controller (one per worker thread or run).
    pub build: fn(&BuildInputs<'_>) -> anyhow::Result<Box<dyn Controller>>,
    /// Simulator settings under open traffic (`crossway traffic`).
    pub open_traffic: OpenTrafficNeeds,
}

/// Every controller the command line can build.
pub const CONTROLLERS: &[ControllerEntry] = &[
    ControllerEntry {
        name: "policy",
        help: "trained policy (--policy FILE), mean action: the paper's eight-slot MA-PPO/PPO network, or the set policy for any scene (the file's kind decides)",
        build: |i| {
            let o = i.options;
            let path = policy_path(o, "policy")?;
            let world = crossway::scenario::WorldParams::default();
            Ok(crossway::control::policy::set::load_policy_controller(path, &world)?)
        },
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "policy-shielded",
        help: "policy (--policy FILE) behind a predictive safety shield; fcfs takes over an episode the policy would crash",
        build: |i| {
            let o = i.options;
            let path = policy_path(o, "policy-shielded")?;
            let world = crossway::scenario::WorldParams::default();
            let policy = crossway::control::policy::PolicyController::load(path, &world)?;
            let shield = Shield::new(policy, &world, ShieldConfig::default());
            Ok(Box::new(Fallback::new("policy-shielded", shield, Fcfs::default())))
        },
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "rollout",
        help: "set policy (--policy FILE) behind the supervisor, improved every cycle by rollouts on the prior model (--rollout-*): milliseconds per cycle, within --rollout-budget-ms",
        build: |i| {
            let o = i.options;
            let path = policy_path(o, "rollout")?;
            let world = crossway::scenario::WorldParams::default();
            let file = crossway::control::policy::set::SetPolicyFile::load(path, &world)?;
            anyhow::ensure!(
                o.rollout_budget_ms.is_finite() && o.rollout_budget_ms >= 0.0,
                "--rollout-budget-ms must be a non-negative number of milliseconds"
            );
            let base = crossway::control::rollout::RolloutSettings::from_seconds(
                o.rollout_horizon_s,
                o.rollout_hold_s,
                o.rollout_candidates.clone(),
            )
            .context("--rollout-horizon-s, --rollout-hold-s, --rollout-candidates")?;
            let settings = crossway::control::rollout::RolloutSettings {
                passes: o.rollout_passes,
                relative: o.rollout_relative,
                min_gain_s: o.rollout_min_gain_s,
                budget_ms: (o.rollout_budget_ms > 0.0).then_some(o.rollout_budget_ms),
                ..base
            };
            Ok(Box::new(crossway::control::rollout::RolloutController::new(
                crossway::control::policy::set::SetPolicyController::new(file.policy),
                crossway::control::supervisor::Supervisor::new(o.supervisor_config())?,
                settings,
            )))
        },
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "fcfs",
        help: "reservation baseline (first come, first served; never collides)",
        build: |_| Ok(Box::new(Fcfs::default())),
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "vics",
        help: "VICS MPC fallback (paper's cost + car following, stretch risk, priority order)",
        build: |i| {
            Ok(Box::new(Vics::new(i.options.vics_config(VicsConfig::fallback()))))
        },
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "vics-paper",
        help: "VICS exactly as in the paper (Sec. IV-B), solved with SLSQP",
        build: |i| {
            Ok(Box::new(Vics::new(i.options.vics_config(VicsConfig::paper()))))
        },
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "overpass",
        help: "the physical limit: entrances ignore each other, car following in each lane (open traffic skips cross-entrance collisions)",
        build: |_| Ok(Box::new(Overpass::default())),
        open_traffic: OpenTrafficNeeds {
            cross_entrance_collisions: false,
            ..OpenTrafficNeeds::STANDARD
        },
    },
    ControllerEntry {
        name: "signal",
        help: "fixed-time signal, 4 phases, Webster's timing from the run's flows (minimum greens without a demand)",
        build: |i| Ok(Box::new(Signal::with_timing(signal_timing(i)?))),
        open_traffic: OpenTrafficNeeds {
            cross_entrance_collisions: true,
            deadlock_extra_s: |i| Ok(signal_timing(i)?.cycle_s()),
            note: |i| Ok(Some(signal_timing(i)?.to_string())),
        },
    },
    ControllerEntry {
        name: "stop",
        help: "all-way stop: every vehicle stops, then goes in order of arrival when no conflicting vehicle is in or committed to the box",
        build: |_| Ok(Box::new(AllWayStop::default())),
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "cruise",
        help: "everyone accelerates to 10 m/s, no coordination",
        build: |_| Ok(Box::new(Cruise)),
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
    ControllerEntry {
        name: "brake",
        help: "everyone stops before the box (the fallback's last link)",
        build: |_| Ok(Box::new(Brake)),
        open_traffic: OpenTrafficNeeds::STANDARD,
    },
];

/// The `--policy` file a controller that runs a policy needs, or an error saying so.
fn policy_path<'a>(
    options: &'a ControllerOptions,
    controller: &str,
) -> anyhow::Result<&'a PathBuf> {
    options
        .policy
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("--controller {controller} needs --policy FILE"))
}

/// The signal's timing for a run's inputs: Webster's from its per-entrance flows, or every
/// green at the minimum when there is no demand (the paper's episodes, the coordinator).
fn signal_timing(inputs: &BuildInputs<'_>) -> anyhow::Result<SignalTiming> {
    Ok(SignalTiming::from_flows(
        inputs.entrance_flows_vph.unwrap_or([0.0; 4]),
    )?)
}

/// The registry entry of `name`, or an error listing the known names. For
/// `supervised:NAME` it is NAME's entry (the supervisor changes no simulator setting).
pub fn controller_entry(name: &str) -> anyhow::Result<&'static ControllerEntry> {
    let name = name.strip_prefix(SUPERVISED_PREFIX).unwrap_or(name);
    CONTROLLERS.iter().find(|e| e.name == name).ok_or_else(|| {
        anyhow::anyhow!(
            "unknown controller {name:?}; known: {}, and {SUPERVISED_PREFIX}NAME for any of them",
            CONTROLLERS
                .iter()
                .map(|e| e.name)
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

/// Builds the controller registered as `name` for `inputs`, or `supervised:NAME`: NAME
/// behind the safety supervisor (`control::supervisor`).
pub fn build_with_inputs(
    name: &str,
    inputs: &BuildInputs<'_>,
) -> anyhow::Result<Box<dyn Controller>> {
    if let Some(inner) = name.strip_prefix(SUPERVISED_PREFIX) {
        let inner = build_with_inputs(inner, inputs)?;
        return Ok(Box::new(Supervised::new(
            inner,
            inputs.options.supervisor_config(),
        )?));
    }
    (controller_entry(name)?.build)(inputs)
}

/// Builds the controller registered as `name` (no open-traffic demand).
pub fn build_controller(
    name: &str,
    options: &ControllerOptions,
) -> anyhow::Result<Box<dyn Controller>> {
    build_with_inputs(
        name,
        &BuildInputs {
            options,
            entrance_flows_vph: None,
        },
    )
}

/// `NAME  help` lines for `--help` texts and error messages.
pub fn controller_list() -> String {
    let mut lines: Vec<String> = CONTROLLERS
        .iter()
        .map(|e| format!("  {:<12} {}", e.name, e.help))
        .collect();
    lines.push(format!(
        "  {SUPERVISED_PREFIX}NAME  any of the above behind the safety supervisor (--supervisor-k, --supervisor-noise)"
    ));
    lines.join("\n")
}

//! The controller registry: the one place that maps a controller name to a controller.
//! To add a controller, add one entry to [`CONTROLLERS`] (name, help, builder); every
//! subcommand that takes `--controller` (eval, the ROS 2 coordinator, ...) then knows it.

use crossway::control::brake::Brake;
use crossway::control::cruise::Cruise;
use crossway::control::fcfs::Fcfs;
use crossway::control::shield::{Fallback, Shield, ShieldConfig};
use crossway::control::supervisor::envelope::NoiseBound;
use crossway::control::supervisor::{Supervised, SupervisorConfig};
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
    /// Noise bound of `supervised:NAME` controllers, in standard deviations of one step's
    /// position noise (k * c1 must stay below 1/2).
    #[arg(long, value_name = "K", default_value_t = crossway::control::supervisor::K_SIGMA_DEFAULT)]
    pub supervisor_k: f64,
    /// Noise gain c1 the supervisor protects against [default: the run's --noise, else 1/30].
    #[arg(long, value_name = "C1")]
    pub supervisor_noise: Option<f64>,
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
        }
    }
}

/// Prefix of a supervised controller's name: `supervised:NAME` is NAME behind the supervisor.
pub const SUPERVISED_PREFIX: &str = "supervised:";

/// One registered controller.
pub struct ControllerEntry {
    /// Name given to `--controller`.
    pub name: &'static str,
    /// One-line description.
    pub help: &'static str,
    /// Builds a fresh controller (one per worker thread).
    pub build: fn(&ControllerOptions) -> anyhow::Result<Box<dyn Controller>>,
}

/// Every controller the command line can build.
pub const CONTROLLERS: &[ControllerEntry] = &[
    ControllerEntry {
        name: "policy",
        help: "trained MA-PPO/PPO policy (--policy FILE), mean action",
        build: |o| {
            let path = o
                .policy
                .as_ref()
                .ok_or_else(|| anyhow::anyhow!("--controller policy needs --policy FILE"))?;
            let world = crossway::scenario::WorldParams::default();
            Ok(Box::new(crossway::control::policy::PolicyController::load(path, &world)?))
        },
    },
    ControllerEntry {
        name: "policy-shielded",
        help: "policy (--policy FILE) behind a predictive safety shield; fcfs takes over an episode the policy would crash",
        build: |o| {
            let path = o
                .policy
                .as_ref()
                .ok_or_else(|| anyhow::anyhow!("--controller policy-shielded needs --policy FILE"))?;
            let world = crossway::scenario::WorldParams::default();
            let policy = crossway::control::policy::PolicyController::load(path, &world)?;
            let shield = Shield::new(policy, &world, ShieldConfig::default());
            Ok(Box::new(Fallback::new("policy-shielded", shield, Fcfs::default())))
        },
    },
    ControllerEntry {
        name: "fcfs",
        help: "reservation baseline (first come, first served; never collides)",
        build: |_| Ok(Box::new(Fcfs::default())),
    },
    ControllerEntry {
        name: "vics",
        help: "VICS MPC fallback (paper's cost + car following, stretch risk, priority order)",
        build: |o| {
            let config = VicsConfig::fallback().with_budget_ms(o.vics_budget_ms);
            Ok(Box::new(Vics::new(config)))
        },
    },
    ControllerEntry {
        name: "vics-paper",
        help: "VICS exactly as in the paper (Sec. IV-B), solved with SLSQP",
        build: |o| {
            let config = VicsConfig::paper().with_budget_ms(o.vics_budget_ms);
            Ok(Box::new(Vics::new(config)))
        },
    },
    ControllerEntry {
        name: "cruise",
        help: "everyone accelerates to 10 m/s, no coordination",
        build: |_| Ok(Box::new(Cruise)),
    },
    ControllerEntry {
        name: "brake",
        help: "everyone stops before the box (the fallback's last link)",
        build: |_| Ok(Box::new(Brake)),
    },
];

/// Builds the controller registered as `name`, or `supervised:NAME`: NAME behind the
/// supervisor (`control::supervisor`).
pub fn build_controller(
    name: &str,
    options: &ControllerOptions,
) -> anyhow::Result<Box<dyn Controller>> {
    if let Some(inner) = name.strip_prefix(SUPERVISED_PREFIX) {
        let inner = build_controller(inner, options)?;
        return Ok(Box::new(Supervised::new(
            inner,
            options.supervisor_config(),
        )?));
    }
    match CONTROLLERS.iter().find(|e| e.name == name) {
        Some(entry) => (entry.build)(options),
        None => anyhow::bail!(
            "unknown controller {name:?}; known: {}",
            CONTROLLERS
                .iter()
                .map(|e| e.name)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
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

//! `crossway replay REC.mcap`: the recording's vehicle states through the coordinator's own
//! intake, registry and cycle code on the recorded clock, commands compared with the
//! recorded ones (see `crossway::record::replay`). Exits non-zero when a command was not
//! reproduced (budget-cut cycles excepted), so every field recording is a regression test.

use std::path::PathBuf;

use anyhow::Context;
use crossway::record::replay::{
    recorded_with_supervisor, replay, Difference, Mismatch, DEFAULT_TOLERANCE_MPS2,
};
use crossway::ros::coordinator::CoordinatorConfig;

use super::serve::ChainArgs;

/// VICS budget of a replay by default (ms): every solve converges, whatever this host's
/// speed (a recording's budget-cut solves are excepted).
const REPLAY_VICS_BUDGET_MS: &str = "1000000";

/// Arguments of `crossway replay`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "The chain and controller options must be those the recording was \
    made with (serve's defaults unless you gave others); whether the safety supervisor ran \
    is read from the recording's statuses. See docs/replay.md.",
    mut_arg("vics_budget_ms", |a| a
        .default_value(REPLAY_VICS_BUDGET_MS)
        .help("Wall-clock budget of a VICS solve in the replay (ms). The default, 1000 s, \
               lets every solve converge, so the replay does not depend on this host's \
               speed; the recording's budget-cut solves are then excepted. (The chain's \
               link budget never trips on a recording's clock.)"))
)]
pub struct ReplayArgs {
    /// The recording (MCAP, as written by `crossway serve --record` or `crossway demo`).
    #[arg(value_name = "REC.mcap")]
    pub recording: PathBuf,
    /// The chain, decision lead and controller options the recording was made with (as
    /// `crossway serve`).
    #[command(flatten)]
    pub decision: ChainArgs,
    /// Largest acceleration difference that still counts as the same command (m/s^2).
    #[arg(long, value_name = "MPS2", default_value_t = DEFAULT_TOLERANCE_MPS2)]
    pub tolerance_mps2: f64,
    /// Differences listed at most (all are counted).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub list: usize,
}

/// Runs `crossway replay`.
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    let lead = args.decision.lead()?;
    if !(args.tolerance_mps2.is_finite() && args.tolerance_mps2 >= 0.0) {
        anyhow::bail!("--tolerance-mps2 must be a finite number >= 0");
    }
    let recording = crossway::report::read_file(&args.recording)?;
    let supervised = recorded_with_supervisor(&recording);
    let chain = args
        .decision
        .build(args.decision.options.vics_budget_ms, supervised)?;
    let mut config = CoordinatorConfig::default();
    config.trigger.lead = lead;
    let report = replay(&recording, chain, &config, args.tolerance_mps2)
        .with_context(|| format!("replaying {}", args.recording.display()))?;
    println!("Replay of {}", args.recording.display());
    if let Some(why) = &recording.truncated {
        println!("  recording incomplete ({why}): replayed what was read");
    }
    println!(
        "  safety supervisor: {}",
        if supervised {
            "on (as the recorded statuses say)"
        } else {
            "off (the recorded statuses say it did not run)"
        }
    );
    println!(
        "  {} vehicle states ({} rejected again), {} cycles with vehicles",
        report.vehicle_states, report.rejected_states, report.commanded_cycles
    );
    let by: Vec<String> = report
        .recorded_by_controller
        .iter()
        .map(|(c, n)| format!("{c} {n}"))
        .collect();
    println!(
        "  commands: {} recorded ({}), {} replayed",
        report.recorded_commands,
        by.join(", "),
        report.replayed_commands
    );
    if report.recorded_outside_limit > 0 {
        println!(
            "  {} recorded commands lay outside [-5, 5] m/s^2 (recorded before the output clamp): compared after clamping",
            report.recorded_outside_limit
        );
    }
    println!(
        "  reproduced: {} of {} (same controller, |difference| <= {:e} m/s^2; largest {:.3e})",
        report.reproduced, report.recorded_commands, args.tolerance_mps2, report.max_abs_diff_mps2
    );
    println!(
        "  budget-cut cycles of the recording (excepted, not replayable): {} commands differ",
        report.budget_cut.len()
    );
    list(&report.budget_cut, args.list);
    let largest = report
        .after_budget_cut
        .iter()
        .filter_map(|d| match d.mismatch {
            Mismatch::Acceleration { recorded, replayed } => Some((recorded - replayed).abs()),
            _ => None,
        })
        .fold(0.0, f64::max);
    println!(
        "  later cycles of those vehicles (excepted, warm start moved by the cut): {} commands differ, largest acceleration difference {largest:.3e} m/s^2",
        report.after_budget_cut.len()
    );
    list(&report.after_budget_cut, args.list);
    println!("  differences: {}", report.differences.len());
    list(&report.differences, args.list);
    if !report.reproduced_all() {
        anyhow::bail!(
            "{} commands not reproduced (see the list above); a recording made with another \
             policy or chain replays with the same --policy / --chain (recordings made before \
             2026-12-17 used --policy policies/ma-ppo.json)",
            report.differences.len()
        );
    }
    println!("  recorded commands reproduced");
    Ok(())
}

fn list(diffs: &[Difference], at_most: usize) {
    for d in diffs.iter().take(at_most) {
        let what = match &d.mismatch {
            Mismatch::Controller { recorded, replayed } => {
                format!("controller {recorded} -> {replayed}")
            }
            Mismatch::Acceleration { recorded, replayed } => {
                format!("acceleration {recorded:.6} -> {replayed:.6} m/s^2")
            }
            Mismatch::MissingInReplay => "no command in the replay".into(),
            Mismatch::ExtraInReplay => "command not in the recording".into(),
        };
        let cycle = |c: Option<u64>| c.map_or("-".to_string(), |c| c.to_string());
        println!(
            "    {} state {:.3} s (cycle {} / replay {}): {what}",
            d.vehicle_id,
            d.state_stamp.as_secs_f64(),
            cycle(d.recorded_cycle),
            cycle(d.replayed_cycle)
        );
    }
    if diffs.len() > at_most {
        println!("    ... and {} more", diffs.len() - at_most);
    }
}

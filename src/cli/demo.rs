//! `crossway demo`: the whole product in one command. Starts the coordinator
//! (`crossway serve --shadow-vics --record PATH`) and the simulated vehicles
//! (`crossway vehicles`) as two separate processes talking over real DDS on
//! this host, waits for the vehicles to run their episodes, stops the
//! coordinator cleanly with SIGINT (so the recording is finished), and prints
//! the latency report of the recording. With `--traffic Q` the vehicles run open traffic
//! (`crossway vehicles --traffic`) for `--duration` seconds instead of episodes, and the
//! report adds the served vehicles and their delays.
//!
//! DDS stays on this host: the children get `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`
//! whatever the caller's environment says (the nodes' default is localhost already).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};

use super::report as report_cli;

/// Episodes run by default: about a minute on this machine.
pub const DEFAULT_EPISODES: u32 = 10;
/// First scenario seed by default (the evaluation range, as `crossway eval`).
pub const DEFAULT_FIRST_SEED: u64 = 1_000_000;
/// Policy file the coordinator loads by default (its fallback chain covers a missing file).
pub const DEFAULT_POLICY: &str = "policies/traffic.json";
/// Directory the recording goes to when `--record` is not given (the repository's
/// `recordings/`, where the committed `demo.mcap` lives; timestamped files are ignored by git).
pub const DEFAULT_RECORDINGS_DIR: &str = "recordings";
/// How long the coordinator may take to finish its recording after SIGINT.
const STOP_TIMEOUT: Duration = Duration::from_secs(20);
/// Upper bound on one episode's wall time (600 steps of 0.1 s, plus discovery).
const EPISODE_WALL_BOUND: Duration = Duration::from_secs(90);
/// Log filter of the children unless `RUST_LOG` is set: warnings, without the
/// DDS stack's chatter about message sizes and `ROS_DISTRO`.
const CHILD_LOG_FILTER: &str = "warn,rustdds=error,ros2_client=error";
/// How often the children are polled.
const POLL: Duration = Duration::from_millis(100);

/// Arguments of `crossway demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Number of episodes the simulated vehicles run.
    #[arg(long, default_value_t = DEFAULT_EPISODES)]
    pub episodes: u32,
    /// Scenario seed of the first episode (episode k uses first + k).
    #[arg(long, default_value_t = DEFAULT_FIRST_SEED)]
    pub first_seed: u64,
    /// Where the recording goes (default: recordings/crossway-demo-<UTC time>.mcap, the
    /// directory made if missing).
    #[arg(long, value_name = "PATH.mcap")]
    pub record: Option<PathBuf>,
    /// Also write the latency report as JSON to this file.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Open traffic at Q veh/h instead of episodes (`crossway vehicles --traffic`).
    #[arg(long, value_name = "VEH_PER_H")]
    pub traffic: Option<f64>,
    /// With --traffic: seconds of arrivals (the road then drains).
    #[arg(long, value_name = "S", default_value_t = 120.0, requires = "traffic")]
    pub duration: f64,
    /// With --traffic: run seed (the arrivals of `crossway traffic --seed`).
    #[arg(long, default_value_t = 1, requires = "traffic")]
    pub seed: u64,
    /// Policy file of the coordinator's `policy` link: a set policy for any traffic or the
    /// paper's eight-slot policy (`policies/ma-ppo.json`) [default: policies/traffic.json].
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// Run the coordinator without its safety supervisor (`crossway serve
    /// --no-supervisor`), only to measure what the supervisor costs or prevents.
    #[arg(long)]
    pub no_supervisor: bool,
    /// The coordinator's fallback chain (`crossway serve --chain`), e.g.
    /// `rollout,vics,fcfs,brake` to decide with the policy's lookahead [default: serve's].
    #[arg(long, value_name = "NAME,..")]
    pub chain: Option<String>,
    /// Largest compute time accepted from a chain link (`crossway serve --link-budget-ms`)
    /// [default: serve's].
    #[arg(long, value_name = "MS")]
    pub link_budget_ms: Option<f64>,
    /// Faults of the vehicles' state messages, passed on to `crossway vehicles`.
    #[command(flatten, next_help_heading = "Link faults (docs/faults.md)")]
    pub faults: super::faults::LinkFaultArgs,
}

/// Upper bound on the drain after open traffic's last arrival (the simulator's own bound).
const TRAFFIC_DRAIN_BOUND: Duration = Duration::from_secs(660);

/// The vehicles' arguments and the wall-time bound of their run.
fn vehicles_args(args: &DemoArgs) -> anyhow::Result<(Vec<String>, Duration)> {
    let mut out: Vec<String> = ["vehicles", "--discovery", "localhost"]
        .map(String::from)
        .to_vec();
    let bound = match args.traffic {
        Some(flow) => {
            if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 86_400.0) {
                bail!("--duration must be in (0, 86400] s, got {}", args.duration);
            }
            out.extend([
                "--traffic".to_string(),
                "--flow".to_string(),
                flow.to_string(),
                "--duration".to_string(),
                args.duration.to_string(),
                "--seed".to_string(),
                args.seed.to_string(),
            ]);
            Duration::from_secs_f64(args.duration) + TRAFFIC_DRAIN_BOUND
        }
        None => {
            out.extend([
                "--first-seed".to_string(),
                args.first_seed.to_string(),
                "--episodes".to_string(),
                args.episodes.to_string(),
            ]);
            EPISODE_WALL_BOUND * args.episodes
        }
    };
    args.faults.config()?;
    out.extend(args.faults.to_args());
    Ok((out, bound))
}

/// Runs `crossway demo`.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (vehicle_args, wall_bound) = vehicles_args(&args)?;
    let policy = match &args.policy {
        Some(p) if !p.exists() => bail!(
            "policy file {} not found (leave out --policy for the shipped {DEFAULT_POLICY})",
            p.display()
        ),
        Some(p) => p.clone(),
        None => default_policy(),
    };
    let record = match args.record {
        Some(p) => p,
        None => Path::new(DEFAULT_RECORDINGS_DIR).join(format!(
            "crossway-demo-{}.mcap",
            utc_stamp(SystemTime::now())
        )),
    };
    if let Some(dir) = record.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create directory {}", dir.display()))?;
    }
    let exe = std::env::current_exe().context("cannot find the crossway executable")?;

    // Ctrl-C reaches the children too (same process group); the demo itself
    // only notes it and goes on to stop them in order and report.
    let interrupted = Arc::new(AtomicBool::new(false));
    for sig in [libc::SIGINT, libc::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&interrupted))
            .context("cannot install the signal handler")?;
    }

    match args.traffic {
        Some(flow) => println!(
            "crossway demo: open traffic at {flow} veh/h for {} s (seed {}), coordinator with --shadow-vics, recording to {}",
            args.duration,
            args.seed,
            record.display()
        ),
        None => println!(
            "crossway demo: {} episodes from seed {}, coordinator with --shadow-vics, recording to {}",
            args.episodes,
            args.first_seed,
            record.display()
        ),
    }
    if policy.exists() {
        println!("  policy: {}", policy.display());
    } else {
        println!(
            "  policy: {} not found; the coordinator's fallback chain decides instead",
            policy.display()
        );
    }
    let mut serve_args: Vec<&std::ffi::OsStr> = vec![
        "serve".as_ref(),
        "--discovery".as_ref(),
        "localhost".as_ref(),
        "--shadow-vics".as_ref(),
        "--policy".as_ref(),
        policy.as_os_str(),
        "--record".as_ref(),
        record.as_os_str(),
    ];
    if args.no_supervisor {
        serve_args.push("--no-supervisor".as_ref());
    }
    if let Some(chain) = &args.chain {
        serve_args.push("--chain".as_ref());
        serve_args.push(chain.as_ref());
    }
    let link_budget = args.link_budget_ms.map(|ms| ms.to_string());
    if let Some(ms) = &link_budget {
        serve_args.push("--link-budget-ms".as_ref());
        serve_args.push(ms.as_ref());
    }
    let mut serve = spawn(&exe, &serve_args, Stdio::null())
        .context("cannot start the coordinator (crossway serve)")?;
    let vehicle_args: Vec<&std::ffi::OsStr> = vehicle_args.iter().map(|a| a.as_ref()).collect();
    let vehicles = spawn(&exe, &vehicle_args, Stdio::inherit());
    let mut vehicles = match vehicles {
        Ok(v) => v,
        Err(e) => {
            stop(&mut serve, "coordinator");
            return Err(e).context("cannot start the simulated vehicles (crossway vehicles)");
        }
    };

    let deadline = Instant::now() + wall_bound + Duration::from_secs(30);
    let outcome = supervise(&mut serve, &mut vehicles, deadline, &interrupted);
    if outcome.is_err() || interrupted.load(Ordering::SeqCst) {
        stop(&mut vehicles, "vehicles");
    }
    let serve_status = stop(&mut serve, "coordinator");

    println!();
    let report = report_cli::report_and_print(&record, args.json.as_deref(), None);
    println!();
    println!("Recording: {}", record.display());
    println!(
        "  `crossway report {}` reports on it again; Foxglove opens it, `ros2 bag play` replays it.",
        record.display()
    );
    if interrupted.load(Ordering::SeqCst) {
        bail!("interrupted: the report covers what was recorded until then");
    }
    let vehicles_status = outcome?;
    report?;
    if !vehicles_status.success() {
        bail!("the simulated vehicles exited with {vehicles_status}");
    }
    match serve_status {
        Some(s) if s.success() => {}
        Some(s) => bail!("the coordinator exited with {s}"),
        None => {
            bail!("the coordinator did not stop after SIGINT and was killed (recording truncated)")
        }
    }
    Ok(())
}

/// The shipped policy: `policies/traffic.json` under the current directory, else
/// under the source tree the binary was built from (so `cargo run` works from anywhere).
fn default_policy() -> PathBuf {
    let here = PathBuf::from(DEFAULT_POLICY);
    let built_from = Path::new(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_POLICY);
    if !here.exists() && built_from.exists() {
        built_from
    } else {
        here
    }
}

/// Starts `exe args` with DDS discovery pinned to this host and quiet logs
/// (unless `RUST_LOG` says otherwise).
fn spawn(exe: &Path, args: &[&std::ffi::OsStr], stdout: Stdio) -> anyhow::Result<Child> {
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::inherit());
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", CHILD_LOG_FILTER);
    }
    Ok(cmd.spawn()?)
}

/// Waits for the vehicles to exit; an early exit of the coordinator, the
/// overall deadline, or an interruption ends the wait with an error.
fn supervise(
    serve: &mut Child,
    vehicles: &mut Child,
    deadline: Instant,
    interrupted: &AtomicBool,
) -> anyhow::Result<ExitStatus> {
    loop {
        if let Some(status) = vehicles.try_wait()? {
            return Ok(status);
        }
        if let Some(status) = serve.try_wait()? {
            bail!("the coordinator exited early with {status}");
        }
        if interrupted.load(Ordering::SeqCst) {
            // The children got the terminal's SIGINT too; give the vehicles a moment.
            let until = Instant::now() + Duration::from_secs(5);
            while Instant::now() < until {
                if let Some(status) = vehicles.try_wait()? {
                    return Ok(status);
                }
                std::thread::sleep(POLL);
            }
            bail!("interrupted");
        }
        if Instant::now() > deadline {
            bail!("the vehicles did not finish in time");
        }
        std::thread::sleep(POLL);
    }
}

/// Stops `child` with SIGINT and waits for it; SIGKILL after [`STOP_TIMEOUT`].
/// Returns its exit status, `None` when it had to be killed.
fn stop(child: &mut Child, name: &str) -> Option<ExitStatus> {
    if let Ok(Some(status)) = child.try_wait() {
        return Some(status);
    }
    match i32::try_from(child.id()) {
        // SAFETY: kill(2) on the pid of our own child, which has not been reaped yet
        // (try_wait above returned None), so the pid cannot have been reused.
        Ok(pid) => unsafe {
            libc::kill(pid, libc::SIGINT);
        },
        Err(_) => tracing::warn!(name, "child pid out of range"),
    }
    let until = Instant::now() + STOP_TIMEOUT;
    while Instant::now() < until {
        match child.try_wait() {
            Ok(Some(status)) => return Some(status),
            Ok(None) => std::thread::sleep(POLL),
            Err(e) => {
                tracing::warn!(name, error = %e, "cannot wait for child");
                break;
            }
        }
    }
    tracing::warn!(name, "did not stop after SIGINT; killing it");
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// `YYYYMMDD-HHMMSS` in UTC (for default file names).
fn utc_stamp(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(UNIX_EPOCH), "19700101-000000");
        let t = UNIX_EPOCH + Duration::from_secs(1_709_210_096); // 2024-02-29 12:34:56
        assert_eq!(utc_stamp(t), "20240229-123456");
        let t = UNIX_EPOCH + Duration::from_secs(951_782_400); // 2000-02-29 00:00:00
        assert_eq!(utc_stamp(t), "20000229-000000");
    }
}

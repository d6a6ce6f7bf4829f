//! Command-line interface: one file per subcommand. The only place that uses `anyhow`.

use clap::{Parser, Subcommand};

mod controllers;
mod demo;
mod eval;
mod experiment;
mod faults;
mod plot;
mod plot_sweeps;
mod replay;
mod report;
mod serve;
mod traffic;
mod train;
mod train_traffic;
mod vehicles;
use std::process::ExitCode;

/// Crossway: real-time coordinator for automated vehicles at an unsignalized intersection.
#[derive(Debug, Parser)]
#[command(name = "crossway", version = crossway::build_info::VERSION, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands (each appears when it works).
#[derive(Debug, Subcommand)]
enum Command {
    /// Train a policy with PPO or MA-PPO.
    Train(Box<train::TrainArgs>),
    /// Evaluate controllers side by side on one evaluation set (the paper's Table IV).
    Eval(eval::EvalArgs),
    /// Draw a traced episode (top view, d, v, a), training curves or an experiment's figure (PNG).
    Plot(plot::PlotArgs),
    /// The whole product on this host: coordinator and simulated vehicles over DDS, then the report.
    Demo(demo::DemoArgs),
    /// The latency report of a recording (compute times, latency, fallbacks, episodes).
    Report(report::ReportArgs),
    /// Feed a recording's vehicle states through the coordinator again and compare the commands.
    Replay(replay::ReplayArgs),
    /// The coordinator node: decides every vehicle's acceleration over ROS 2 (DDS).
    Serve(serve::ServeArgs),
    /// The simulated vehicles node: runs scenario episodes over ROS 2 (DDS).
    Vehicles(vehicles::VehiclesArgs),
    /// Open traffic: controllers against a flow sweep (delay, throughput, capacity).
    Traffic(traffic::TrafficArgs),
    /// Grids of training runs: `noise-depth` is the paper's Fig. 9 (noise against depth).
    Experiment(experiment::ExperimentArgs),
}

/// Parses the command line, runs the subcommand, and maps errors to a non-zero exit code.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
    let result: anyhow::Result<()> = match cli.command {
        Command::Train(args) => train::run(*args),
        Command::Eval(args) => eval::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Report(args) => report::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Serve(args) => serve::run(args),
        Command::Vehicles(args) => vehicles::run(args),
        Command::Traffic(args) => traffic::run(args),
        Command::Experiment(args) => experiment::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

/// Logs to stderr; `RUST_LOG` overrides the default (`info`; DDS internals only their errors).
fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("info,rustdds=error,ros2_client=warn")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

//! Runs many open-traffic runs on worker threads (results in job order, independent of the
//! thread count) and the flow sweep's defaults and continuation rule.

use super::runner::{run_traffic, TrafficRun, TrajectoryWindow};
use super::trace::TrafficTraceWriter;
use super::TrafficEvalError;
use crate::control::{ControlError, Controller};
use crate::parallel::map_ordered;
use crate::scenario::traffic::TrafficConfig;
use std::path::PathBuf;

/// First flow of the default sweep (veh/h).
pub const SWEEP_FIRST_VPH: f64 = 300.0;
/// Step of the default sweep and of its continuation (veh/h).
pub const SWEEP_STEP_VPH: f64 = 300.0;
/// Last flow of the default sweep (veh/h); the sweep carries on beyond it until every
/// controller has passed its capacity.
pub const SWEEP_LAST_VPH: f64 = 4800.0;
/// Sane upper stop of the continuation (veh/h; *ours*): twice the default sweep's end, more
/// than four approach lanes can take in at the insertion rule's headway.
pub const SWEEP_CEILING_VPH: f64 = 9600.0;

/// The default sweep 300, 600, ..., 4800 veh/h.
pub fn default_flows() -> Vec<f64> {
    let n = ((SWEEP_LAST_VPH - SWEEP_FIRST_VPH) / SWEEP_STEP_VPH).round() as usize;
    (0..=n)
        .map(|k| SWEEP_FIRST_VPH + k as f64 * SWEEP_STEP_VPH)
        .collect()
}

/// The next flow of the continuation after `highest_vph`, or `None` at the ceiling.
pub fn next_flow(highest_vph: f64) -> Option<f64> {
    let next = highest_vph + SWEEP_STEP_VPH;
    (next <= SWEEP_CEILING_VPH + 1e-9).then_some(next)
}

/// One run to make.
#[derive(Debug, Clone)]
pub struct TrafficJob {
    /// Index of the controller (what the factory is asked to build).
    pub controller: usize,
    /// The run's settings.
    pub config: TrafficConfig,
    /// Write a trace of the run here.
    pub trace: Option<PathBuf>,
    /// Keep positions of these steps (for a time-space diagram).
    pub keep: Option<TrajectoryWindow>,
}

/// Builds a fresh controller for a job: the controller index and the run's settings (whose
/// demand a fixed-time signal times itself from).
pub type TrafficControllerFactory<'a> =
    dyn Fn(usize, &TrafficConfig) -> Result<Box<dyn Controller>, ControlError> + Sync + 'a;

/// Runs every job on up to `threads` workers (the crate's one fan-out,
/// [`crate::parallel::map_ordered`]); `done` is called with each run in job order
/// (progress). Results come back in job order; each run is deterministic, so only the
/// timing figures depend on the thread count.
pub fn run_jobs(
    jobs: &[TrafficJob],
    factory: &TrafficControllerFactory<'_>,
    threads: usize,
    done: &(dyn Fn(&TrafficRun) + Sync),
) -> Result<Vec<TrafficRun>, TrafficEvalError> {
    let mut runs = Vec::with_capacity(jobs.len());
    map_ordered(
        jobs,
        threads,
        || Ok(()),
        |_, job| run_job(job, factory),
        |_, run| {
            done(&run);
            runs.push(run);
            Ok(())
        },
    )?;
    Ok(runs)
}

fn run_job(
    job: &TrafficJob,
    factory: &TrafficControllerFactory<'_>,
) -> Result<TrafficRun, TrafficEvalError> {
    let mut controller = factory(job.controller, &job.config).map_err(TrafficEvalError::Build)?;
    let mut trace = match &job.trace {
        Some(path) => Some(TrafficTraceWriter::create(path)?),
        None => None,
    };
    let run = run_traffic(controller.as_mut(), job.config, trace.as_mut(), job.keep)?;
    if let Some(t) = trace.as_mut() {
        t.result(&super::TrafficFigures::of_run(&run))?;
    }
    Ok(run)
}

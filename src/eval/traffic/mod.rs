//! Open-traffic evaluation (docs/scenario.md "Open traffic"): one run = one controller at one flow
//! on [`crate::scenario::traffic::TrafficSim`]; its figures (arrivals, served, throughput,
//! delay, stops, queues, collisions, deadlocks, compute time); capacity over a flow sweep;
//! runs on worker threads; replayable traces. Used by `crossway traffic`.

pub mod figures;
pub mod runner;
pub mod sweep;
pub mod table;
pub mod trace;

pub use figures::{
    capacity_passed, capacity_vph, SceneSizeCompute, TrafficFigures, CAPACITY_DELAY_S,
};
pub use runner::{run_traffic, scene_of, TrafficRun, TrajectoryPoint, TrajectoryWindow};
pub use sweep::{default_flows, next_flow, run_jobs, TrafficControllerFactory, TrafficJob};
pub use table::{capacity_table, sweep_table};
pub use trace::{replay_trace, TrafficTraceLine, TrafficTraceWriter};

use crate::control::ControlError;

/// Why an open-traffic evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrafficEvalError {
    /// A controller could not be made.
    #[error("cannot make the controller: {0}")]
    Build(ControlError),
    /// Writing the trace failed.
    #[error(transparent)]
    Trace(#[from] crate::eval::TraceError),
}

#[cfg(test)]
mod tests;

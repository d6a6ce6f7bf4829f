//! The latency report, computed from a recording alone: compute time of the
//! policy and of VICS per cycle side by side (the paper's Table IV), cycle
//! latency, state age at decision, deadline misses, fallbacks, the safety
//! supervisor's interventions, rejected inputs and the episodes seen.
//!
//! - [`stats`]: mean, variance, p50, p99, max of a sample.
//! - [`decoded`]: a recording's messages decoded by type.
//! - [`latency`]: the report itself ([`LatencyReport`], serialised for `--json`).
//! - [`text`]: the report for a terminal.
//! - [`plot`]: its figures (latency distribution, compute time per cycle).
//! - [`served`]: open traffic's served vehicles and their delays, from the vehicle states.
//! - [`supervision`]: what the safety supervisor did (replaced commands, compute time).

pub mod decoded;
pub mod latency;
pub mod plot;
pub mod served;
pub mod stats;
pub mod supervision;
pub mod text;

use crate::record::read::Recording;

pub use decoded::Decoded;
pub use latency::LatencyReport;
pub use plot::plot_report;
pub use served::ServedVehicles;
pub use stats::{Stats, StatsRatio};
pub use supervision::Supervision;

/// Why a recording could not be reported on at all.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file could not be read.
    #[error("{0}")]
    Read(String),
    /// The file does not start with the MCAP magic bytes.
    #[error("{0} is not an MCAP recording (no MCAP magic at its start)")]
    NotMcap(String),
}

/// Reads the recording at `path` (a truncated one too), checking it is MCAP.
pub fn read_file(path: &std::path::Path) -> Result<Recording, ReportError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReportError::Read(format!("cannot read {}: {e}", path.display())))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReportError::NotMcap(path.display().to_string()));
    }
    crate::record::read::read_recording(&bytes)
        .map_err(|e| ReportError::Read(format!("{}: {e}", path.display())))
}

/// Reads the recording at `path` (a truncated one too) and computes its report.
pub fn report_file(path: &std::path::Path) -> Result<LatencyReport, ReportError> {
    let recording = read_file(path)?;
    Ok(LatencyReport::from_recording(
        &recording,
        &path.display().to_string(),
    ))
}

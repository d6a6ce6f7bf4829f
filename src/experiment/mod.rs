//! Experiments: grids of training runs with their evaluations, built on `learn` and `eval`
//! (nothing below them depends on this layer). Each experiment writes one directory: one
//! log and one result file per cell, a summary JSON, and it resumes where it stopped.
//!
//! - [`noise_depth`]: the paper's fourth experiment (Fig. 9), PPO and MA-PPO at several
//!   simulator noise levels `c1` and MA-PPO rollout depths `D`.

pub mod noise_depth;

/// Why an experiment could not run or its files could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A training run failed.
    #[error("cell {cell}: {source}")]
    Learn {
        /// The cell's name.
        cell: String,
        /// Cause.
        source: crate::learn::LearnError,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A file is not the JSON expected.
    #[error("{path}: {source}")]
    Json {
        /// File path.
        path: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A cell's files were made with other settings than the grid asks for.
    #[error("{path}: {reason}")]
    Mismatch {
        /// File path.
        path: String,
        /// What differs.
        reason: String,
    },
    /// The grid's settings are out of range.
    #[error("invalid grid: {0}")]
    Invalid(String),
}

/// Reads and parses a JSON file.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
) -> Result<T, ExperimentError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ExperimentError::Io {
        path: p.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ExperimentError::Json { path: p, source })
}

/// Writes `value` as pretty JSON, atomically (a temporary file renamed over the target), so
/// that an interrupted run never leaves a half-written result behind.
pub(crate) fn write_json<T: serde::Serialize>(
    path: &std::path::Path,
    value: &T,
) -> Result<(), ExperimentError> {
    let p = path.display().to_string();
    let text = serde_json::to_string_pretty(value).map_err(|source| ExperimentError::Json {
        path: p.clone(),
        source,
    })?;
    crate::control::policy::file::write_atomic(path, text.as_bytes())
        .map_err(|source| ExperimentError::Io { path: p, source })
}

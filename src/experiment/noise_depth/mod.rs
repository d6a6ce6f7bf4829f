//! The paper's fourth experiment (Section V, Fig. 9): the asymptotic performance of PPO and
//! MA-PPO trained at several simulator noise levels `c1`, MA-PPO with several model
//! rollout depths `D`, each group over several seeds, with a reduced training budget.
//!
//! The experiment directory holds `cells/NAME.{json,log.jsonl,ckpt.json,result.json}` for
//! every cell (policy, training log, checkpoint, result) and `summary.json`
//! ([`NoiseDepthSummary`]). A cell with a result file is not run again; a cell with only a
//! checkpoint continues from it. Cells run in-process one after another, or `jobs` at once.
//!
//! - [`grid`]: the settings and the cells;
//! - [`cell`]: one training run and its result;
//! - [`summary`]: the results grouped, spread over seeds.

pub mod cell;
pub mod grid;
pub mod summary;

pub use cell::{existing_result, run_cell, CellPaths, CellResult, RunSettings};
pub use grid::{c1_label, parse_c1, Budget, Cell, GridSpec};
pub use summary::{summarise, GroupSummary, NoiseDepthSummary, Spread};

use super::{write_json, ExperimentError};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

/// What [`run_grid`] reports as it goes.
#[derive(Debug, Clone, Copy)]
pub enum GridEvent<'a> {
    /// Before any cell runs: cells already done and cells to run.
    Planned {
        /// Cells with a result already.
        done: usize,
        /// Cells to run.
        pending: usize,
    },
    /// A running cell finished `iterations` more iterations (a resumed cell reports the
    /// ones its checkpoint holds first).
    Advanced {
        /// The cell.
        cell: &'a Cell,
        /// Iterations since the last report of this cell.
        iterations: u32,
    },
    /// A cell's result was written.
    Finished {
        /// Its result.
        result: &'a CellResult,
    },
}

/// The summary file of an experiment directory.
pub fn summary_path(dir: &Path) -> PathBuf {
    dir.join("summary.json")
}

/// The results of the cells of `grid` that `dir` holds, and the cells it does not.
fn split_done(
    dir: &Path,
    grid: &GridSpec,
) -> Result<(Vec<CellResult>, Vec<Cell>), ExperimentError> {
    let mut done = Vec::new();
    let mut pending = Vec::new();
    for cell in grid.cells() {
        match existing_result(&CellPaths::new(dir, &cell), &cell, &grid.budget)? {
            Some(r) => done.push(r),
            None => pending.push(cell),
        }
    }
    Ok((done, pending))
}

/// Writes `dir/summary.json` for `grid` from the cells `dir` holds, training nothing (a
/// grid stopped early, or run in parts with fewer noise levels or seeds).
pub fn summarise_dir(dir: &Path, grid: &GridSpec) -> Result<NoiseDepthSummary, ExperimentError> {
    grid.validate()?;
    let (done, _) = split_done(dir, grid)?;
    let summary = summarise(grid, &done);
    write_json(&summary_path(dir), &summary)?;
    Ok(summary)
}

/// Runs every cell of `grid` that `dir` does not hold a result for, `jobs` at once, and
/// writes `dir/summary.json` after each cell and at the end. Returns the summary.
pub fn run_grid(
    dir: &Path,
    grid: &GridSpec,
    settings: &RunSettings,
    jobs: usize,
    progress: &(dyn Fn(GridEvent<'_>) + Sync),
) -> Result<NoiseDepthSummary, ExperimentError> {
    grid.validate()?;
    std::fs::create_dir_all(dir).map_err(|source| ExperimentError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let (mut done, pending) = split_done(dir, grid)?;
    progress(GridEvent::Planned {
        done: done.len(),
        pending: pending.len(),
    });
    let summary_file = summary_path(dir);
    write_json(&summary_file, &summarise(grid, &done))?;
    let work = |_: &mut (), cell: &Cell| {
        let seen = AtomicU32::new(0);
        let on_iteration = |it: u32| {
            let before = seen.swap(it, Ordering::Relaxed);
            if it > before {
                progress(GridEvent::Advanced {
                    cell,
                    iterations: it - before,
                });
            }
        };
        run_cell(dir, cell, &grid.budget, settings, &on_iteration)
    };
    crate::parallel::map_ordered(
        &pending,
        jobs.max(1),
        || Ok(()),
        work,
        |_, result| {
            progress(GridEvent::Finished { result: &result });
            done.push(result);
            write_json(&summary_file, &summarise(grid, &done))
        },
    )?;
    let summary = summarise(grid, &done);
    write_json(&summary_file, &summary)?;
    Ok(summary)
}

#[cfg(test)]
mod tests;

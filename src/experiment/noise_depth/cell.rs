//! One cell of the grid: a training run in-process (`learn::Trainer`), resumed from its
//! checkpoint when one is there, and its result file, whose presence marks the cell done.

use super::super::{read_json, write_json, ExperimentError};
use super::grid::{Budget, Cell};
use crate::control::policy::EvalFigures;
use crate::learn::{TrainConfig, TrainOptions, Trainer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What one cell measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    /// The cell's name (file stem).
    pub name: String,
    /// Algorithm, depth, noise level and seed.
    pub cell: Cell,
    /// Mean of the training log's mean episode reward (stochastic policy) over the last
    /// `tail_iterations` iterations: the "asymptotic" reward of the paper's Fig. 9.
    pub final_mean_episode_reward: f64,
    /// Mean training success rate (stochastic policy) over the same iterations.
    pub final_training_success_rate: f64,
    /// Iterations the tail means are over.
    pub tail_iterations: u32,
    /// The final policy's mean action on the validation set, in the cell's world.
    pub validation: EvalFigures,
    /// Iterations done, real and virtual samples, training wall time (s).
    pub iterations: u32,
    /// Real environment steps.
    pub real_samples: u64,
    /// Virtual (model) steps.
    pub virtual_samples: u64,
    /// Training wall time (s), rollouts and updates (the trainer's own clock).
    pub wall_s: f64,
    /// The recorded training configuration.
    pub config: TrainConfig,
}

/// Where a cell's files go in the experiment directory.
#[derive(Debug, Clone)]
pub struct CellPaths {
    /// Policy file `cells/NAME.json` (log and checkpoint beside it, the trainer's names).
    pub policy: PathBuf,
    /// Result file `cells/NAME.result.json`.
    pub result: PathBuf,
}

impl CellPaths {
    /// The paths of `cell` under `dir`.
    pub fn new(dir: &Path, cell: &Cell) -> Self {
        let cells = dir.join("cells");
        let name = cell.name();
        Self {
            policy: cells.join(format!("{name}.json")),
            result: cells.join(format!("{name}.result.json")),
        }
    }

    /// The training log (`NAME.log.jsonl`).
    pub fn log(&self) -> PathBuf {
        self.policy.with_extension("log.jsonl")
    }

    /// The checkpoint (`NAME.ckpt.json`).
    pub fn checkpoint(&self) -> PathBuf {
        self.policy.with_extension("ckpt.json")
    }
}

/// How a cell runs besides its configuration.
#[derive(Debug, Clone)]
pub struct RunSettings {
    /// Threads of the trainer (its figures depend on it; recorded in the policy file).
    pub threads: usize,
    /// Command line recorded in the policy file.
    pub command: Vec<String>,
    /// Git revision recorded in the policy file (the binary's, `build_info`).
    pub git_rev: String,
    /// Whether the binary's code had uncommitted changes when built.
    pub git_dirty: bool,
}

/// The cell's earlier result, if it is done: `None` when there is no result file, an error
/// when the file was made with another configuration or noise level.
pub fn existing_result(
    paths: &CellPaths,
    cell: &Cell,
    budget: &Budget,
) -> Result<Option<CellResult>, ExperimentError> {
    if !paths.result.exists() {
        return Ok(None);
    }
    let r: CellResult = read_json(&paths.result)?;
    let want = cell.config(budget);
    let reason = if r.cell != *cell {
        Some(format!("made for {:?}, not {:?}", r.cell, cell))
    } else if r.config != want {
        Some("made with another budget; give another --dir or remove it".to_string())
    } else if r.tail_iterations != budget.tail_iterations {
        Some(format!(
            "its tail is {} iterations, the grid asks for {}",
            r.tail_iterations, budget.tail_iterations
        ))
    } else {
        None
    };
    match reason {
        Some(reason) => Err(ExperimentError::Mismatch {
            path: paths.result.display().to_string(),
            reason,
        }),
        None => Ok(Some(r)),
    }
}

/// Trains the cell (continuing from its checkpoint if an earlier run stopped), calling
/// `on_iteration(done)` after each iteration, and writes its result file.
pub fn run_cell(
    dir: &Path,
    cell: &Cell,
    budget: &Budget,
    settings: &RunSettings,
    on_iteration: &(dyn Fn(u32) + Sync),
) -> Result<CellResult, ExperimentError> {
    let paths = CellPaths::new(dir, cell);
    let name = cell.name();
    let learn = |source| ExperimentError::Learn {
        cell: name.clone(),
        source,
    };
    if let Some(parent) = paths.policy.parent() {
        std::fs::create_dir_all(parent).map_err(|source| ExperimentError::Io {
            path: parent.display().to_string(),
            source,
        })?;
    }
    let opts = TrainOptions {
        hp: cell.config(budget),
        world: cell.world(),
        threads: settings.threads,
        out: paths.policy.clone(),
        command: settings.command.clone(),
        git_rev: settings.git_rev.clone(),
        git_dirty: settings.git_dirty,
        checkpoint_every: 10,
        eval_every: 0,
    };
    let ckpt = paths.checkpoint();
    let mut trainer = if ckpt.exists() {
        Trainer::resume(opts, &ckpt, &[] as &[&str], false).map_err(learn)?
    } else {
        Trainer::new(opts).map_err(learn)?
    };
    if trainer.options().hp != cell.config(budget) {
        return Err(ExperimentError::Mismatch {
            path: ckpt.display().to_string(),
            reason: "the checkpoint was made with another budget; give another --dir".into(),
        });
    }
    on_iteration(trainer.iterations_done());
    trainer.run(|r| on_iteration(r.iteration)).map_err(learn)?;
    let file = trainer.policy_file();
    let validation = file
        .evaluation
        .clone()
        .ok_or_else(|| ExperimentError::Mismatch {
            path: paths.policy.display().to_string(),
            reason: "the trainer wrote no validation figures".into(),
        })?;
    let (reward, success) = tail_means(&paths.log(), budget.tail_iterations)?;
    let result = CellResult {
        name,
        cell: *cell,
        final_mean_episode_reward: reward,
        final_training_success_rate: success,
        tail_iterations: budget.tail_iterations,
        validation,
        iterations: file.provenance.iterations_done,
        real_samples: file.provenance.real_samples,
        virtual_samples: file.provenance.virtual_samples,
        wall_s: file.provenance.wall_s,
        config: trainer.options().hp.clone(),
    };
    write_json(&paths.result, &result)?;
    Ok(result)
}

/// The fields of a training-log line the tail means read.
#[derive(Deserialize)]
struct LogLine {
    mean_episode_reward: Option<f64>,
    success_rate: Option<f64>,
}

/// Means of the mean episode reward and the success rate over the last `tail` lines of a
/// training log (iterations in which no episode finished, logged as null, are skipped).
pub fn tail_means(log: &Path, tail: u32) -> Result<(f64, f64), ExperimentError> {
    let p = log.display().to_string();
    let text = std::fs::read_to_string(log).map_err(|source| ExperimentError::Io {
        path: p.clone(),
        source,
    })?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let start = lines.len().saturating_sub(tail as usize);
    let (mut rewards, mut successes) = (Vec::new(), Vec::new());
    for line in &lines[start..] {
        let l: LogLine = serde_json::from_str(line).map_err(|source| ExperimentError::Json {
            path: p.clone(),
            source,
        })?;
        rewards.extend(l.mean_episode_reward.filter(|x| x.is_finite()));
        successes.extend(l.success_rate.filter(|x| x.is_finite()));
    }
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    if rewards.is_empty() {
        return Err(ExperimentError::Mismatch {
            path: p,
            reason: format!("no episode finished in the last {tail} iterations"),
        });
    }
    Ok((mean(&rewards), mean(&successes)))
}

//! Evaluating a controller over an evaluation set: episodes spread over worker threads,
//! results gathered in episode order (so the figures do not depend on the thread count),
//! aggregated into the paper's Table IV figures.

use super::episode::{EpisodeResult, EpisodeRunner};
use super::faulty::FaultyLink;
use super::stats::ComputeStats;
use super::trace::TraceWriter;
use super::EvalError;
use crate::control::{ControlError, Controller};
use crate::scenario::{EpisodeSpec, Outcome, WorldParams};
use serde::{Deserialize, Serialize};

pub use super::sets::evaluation_set;

/// Makes a fresh controller for one worker thread.
pub type ControllerFactory<'a> = dyn Fn() -> Result<Box<dyn Controller>, ControlError> + Sync + 'a;

/// How to run an evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// World of the evaluation (noise `c1` in particular).
    pub params: WorldParams,
    /// Worker threads (at least 1).
    pub threads: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            params: WorldParams::default(),
            threads: 2,
        }
    }
}

/// The figures of one controller on one evaluation set (the paper's Table IV and more).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerReport {
    /// Controller name.
    pub controller: String,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes that ended in the good terminal.
    pub successes: usize,
    /// Episodes that ended in a collision.
    pub collisions: usize,
    /// Episodes cut at the step limit.
    pub timeouts: usize,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Mean episode length over the successful episodes (steps; `null` without successes).
    pub mean_episode_length: Option<f64>,
    /// Mean free-flow bound over the same successful episodes (steps).
    pub mean_free_flow_bound: Option<f64>,
    /// `mean_episode_length / mean_free_flow_bound`.
    pub length_over_bound: Option<f64>,
    /// Mean free-flow bound over all episodes (steps).
    pub mean_free_flow_bound_all: f64,
    /// Mean total reward over all episodes.
    pub mean_reward: f64,
    /// Per-step compute time of `decide` over all steps of all episodes (s).
    pub compute_s: ComputeStats,
    /// Steps (decisions) timed.
    pub steps: u64,
    /// Decisions that reported an exhausted solver budget.
    pub budget_exhausted_steps: u64,
    /// Noise gain of the world.
    pub noise_c1: f64,
    /// Seeds of the episodes that failed (collision or timeout), in episode order.
    pub failed_seeds: Vec<u64>,
}

impl ControllerReport {
    /// Aggregates episode results (in episode order) of the controller `name`.
    pub fn from_results(name: &str, params: &WorldParams, results: &[EpisodeResult]) -> Self {
        let count = |o: Outcome| results.iter().filter(|r| r.outcome == o).count();
        let successes: Vec<&EpisodeResult> = results
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .collect();
        let mean = |xs: &mut dyn Iterator<Item = f64>, n: usize| {
            (n > 0).then(|| xs.sum::<f64>() / n as f64)
        };
        let mean_len = mean(
            &mut successes.iter().map(|r| f64::from(r.length_steps)),
            successes.len(),
        );
        let mean_bound = mean(
            &mut successes.iter().map(|r| f64::from(r.free_flow_bound_steps)),
            successes.len(),
        );
        let mut compute: Vec<f64> = results
            .iter()
            .flat_map(|r| r.compute_s.iter().copied())
            .collect();
        let steps = compute.len() as u64;
        let n = results.len();
        Self {
            controller: name.to_string(),
            episodes: n,
            successes: successes.len(),
            collisions: count(Outcome::Collision),
            timeouts: count(Outcome::Timeout),
            success_rate: if n > 0 {
                successes.len() as f64 / n as f64
            } else {
                0.0
            },
            mean_episode_length: mean_len,
            mean_free_flow_bound: mean_bound,
            length_over_bound: match (mean_len, mean_bound) {
                (Some(l), Some(b)) if b > 0.0 => Some(l / b),
                _ => None,
            },
            mean_free_flow_bound_all: mean(
                &mut results.iter().map(|r| f64::from(r.free_flow_bound_steps)),
                n,
            )
            .unwrap_or(0.0),
            mean_reward: mean(&mut results.iter().map(|r| r.reward), n).unwrap_or(0.0),
            compute_s: ComputeStats::from_samples(&mut compute),
            steps,
            budget_exhausted_steps: results
                .iter()
                .map(|r| u64::from(r.budget_exhausted_steps))
                .sum(),
            noise_c1: params.noise_c1,
            failed_seeds: results
                .iter()
                .filter(|r| r.outcome != Outcome::Success)
                .map(|r| r.seed)
                .collect(),
        }
    }
}

/// Runs every episode of `specs` with one controller on the calling thread (controller
/// reset before each episode) and aggregates the figures. `progress` is called after each
/// episode.
pub fn evaluate_serial(
    controller: &mut dyn Controller,
    specs: &[EpisodeSpec],
    params: &WorldParams,
    mut trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<ControllerReport, EvalError> {
    let mut runner = EpisodeRunner::new(*params);
    let mut results = Vec::with_capacity(specs.len());
    for spec in specs {
        results.push(runner.run(controller, spec, trace.as_deref_mut())?);
        progress();
    }
    if let Some(w) = trace {
        w.flush()?;
    }
    Ok(ControllerReport::from_results(
        controller.name(),
        params,
        &results,
    ))
}

/// Runs every episode of `specs` on `options.threads` worker threads, each with its own
/// controller from `factory`, and returns the episode results in episode order: outcomes,
/// lengths, rewards and the trace are the same for any thread count (compute times are
/// wall clock). `progress` is called after each episode (from the calling thread). The
/// first error stops the evaluation.
pub fn evaluate_episodes(
    factory: &ControllerFactory<'_>,
    specs: &[EpisodeSpec],
    options: &EvalOptions,
    trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<EpisodeResult>, EvalError> {
    evaluate_episodes_on(factory, specs, options, None, trace, progress)
}

/// [`evaluate_episodes`], the vehicles' states passing through `link` when given (the
/// offline twin of a faulty radio link, [`super::faulty`]).
pub(crate) fn evaluate_episodes_on(
    factory: &ControllerFactory<'_>,
    specs: &[EpisodeSpec],
    options: &EvalOptions,
    link: Option<&FaultyLink>,
    mut trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<EpisodeResult>, EvalError> {
    let with_trace = trace.is_some();
    let mut results = Vec::with_capacity(specs.len());
    crate::parallel::map_ordered(
        specs,
        options.threads,
        || {
            let controller = factory().map_err(EvalError::Build)?;
            Ok((
                controller,
                EpisodeRunner::new(options.params).with_link(link.cloned()),
                TraceWriter::in_memory(),
            ))
        },
        |(controller, runner, buffer), spec| {
            runner
                .run(
                    controller.as_mut(),
                    spec,
                    with_trace.then_some(&mut *buffer),
                )
                .map(|res| (res, buffer.take_bytes()))
        },
        |_, (res, bytes)| {
            if let Some(w) = trace.as_deref_mut() {
                w.write_raw(&bytes)?;
            }
            results.push(res);
            progress();
            Ok(())
        },
    )?;
    if let Some(w) = trace {
        w.flush()?;
    }
    if results.len() != specs.len() {
        return Err(EvalError::Incomplete {
            done: results.len(),
            total: specs.len(),
        });
    }
    Ok(results)
}

/// Runs every episode of `specs` as [`evaluate_episodes`] does and aggregates the figures.
///
/// ```
/// use crossway::control::{cruise::Cruise, Controller};
/// use crossway::eval::{evaluate, evaluation_set, EvalOptions};
///
/// // The uncoordinated cruise controller on five episodes of the test set.
/// let specs = evaluation_set(crossway::eval::TEST_FIRST_SEED, 5);
/// let factory = || Ok(Box::new(Cruise) as Box<dyn Controller>);
/// let report = evaluate(&factory, &specs, &EvalOptions::default(), None, &|| {}).unwrap();
/// assert_eq!(report.episodes, 5);
/// assert_eq!(report.successes + report.collisions + report.timeouts, 5);
/// ```
pub fn evaluate(
    factory: &ControllerFactory<'_>,
    specs: &[EpisodeSpec],
    options: &EvalOptions,
    trace: Option<&mut TraceWriter>,
    progress: &(dyn Fn() + Sync),
) -> Result<ControllerReport, EvalError> {
    let name = factory().map_err(EvalError::Build)?.name().to_string();
    let results = evaluate_episodes(factory, specs, options, trace, progress)?;
    Ok(ControllerReport::from_results(
        &name,
        &options.params,
        &results,
    ))
}

//! The trainer's evaluation: the policy's mean action on the validation set
//! ([`crate::eval::sets`]), run by the project's one harness (`eval`, as `crossway eval`),
//! summarised as the figures written into the policy file and the training log.

use crate::control::policy::{EvalFigures, PolicyController};
use crate::control::Controller;
use crate::eval::{
    evaluate_episodes, validation_set, ControllerReport, EpisodeResult, EvalError, EvalOptions,
    VALIDATION_FIRST_SEED,
};
use crate::scenario::{Outcome, WorldParams};

/// Runs the validation set with `ctrl` over `threads` threads (the figures do not depend on
/// the thread count).
pub fn evaluate_on_validation_set(
    ctrl: &PolicyController,
    world: WorldParams,
    threads: usize,
) -> Result<EvalFigures, EvalError> {
    let factory = || Ok(Box::new(ctrl.clone()) as Box<dyn Controller>);
    let options = EvalOptions {
        params: world,
        threads,
    };
    let results = evaluate_episodes(&factory, &validation_set(), &options, None, &|| {})?;
    Ok(figures(&world, VALIDATION_FIRST_SEED, &results))
}

/// The policy file's figures of a run of the set starting at `first_seed` (episode results
/// in episode order).
pub fn figures(world: &WorldParams, first_seed: u64, results: &[EpisodeResult]) -> EvalFigures {
    let report = ControllerReport::from_results("policy", world, results);
    let n = results.len().max(1) as f64;
    let ratios: Vec<f64> = results
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .map(|r| f64::from(r.length_steps) / f64::from(r.free_flow_bound_steps.max(1)))
        .collect();
    EvalFigures {
        first_seed,
        episodes: results.len() as u32,
        success_rate: report.successes as f64 / n,
        collision_rate: report.collisions as f64 / n,
        timeout_rate: report.timeouts as f64 / n,
        mean_episode_length: report.mean_episode_length.unwrap_or(0.0),
        mean_length_ratio_free_flow: if ratios.is_empty() {
            0.0
        } else {
            ratios.iter().sum::<f64>() / ratios.len() as f64
        },
    }
}

//! Figures of a set policy through the project's harnesses: open-traffic runs
//! (`eval::traffic::run_traffic`, as `crossway traffic`) and the paper's episodes
//! (`eval::evaluate_episodes`, as `crossway eval`), bare or behind the supervisor.

use super::TrafficTrainError;
use crate::control::policy::set::{SetPolicy, SetPolicyController, TrafficFigures};
use crate::control::policy::EvalFigures;
use crate::control::supervisor::{Supervised, SupervisorConfig};
use crate::control::Controller;
use crate::eval::traffic::{run_traffic, TrafficFigures as RunFigures};
use crate::eval::{evaluate_episodes, EvalOptions};
use crate::scenario::traffic::{Demand, TrafficConfig};
use crate::scenario::{EpisodeSpec, WorldParams};

/// The policy's controller, bare or supervised.
pub fn controller(
    policy: &SetPolicy,
    world: &WorldParams,
    supervised: bool,
) -> Result<Box<dyn Controller>, TrafficTrainError> {
    let bare = Box::new(SetPolicyController::new(policy.clone()));
    Ok(if supervised {
        Box::new(Supervised::new(bare, SupervisorConfig::for_world(world))?)
    } else {
        bare
    })
}

/// One open-traffic run to make: bare or supervised, at a flow, on a seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrafficJob {
    /// Behind the supervisor.
    pub supervised: bool,
    /// Total flow (veh/h).
    pub flow_vph: f64,
    /// Run seed.
    pub seed: u64,
}

/// The open-traffic runs of `policy` for `jobs`, each with the given warm-up and window (s),
/// over `threads`; figures in job order.
pub fn traffic_runs(
    policy: &SetPolicy,
    world: &WorldParams,
    jobs: &[TrafficJob],
    warmup_s: f64,
    window_s: f64,
    threads: usize,
) -> Result<Vec<TrafficFigures>, TrafficTrainError> {
    let share = crate::parallel::share_len(jobs.len(), threads.max(1));
    let runs = crate::parallel::run_parts(jobs.chunks(share), |_, part| {
        part.iter()
            .map(|j| {
                traffic_run(
                    policy,
                    world,
                    j.supervised,
                    j.flow_vph,
                    j.seed,
                    warmup_s,
                    window_s,
                )
            })
            .collect::<Result<Vec<_>, _>>()
    });
    let mut all = Vec::with_capacity(jobs.len());
    for r in runs {
        all.extend(r?);
    }
    Ok(all)
}

/// One open-traffic run of the policy at `flow_vph` on `seed` with the given warm-up and
/// window (s); the usual drain.
pub fn traffic_run(
    policy: &SetPolicy,
    world: &WorldParams,
    supervised: bool,
    flow_vph: f64,
    seed: u64,
    warmup_s: f64,
    window_s: f64,
) -> Result<TrafficFigures, TrafficTrainError> {
    let mut ctrl = controller(policy, world, supervised)?;
    let mut config = TrafficConfig::new(Demand::new(flow_vph)?, seed);
    config.world = *world;
    config.warmup_s = warmup_s;
    config.window_s = window_s;
    let run = run_traffic(ctrl.as_mut(), config, None, None)?;
    let f = RunFigures::of_run(&run);
    Ok(TrafficFigures {
        controller: f.controller,
        flow_vph,
        seed,
        window_s,
        arrivals: f.arrivals as u64,
        served: f.served as u64,
        unserved: f.unserved as u64,
        collisions: f.collisions as u64,
        delay_mean_s: f.delay_mean_s.unwrap_or(f64::NAN),
        delay_p95_s: f.delay_p95_s.unwrap_or(f64::NAN),
        deadlock: f.deadlocks > 0,
    })
}

/// The paper's episodes `specs` with the policy (bare or supervised), over `threads`.
pub fn episodes(
    policy: &SetPolicy,
    world: &WorldParams,
    supervised: bool,
    specs: &[EpisodeSpec],
    first_seed: u64,
    threads: usize,
) -> Result<EvalFigures, TrafficTrainError> {
    let factory = || {
        controller(policy, world, supervised)
            .map_err(|e| crate::control::ControlError::Failed(e.to_string()))
    };
    let options = EvalOptions {
        params: *world,
        threads,
    };
    let results = evaluate_episodes(&factory, specs, &options, None, &|| {})?;
    Ok(crate::learn::evaluate::figures(world, first_seed, &results))
}

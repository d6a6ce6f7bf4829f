//! VICS, the MPC coordinator of Kamal et al. (2014) as Guan et al. re-implement it
//! (Section IV-B, eq. 6-7, Table III): every cycle, choose the accelerations of every
//! vehicle over a 2 s horizon minimising speed deviation, acceleration and the risk of
//! conflicting pairs near their conflict point; apply the first step; warm-start the next
//! solve with the shifted plan.
//!
//! Two variants share the problem code ([`problem`]):
//! - `vics-paper` ([`VicsConfig::paper`]): the paper's formulation exactly, solved with
//!   SLSQP ([`solver::slsqp`]), the paper's algorithm.
//! - `vics` ([`VicsConfig::fallback`]): the real-time fallback, with the documented changes
//!   listed in [`config`] (car following in shared lanes, risk over the overlap stretch, a
//!   first-come-first-served priority order with hard stretch exclusion, a terminal
//!   progress term), solved by our structure-aware augmented Lagrangian
//!   ([`solver::outer`]) around block projected Newton ([`solver::newton`]); [`compare`]
//!   checks it against SLSQP.
//!
//! The either-or safety conditions (wait until the other has left, or go) are decided from
//! the warm start and kept as commitments from cycle to cycle ([`problem::Commitments`]);
//! when a solve misses one, they are decided again from its solution and solved again.
//!
//! Both work for any set of vehicles on any of the twelve routes, keep per-vehicle warm
//! starts (plans and multipliers) keyed by [`SceneVehicle::key`], and stop within their
//! budget, measured on the controller's [`Clock`] (the wall clock unless the caller sets
//! another with [`Vics::set_clock`], e.g. a recorded clock in a replay; `vics` checks the clock before every Newton iteration and line-search
//! step; `vics-paper` runs SLSQP in chunks sized from its measured iteration time, since an
//! SLSQP iteration cannot be interrupted).

pub mod clock;
pub mod compare;
pub mod config;
pub mod order;
pub mod problem;
pub mod solver;

#[cfg(test)]
mod tests;

pub use config::{
    CarFollowing, CostWeights, PriorityRule, RiskDistance, SolverKind, StretchExclusion,
    VicsConfig, DEFAULT_BUDGET_MS,
};
pub use solver::{Solution, SolveSummary, Termination};

use super::clock::{Clock, WallClock};
use super::{ControlError, Controller, DecisionInfo, Scene, SceneVehicle};
use clock::Deadline;
use order::PriorityOrder;
use problem::{Commitments, Problem, RowId, StartState};
use solver::{Limits, Solver, WarmStart, FEASIBILITY_TOL};
use std::collections::HashMap;
use std::sync::Arc;

/// Share of the budget given to the solver.
const SOLVER_SHARE_OF_BUDGET: f64 = 0.9;

/// Most re-decisions of the either-or conditions within one cycle.
const MAX_BRANCH_PASSES: usize = 3;

/// The VICS controller (`vics` or `vics-paper`, by its configuration).
#[derive(Debug, Clone)]
pub struct Vics {
    config: VicsConfig,
    /// Shifted plan of each vehicle (T accelerations), by key.
    warm: HashMap<usize, Vec<f64>>,
    order: PriorityOrder,
    solver: Solver,
    start: Vec<StartState>,
    ranks: Vec<f64>,
    x: Vec<f64>,
    /// Multipliers of the last solve's rows, by row identity (their absolute step makes
    /// the shift of the receding horizon automatic).
    multipliers: HashMap<RowId, f64>,
    /// Penalty parameter at the end of the last solve.
    penalty: Option<f64>,
    /// Switching steps committed by the last cycle's problem.
    commitments: Commitments,
    mu: Vec<f64>,
    last: SolveSummary,
    /// The clock budgets are measured on (the wall clock unless set).
    clock: Arc<dyn Clock>,
}

impl Vics {
    /// A controller with these settings: `Vics::new(VicsConfig::fallback())` or
    /// `Vics::new(VicsConfig::paper())`.
    pub fn new(config: VicsConfig) -> Self {
        // Build the conflict and gap tables now rather than inside the first timed decision.
        let _ = crate::scenario::conflict(crate::scenario::Route::DR, crate::scenario::Route::DL);
        let _ = crate::scenario::lanes::follow_gap_m(
            crate::scenario::Route::DR,
            crate::scenario::Route::DL,
        );
        let clock = WallClock::shared();
        let mut solver = Solver::new(config.solver);
        if let Some(slsqp) = solver.slsqp_mut() {
            // Time one SLSQP iteration on the paper's eight-vehicle scene, so that even the
            // first solve can be sized to its budget.
            let spec = crate::scenario::EpisodeSpec::generate(0);
            let start: Vec<StartState> = spec
                .vehicles
                .iter()
                .map(|v| StartState {
                    key: v.slot,
                    route: v.route,
                    s_m: v.s,
                    speed_mps: v.v,
                })
                .collect();
            let ranks: Vec<f64> = (0..start.len()).map(|i| i as f64).collect();
            slsqp.calibrate(
                &Problem::build(&config, &start, &ranks, &[], 0),
                clock.as_ref(),
            );
        }
        Self {
            config,
            warm: HashMap::new(),
            order: PriorityOrder::new(
                config
                    .exclusion
                    .map_or(order::PriorityRule::BoxEntry, |e| e.priority),
            ),
            solver,
            start: Vec::new(),
            ranks: Vec::new(),
            x: Vec::new(),
            multipliers: HashMap::new(),
            penalty: None,
            commitments: Commitments::new(),
            mu: Vec::new(),
            last: SolveSummary::default(),
            clock,
        }
    }

    /// Measures every solve's budget on `clock` from now on instead of the wall clock
    /// (a coordinator replaying a recording gives its recorded clock). A clock that does
    /// not move while a solve runs never cuts it short: the solve then ends on its
    /// iteration limits, as an uncut solve does.
    pub fn set_clock(&mut self, clock: Arc<dyn Clock>) {
        self.clock = clock;
    }

    /// The clock budgets are measured on.
    pub fn clock(&self) -> &Arc<dyn Clock> {
        &self.clock
    }

    /// The settings.
    pub fn config(&self) -> &VicsConfig {
        &self.config
    }

    /// The plan of the last decision: `N * T` accelerations, vehicle-major, in the order
    /// of that scene's vehicles.
    pub fn last_plan(&self) -> &[f64] {
        &self.x
    }

    /// Sizes of the vehicle groups of the last block-Newton solve (diagnostics).
    pub fn last_groups(&self) -> Vec<usize> {
        self.solver.groups()
    }

    /// What the last solve did (objective, violation, iterations, why it stopped).
    pub fn last_solve(&self) -> SolveSummary {
        self.last
    }

    /// The problem the next `decide` would solve for `scene`, with its warm start (for
    /// tests and benchmarks); ranks new vehicles like `decide` does.
    pub fn problem_for(&mut self, scene: &Scene<'_>) -> (Problem, Vec<f64>) {
        self.prepare(scene);
        let warm = self.warm_start_for(scene.vehicles);
        let problem = Problem::build_committed(
            &self.config,
            &self.start,
            &self.ranks,
            &warm,
            scene.cycle,
            &self.commitments,
        );
        (problem, warm)
    }

    /// The warm start `decide` would use for `scene`: each vehicle's shifted plan, or zeros.
    pub fn warm_start_for(&self, vehicles: &[SceneVehicle]) -> Vec<f64> {
        let t_n = self.config.horizon_steps.max(1);
        let mut x = vec![0.0; vehicles.len() * t_n];
        for (i, v) in vehicles.iter().enumerate() {
            if let Some(plan) = self.warm.get(&v.key) {
                if plan.len() == t_n {
                    x[i * t_n..(i + 1) * t_n].copy_from_slice(plan);
                }
            }
        }
        x
    }

    fn prepare(&mut self, scene: &Scene<'_>) {
        self.start.clear();
        self.start.extend(scene.vehicles.iter().map(|v| StartState {
            key: v.key,
            route: v.route,
            s_m: v.s_m,
            speed_mps: v.speed_mps,
        }));
        if self.config.exclusion.is_some() {
            self.order
                .ranks(scene.vehicles, scene.cycle, &mut self.ranks);
        } else {
            self.ranks.clear();
            self.ranks
                .extend((0..scene.vehicles.len()).map(|i| i as f64));
        }
    }

    /// Solves `problem` from the plan `x` with the configured solver within the budget,
    /// starting from the multipliers and penalty kept from the last solve (looked up by row
    /// identity), and keeps the solution's for the next.
    pub fn solve(&mut self, problem: &Problem, x: Vec<f64>, deadline: &Deadline<'_>) -> Solution {
        self.mu.clear();
        self.mu.extend(problem.row_ids.iter().map(|id| {
            // Rows new at the end of the horizon start from the same row one step earlier.
            let earlier = RowId {
                step: id.step.saturating_sub(1),
                ..*id
            };
            self.multipliers
                .get(id)
                .or_else(|| self.multipliers.get(&earlier))
                .copied()
                .unwrap_or(0.0)
        }));
        let warm = WarmStart {
            multipliers: &self.mu,
            penalty: self.penalty,
        };
        let limits = Limits {
            tolerance: self.config.tolerance,
            max_iterations: self.config.max_iterations,
        };
        let solution = self.solver.solve(problem, x, warm, limits, deadline);
        if let Some(rho) = solution.penalty {
            self.penalty = Some(rho);
            self.multipliers.clear();
            for (id, &m) in problem.row_ids.iter().zip(&solution.multipliers) {
                if m > 0.0 {
                    self.multipliers.insert(*id, m);
                }
            }
        }
        solution
    }
}

impl Controller for Vics {
    fn name(&self) -> &str {
        self.config.name
    }

    fn reset(&mut self) {
        self.warm.clear();
        self.order.clear();
        self.multipliers.clear();
        self.penalty = None;
        self.commitments.clear();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        crate::control::following::check_command_slots(scene, accel_mps2)?;
        self.warm
            .retain(|key, _| scene.vehicles.iter().any(|v| v.key == *key));
        if scene.vehicles.is_empty() {
            return Ok(DecisionInfo::default());
        }
        // The solver gets 90% of the budget: the rest covers the iteration under way when
        // the clock runs out, the final choice of plan and the bookkeeping below.
        let clock = Arc::clone(&self.clock);
        let deadline = Deadline::after_ms(
            clock.as_ref(),
            SOLVER_SHARE_OF_BUDGET * self.config.budget_ms,
        );
        let fresh = scene
            .vehicles
            .iter()
            .any(|v| !self.warm.contains_key(&v.key));
        let (mut problem, warm) = self.problem_for(scene);
        let mut solution = self.solve(&problem, warm, &deadline);
        // The either-or conditions were decided from the warm start. When it was not a
        // real plan (a vehicle without one got a constant-speed warm start), or when the
        // solution misses a condition (a vehicle with priority cannot keep a commitment
        // made earlier, e.g. because a condition of its own came later), decide them again
        // from the solution and solve again, while the decisions change and time is left.
        for pass in 0..MAX_BRANCH_PASSES {
            let revise = (fresh && pass == 0) || solution.max_violation > FEASIBILITY_TOL;
            if !revise || solution.budget_exhausted() || self.config.exclusion.is_none() {
                break;
            }
            let rebuilt = Problem::build_committed(
                &self.config,
                &self.start,
                &self.ranks,
                &solution.x,
                scene.cycle,
                &problem.commitments,
            );
            if rebuilt.rows == problem.rows {
                break;
            }
            problem = rebuilt;
            let before = solution.iterations;
            solution = self.solve(&problem, solution.x, &deadline);
            solution.iterations += before;
        }
        self.commitments = std::mem::take(&mut problem.commitments);
        let t_n = problem.horizon;
        let x = std::mem::take(&mut solution.x);
        for (i, v) in scene.vehicles.iter().enumerate() {
            let plan = &x[i * t_n..(i + 1) * t_n];
            accel_mps2[i] = if plan[0].is_finite() { plan[0] } else { -5.0 };
            // Receding horizon: the next warm start is this plan shifted by one step, its
            // last acceleration repeated.
            let warm = self.warm.entry(v.key).or_default();
            warm.clear();
            warm.extend_from_slice(&plan[1..]);
            warm.push(plan[t_n - 1]);
        }
        self.x = x;
        self.last = solution.summary();
        tracing::trace!(
            controller = self.config.name,
            iterations = solution.iterations,
            objective = solution.objective,
            violation = solution.max_violation,
            termination = ?solution.termination,
            "vics solve"
        );
        Ok(DecisionInfo {
            budget_exhausted: solution.budget_exhausted(),
            iterations: solution.iterations,
        })
    }
}

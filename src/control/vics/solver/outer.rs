//! The augmented-Lagrangian outer loop shared by our solvers.
//!
//! For rows `g_k(x) <= 0` with multipliers `mu_k >= 0` and penalty `rho`, an
//! [`InnerSolver`] minimises
//! `L(x) = f(x) + sum_k (max(0, mu_k + rho g_k)^2 - mu_k^2) / (2 rho)` on the acceleration
//! box to the round's tolerance; then `mu_k <- max(0, mu_k + rho g_k)`, and `rho` grows
//! tenfold when the progress measure did not fall to a quarter. The inner solver offers its
//! iterates to a [`BestIterate`]; at the end the last iterate and the best one, each
//! clamped by the prior model (as the vehicles would drive it), are judged and the better
//! one is returned. What differs between the solvers (starting penalty, limits, the
//! progress measure, the stopping test, the inner tolerance schedule) is an
//! [`OuterSettings`].

use super::best::{better, BestIterate};
use super::{judge, Limits, Solution, Termination, WarmStart, FEASIBILITY_TOL};
use crate::control::vics::clock::Deadline;
use crate::control::vics::problem::{Prediction, Problem};

/// One round's augmented Lagrangian, as the outer loop hands it to the inner solver.
#[derive(Debug, Clone, Copy)]
pub struct Subproblem<'a> {
    /// Round (0 first).
    pub round: usize,
    /// Multipliers, one per row of the problem.
    pub mu: &'a [f64],
    /// Penalty.
    pub rho: f64,
    /// This round's inner tolerance (see [`InnerTolerance`]).
    pub tolerance: f64,
    /// The solve's final tolerance ([`Limits::tolerance`]).
    pub final_tolerance: f64,
    /// Inner iterations left for this round.
    pub max_iterations: u32,
}

/// Why an inner minimisation stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InnerStop {
    /// Its tolerance was met (or no further decrease was possible).
    Converged,
    /// It ran out of iterations (or sweeps).
    IterationLimit,
    /// The deadline struck.
    Deadline,
}

/// What an inner minimisation did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InnerResult {
    /// Iterations used.
    pub iterations: u32,
    /// Why it stopped.
    pub stop: InnerStop,
}

/// A minimiser of the augmented Lagrangian on the acceleration box.
pub trait InnerSolver {
    /// Readies the solver for a solve from `x` (which it may project into the box) and
    /// offers `best` whatever starting point it wants judged.
    fn begin(&mut self, problem: &Problem, x: &mut [f64], best: &mut BestIterate);

    /// Minimises the augmented Lagrangian of `sub` from `x`, in place, offering its
    /// iterates to `best`; stops at the deadline.
    fn minimize(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        sub: &Subproblem<'_>,
        best: &mut BestIterate,
        deadline: &Deadline<'_>,
    ) -> InnerResult;
}

/// What the penalty schedule compares from round to round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMeasure {
    /// The largest row violation.
    Violation,
    /// The largest complementarity residual `|min(-g_k, mu_k / rho)|`.
    Complementarity,
}

/// The inner tolerance of each round: the first, then a tenth of the last, down to the
/// floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InnerTolerance {
    /// Multiples of the final tolerance: `cold` times it without warm multipliers, `warm`
    /// times it with (a warm start begins tight, so that a loose first round does not spoil
    /// the multipliers); the floor is the final tolerance.
    Relative {
        /// Factor of the first round from cold multipliers.
        cold: f64,
        /// Factor of the first round from warm multipliers.
        warm: f64,
    },
    /// Fixed values, whatever the final tolerance.
    Absolute {
        /// First round's tolerance.
        first: f64,
        /// Floor.
        last: f64,
    },
}

/// The constants of one solver's outer loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OuterSettings {
    /// Penalty of a cold start, and the lowest a warm start begins with.
    pub rho_start: f64,
    /// Highest penalty a warm start begins with.
    pub rho_warm_max: f64,
    /// Highest penalty.
    pub rho_max: f64,
    /// Most outer rounds.
    pub max_rounds: usize,
    /// Violation (m or m/s) at which the rows count as satisfied.
    pub target_violation: f64,
    /// What the penalty schedule watches.
    pub progress: ProgressMeasure,
    /// Converged only when the inner problem was also solved to the final tolerance.
    pub converged_needs_inner: bool,
    /// Stop when the violation is acceptable (within [`FEASIBILITY_TOL`]) and fell by less
    /// than a tenth in a round: a row left a little infeasible by noise (a commitment a
    /// vehicle at full speed misses by a centimetre) cannot be fixed by more rounds.
    pub stop_when_stalled: bool,
    /// The inner tolerance schedule.
    pub inner_tolerance: InnerTolerance,
    /// A last iterate within the target violation is returned as it is; otherwise the
    /// better of the last and the best iterate.
    pub keep_converged_last: bool,
}

impl OuterSettings {
    /// The L-BFGS solver's constants.
    pub const LBFGS: OuterSettings = OuterSettings {
        rho_start: 1000.0,
        rho_warm_max: 1e7,
        rho_max: 1e7,
        max_rounds: 12,
        target_violation: 1e-3,
        progress: ProgressMeasure::Complementarity,
        converged_needs_inner: true,
        stop_when_stalled: false,
        inner_tolerance: InnerTolerance::Relative {
            cold: 1e3,
            warm: 10.0,
        },
        keep_converged_last: false,
    };

    /// The block-Newton solver's constants (the fallback's). The penalty stops at 1e6:
    /// beyond it, rows left a little infeasible by noise make the inner problem too stiff
    /// for the line search at the kinks of `max(0, .)^2`. The inner tolerance is the
    /// largest move of an acceleration (m/s^2) in a sweep.
    pub const BLOCK_NEWTON: OuterSettings = OuterSettings {
        rho_start: 1e4,
        rho_warm_max: 1e5,
        rho_max: 1e6,
        max_rounds: 12,
        target_violation: 1e-4,
        progress: ProgressMeasure::Violation,
        converged_needs_inner: false,
        stop_when_stalled: true,
        inner_tolerance: InnerTolerance::Absolute {
            first: 1e-2,
            last: 1e-4,
        },
        keep_converged_last: true,
    };
}

/// Factor by which the penalty grows.
const RHO_GROWTH: f64 = 10.0;
/// The penalty grows when the progress measure did not fall below this share of the last.
const SUFFICIENT_PROGRESS: f64 = 0.25;
/// Factor by which the inner tolerance shrinks from round to round.
const TOLERANCE_SHRINK: f64 = 0.1;

/// The outer loop with its inner solver and buffers (kept between solves).
#[derive(Debug, Clone)]
pub struct AugmentedLagrangian<S> {
    inner: S,
    settings: OuterSettings,
    mu: Vec<f64>,
    pred: Prediction,
    best: BestIterate,
}

impl<S: InnerSolver> AugmentedLagrangian<S> {
    /// The loop around `inner` with `settings`.
    pub fn new(inner: S, settings: OuterSettings) -> Self {
        Self {
            inner,
            settings,
            mu: Vec::new(),
            pred: Prediction::default(),
            best: BestIterate::default(),
        }
    }

    /// The inner solver (for its diagnostics).
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// Solves `problem` from `x` and `warm` within `limits` and `deadline`.
    pub fn solve(
        &mut self,
        problem: &Problem,
        mut x: Vec<f64>,
        warm: WarmStart<'_>,
        limits: Limits,
        deadline: &Deadline<'_>,
    ) -> Solution {
        let set = self.settings;
        let Limits {
            tolerance,
            max_iterations,
        } = limits;
        self.mu.clear();
        self.mu.extend((0..problem.rows.len()).map(|k| {
            warm.multipliers
                .get(k)
                .copied()
                .filter(|m| m.is_finite())
                .unwrap_or(0.0)
                .max(0.0)
        }));
        let mut rho = warm
            .penalty
            .filter(|r| r.is_finite() && *r > 0.0)
            .unwrap_or(set.rho_start)
            .clamp(set.rho_start, set.rho_warm_max);
        let (mut inner_tol, floor) = match set.inner_tolerance {
            InnerTolerance::Relative { cold, warm: w } => {
                let warm_mu = self.mu.iter().any(|&m| m > 0.0);
                let first = tolerance * if warm_mu { w } else { cold };
                (first.max(tolerance), tolerance)
            }
            InnerTolerance::Absolute { first, last } => (first, last),
        };
        let len = problem.start.len() * (problem.horizon + 1);
        self.pred.s_m.resize(len, 0.0);
        self.pred.v_mps.resize(len, 0.0);
        self.best.reset(&x);
        self.inner.begin(problem, &mut x, &mut self.best);
        let mut iterations = 0u32;
        let mut termination = Termination::IterationLimit;
        let mut prev_violation = f64::INFINITY;
        let mut prev_progress = f64::INFINITY;
        for round in 0..set.max_rounds {
            let sub = Subproblem {
                round,
                mu: &self.mu,
                rho,
                tolerance: inner_tol,
                final_tolerance: tolerance,
                max_iterations: max_iterations.saturating_sub(iterations),
            };
            let res = self
                .inner
                .minimize(problem, &mut x, &sub, &mut self.best, deadline);
            iterations += res.iterations;
            let inner_done = res.stop == InnerStop::Converged && inner_tol <= tolerance;
            if res.stop == InnerStop::Deadline {
                termination = Termination::Deadline;
                break;
            }
            if problem.rows.is_empty() {
                termination = if res.stop == InnerStop::Converged {
                    Termination::Converged
                } else {
                    Termination::IterationLimit
                };
                break;
            }
            // Multiplier update and progress measures at the inner solution.
            problem.predict(&x, &mut self.pred);
            let mut violation = 0.0f64;
            let mut complementarity = 0.0f64;
            for (row, mu) in problem.rows.iter().zip(self.mu.iter_mut()) {
                let g = problem.row(row, &self.pred).value;
                violation = violation.max(g);
                complementarity = complementarity.max((-g).min(*mu / rho).abs());
                *mu = (*mu + rho * g).max(0.0);
            }
            let converged =
                violation <= set.target_violation && (inner_done || !set.converged_needs_inner);
            let stalled = set.stop_when_stalled
                && violation <= FEASIBILITY_TOL
                && violation > 0.9 * prev_violation;
            if converged {
                termination = Termination::Converged;
                break;
            }
            if stalled {
                termination = Termination::Stalled;
                break;
            }
            if iterations >= max_iterations {
                termination = Termination::IterationLimit;
                break;
            }
            let progress = match set.progress {
                ProgressMeasure::Violation => violation,
                ProgressMeasure::Complementarity => complementarity,
            };
            if progress > SUFFICIENT_PROGRESS * prev_progress {
                rho = (rho * RHO_GROWTH).min(set.rho_max);
            }
            prev_progress = progress;
            prev_violation = violation;
            inner_tol = (inner_tol * TOLERANCE_SHRINK).max(floor);
        }
        let (objective, max_violation) = self.choose(problem, &mut x);
        Solution {
            x,
            multipliers: self.mu.clone(),
            penalty: Some(rho),
            termination,
            iterations,
            objective,
            max_violation,
        }
    }

    /// The last iterate `x` against the best one seen, each clamped by the prior model and
    /// judged as the vehicles would drive it; leaves the chosen one in `x` and returns its
    /// cost and violation.
    fn choose(&mut self, problem: &Problem, x: &mut [f64]) -> (f64, f64) {
        problem.clamp_to_prior(x);
        problem.predict(x, &mut self.pred);
        let (f, v) = judge(problem, &self.pred, x);
        if !self.best.found()
            || (self.settings.keep_converged_last && v <= self.settings.target_violation)
        {
            return (f, v);
        }
        let best = &mut self.best.x;
        problem.clamp_to_prior(best);
        problem.predict(best, &mut self.pred);
        let (fb, vb) = judge(problem, &self.pred, best);
        if better(fb, vb, (f, v)) {
            x.copy_from_slice(best);
            (fb, vb)
        } else {
            (f, v)
        }
    }
}

//! The solvers of the MPC problem behind one call, [`Solver::solve`], which returns a
//! [`Solution`]: the plan, the multipliers of the rows, the penalty and why it stopped.
//!
//! - [`outer`]: the one augmented-Lagrangian outer loop (multiplier update, penalty
//!   schedule, inner tolerance schedule, stopping rule) around a pluggable
//!   [`outer::InnerSolver`] that minimises the augmented Lagrangian on the acceleration box;
//!   each solver keeps its constants as an [`outer::OuterSettings`].
//! - [`best`]: the best-iterate rule both inner solvers feed and the final choice uses.
//! - Inner solvers: [`newton`] (block-coordinate projected Newton, the fallback's) and
//!   [`lbfgs_inner`] (projected L-BFGS, [`lbfgs`], the first version's, kept for the
//!   ablation benchmark).
//! - [`slsqp`]: the paper's algorithm, SLSQP, which handles the rows itself.

pub mod best;
pub mod cholesky;
pub mod lbfgs;
pub mod lbfgs_inner;
pub mod newton;
pub mod outer;
pub mod slsqp;

use super::clock::Deadline;
use super::config::SolverKind;
use super::problem::{Prediction, Problem};
use lbfgs_inner::LbfgsInner;
use newton::BlockNewton;
use outer::{AugmentedLagrangian, OuterSettings};
use slsqp::SlsqpSolver;

/// A point counts as feasible when no row exceeds this (m or m/s): far inside the 0.3 m
/// margins of the stretches and the 1 m standstill gap.
pub const FEASIBILITY_TOL: f64 = 0.02;

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Termination {
    /// The stopping test of the solver was met (rows within the target violation and,
    /// where the solver asks for it, the inner problem solved to the final tolerance;
    /// SLSQP: its own convergence test).
    #[default]
    Converged,
    /// The iteration (or evaluation, or outer round) limit was reached first.
    IterationLimit,
    /// The deadline ended the solve: the best iterate seen was returned.
    Deadline,
    /// The violation is acceptable (within [`FEASIBILITY_TOL`]) but no longer falls, or
    /// SLSQP gave up (e.g. its line search failed).
    Stalled,
}

/// The warm start of a solve besides the plan: multipliers (one per row of the problem;
/// missing, negative or non-finite entries count as 0) and the penalty of the last solve.
#[derive(Debug, Clone, Copy, Default)]
pub struct WarmStart<'a> {
    /// Multipliers, in the order of `problem.rows`.
    pub multipliers: &'a [f64],
    /// Penalty parameter (`None`: the solver's starting value).
    pub penalty: Option<f64>,
}

/// Limits of a solve besides the deadline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Final tolerance: per-acceleration projected gradient (m/s^2) of our solvers, SciPy's
    /// absolute `ftol` for SLSQP.
    pub tolerance: f64,
    /// Most inner iterations over all rounds (SLSQP: objective evaluations).
    pub max_iterations: u32,
}

/// What a solve returns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Solution {
    /// The plan, `N * T` accelerations, vehicle-major (clamped by the prior model for our
    /// solvers, so that the speed rows hold exactly).
    pub x: Vec<f64>,
    /// Multipliers of the rows at the end (same order as `problem.rows`; empty for SLSQP,
    /// whose multipliers the crate does not expose).
    pub multipliers: Vec<f64>,
    /// Penalty parameter at the end (`None` for SLSQP).
    pub penalty: Option<f64>,
    /// Why it stopped.
    pub termination: Termination,
    /// Inner iterations over all rounds (SLSQP: objective evaluations).
    pub iterations: u32,
    /// Cost of `x` (the paper's objective plus the progress term).
    pub objective: f64,
    /// Largest row violation at `x` (0 when feasible; m or m/s).
    pub max_violation: f64,
}

/// The figures of a [`Solution`] without its vectors (kept by the controller for
/// diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveSummary {
    /// Why it stopped.
    pub termination: Termination,
    /// Inner iterations (SLSQP: evaluations).
    pub iterations: u32,
    /// Cost of the plan.
    pub objective: f64,
    /// Largest row violation of the plan.
    pub max_violation: f64,
}

impl Solution {
    /// The deadline ended the solve.
    pub fn budget_exhausted(&self) -> bool {
        self.termination == Termination::Deadline
    }

    /// Its figures without the vectors.
    pub fn summary(&self) -> SolveSummary {
        SolveSummary {
            termination: self.termination,
            iterations: self.iterations,
            objective: self.objective,
            max_violation: self.max_violation,
        }
    }
}

/// One of the three solvers, with the buffers it keeps between solves.
#[derive(Debug, Clone)]
pub enum Solver {
    /// Augmented Lagrangian around projected L-BFGS.
    AugLagLbfgs(AugmentedLagrangian<LbfgsInner>),
    /// Augmented Lagrangian around block projected Newton (the fallback's).
    BlockNewton(AugmentedLagrangian<BlockNewton>),
    /// SLSQP (the paper's).
    Slsqp(SlsqpSolver),
}

impl Solver {
    /// The solver of `kind` with its own constants.
    pub fn new(kind: SolverKind) -> Self {
        match kind {
            SolverKind::AugLagLbfgs => Self::AugLagLbfgs(AugmentedLagrangian::new(
                LbfgsInner::default(),
                OuterSettings::LBFGS,
            )),
            SolverKind::BlockNewton => Self::BlockNewton(AugmentedLagrangian::new(
                BlockNewton::default(),
                OuterSettings::BLOCK_NEWTON,
            )),
            SolverKind::Slsqp => Self::Slsqp(SlsqpSolver::default()),
        }
    }

    /// Solves `problem` from the plan `x` (`N * T` accelerations; taken, returned in the
    /// solution) and `warm` within `limits` and `deadline`.
    pub fn solve(
        &mut self,
        problem: &Problem,
        x: Vec<f64>,
        warm: WarmStart<'_>,
        limits: Limits,
        deadline: &Deadline<'_>,
    ) -> Solution {
        match self {
            Self::AugLagLbfgs(s) => s.solve(problem, x, warm, limits, deadline),
            Self::BlockNewton(s) => s.solve(problem, x, warm, limits, deadline),
            Self::Slsqp(s) => s.solve(problem, x, limits, deadline),
        }
    }

    /// Sizes of the vehicle groups of the last block-Newton solve (empty for the others).
    pub fn groups(&self) -> Vec<usize> {
        match self {
            Self::BlockNewton(s) => s.inner().groups().iter().map(Vec::len).collect(),
            _ => Vec::new(),
        }
    }

    /// The SLSQP solver, to calibrate its time model (`None` for the others).
    pub fn slsqp_mut(&mut self) -> Option<&mut SlsqpSolver> {
        match self {
            Self::Slsqp(s) => Some(s),
            _ => None,
        }
    }
}

/// Cost and largest row violation (>= 0) at `pred`, the prediction of `x`.
pub fn judge(problem: &Problem, pred: &Prediction, x: &[f64]) -> (f64, f64) {
    let f = problem.cost(x, pred, None);
    let v = problem
        .rows
        .iter()
        .map(|r| problem.row(r, pred).value)
        .fold(0.0, f64::max);
    (f, v)
}

//! Our solver against SLSQP on the same problem from the same warm start: the evidence that
//! `vics`'s solver reaches the optimum the paper's algorithm would (used by a test and by
//! `benches/vics.rs`, which reports the gap over closed-loop states).

use super::clock::Deadline;
use super::config::SolverKind;
use super::problem::Problem;
use super::solver::{Limits, Solver, WarmStart};
use crate::control::clock::WallClock;

/// Both solvers' results on one problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverComparison {
    /// Cost at our solver's point.
    pub ours: f64,
    /// Cost at SLSQP's point.
    pub slsqp: f64,
    /// Largest row value at our point (m or m/s; <= 0 feasible).
    pub ours_violation: f64,
    /// Largest row value at SLSQP's point.
    pub slsqp_violation: f64,
    /// Our solver's inner iterations.
    pub ours_iterations: u32,
    /// SLSQP's function evaluations.
    pub slsqp_evaluations: u32,
}

impl SolverComparison {
    /// `(ours - slsqp) / max(1, |slsqp|)`: positive when ours is worse.
    pub fn relative_gap(&self) -> f64 {
        (self.ours - self.slsqp) / self.slsqp.abs().max(1.0)
    }
}

/// Solves `problem` from `warm` with our solver `solver` (`tolerance`, `max_iterations`,
/// cold multipliers, no deadline) and with SLSQP run to convergence (`ftol` 1e-9
/// absolute, at most 2000 evaluations, no deadline).
pub fn compare_with_slsqp(
    problem: &Problem,
    warm: &[f64],
    solver: SolverKind,
    tolerance: f64,
    max_iterations: u32,
) -> SolverComparison {
    // An hour: no deadline in practice, on the wall clock SLSQP's time model needs.
    let wall = WallClock::new();
    let unbounded = Deadline::after_ms(&wall, 3_600_000.0);
    let ours = Solver::new(solver).solve(
        problem,
        warm.to_vec(),
        WarmStart::default(),
        Limits {
            tolerance,
            max_iterations,
        },
        &unbounded,
    );
    let sqp = Solver::new(SolverKind::Slsqp).solve(
        problem,
        warm.to_vec(),
        WarmStart::default(),
        Limits {
            tolerance: 1e-9,
            max_iterations: 2000,
        },
        &unbounded,
    );
    SolverComparison {
        ours: ours.objective,
        slsqp: sqp.objective,
        ours_violation: ours.max_violation,
        slsqp_violation: sqp.max_violation,
        ours_iterations: ours.iterations,
        slsqp_evaluations: sqp.iterations,
    }
}

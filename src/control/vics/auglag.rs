//! Our solver of the MPC problem: an augmented Lagrangian on the constraint rows (speed
//! limits, car following, stretch exclusion) around the projected L-BFGS on the
//! acceleration box. It keeps the best feasible iterate seen (every row within
//! [`FEASIBILITY_TOL`]), which is what it returns when the deadline strikes.
//!
//! For rows `g_k(x) <= 0` with multipliers `mu_k >= 0` and penalty `rho`:
//! `L(x) = f(x) + sum_k (max(0, mu_k + rho g_k)^2 - mu_k^2) / (2 rho)`, minimised on the box;
//! then `mu_k <- max(0, mu_k + rho g_k)`, and `rho` grows tenfold when the violation did not
//! fall to a quarter.

use super::clock::Deadline;
use super::lbfgs::{BoxObjective, BoxSettings, BoxStop, Lbfgs};
use super::problem::{Problem, Scratch};
use crate::scenario::params::ACCEL_MAX_MPS2;

/// A point counts as feasible when no row exceeds this (m or m/s): far inside the 0.3 m
/// margins of the stretches and the 1 m standstill gap.
pub const FEASIBILITY_TOL: f64 = 0.02;
/// Violation (m or m/s) at which the outer loop counts as converged.
const TARGET_VIOLATION: f64 = 1e-3;
const RHO_START: f64 = 1000.0;

/// Fills `mu` with one multiplier per constraint row from a warm start: missing or
/// non-finite entries become 0 and negative ones are raised to 0 (the rows are
/// inequalities, whose multipliers are never negative). Shared by both AL solvers.
pub(super) fn warm_multipliers(initial_mu: &[f64], rows: usize, mu: &mut Vec<f64>) {
    mu.clear();
    mu.extend((0..rows).map(|k| {
        initial_mu
            .get(k)
            .copied()
            .filter(|m| m.is_finite())
            .unwrap_or(0.0)
            .max(0.0)
    }));
}
const RHO_MAX: f64 = 1e7;
const MAX_OUTER: usize = 12;
const LBFGS_MEMORY: usize = 8;

/// What one solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveOutcome {
    /// Inner iterations over all outer rounds.
    pub iterations: u32,
    /// The deadline ended the solve.
    pub budget_exhausted: bool,
    /// Cost of the returned point (the paper's objective plus the progress term).
    pub objective: f64,
    /// Largest row violation at the returned point (0 when feasible; m or m/s).
    pub max_violation: f64,
}

/// Buffers kept between solves.
#[derive(Debug, Clone)]
pub struct AugLag {
    lbfgs: Lbfgs,
    scratch: Scratch,
    mu: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    best_x: Vec<f64>,
    grad: Vec<f64>,
    rho: f64,
}

impl Default for AugLag {
    fn default() -> Self {
        Self {
            lbfgs: Lbfgs::new(LBFGS_MEMORY),
            scratch: Scratch::default(),
            mu: Vec::new(),
            lb: Vec::new(),
            ub: Vec::new(),
            best_x: Vec::new(),
            grad: Vec::new(),
            rho: RHO_START,
        }
    }
}

/// Best iterate so far: feasible ones by cost, otherwise the least infeasible.
#[derive(Debug, Clone, Copy)]
struct Best {
    found: bool,
    f: f64,
    violation: f64,
}

impl Best {
    fn better(&self, f: f64, violation: f64) -> bool {
        if !f.is_finite() || !violation.is_finite() {
            return false;
        }
        if !self.found {
            return true;
        }
        let feasible = violation <= FEASIBILITY_TOL;
        let best_feasible = self.violation <= FEASIBILITY_TOL;
        match (feasible, best_feasible) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => f < self.f,
            (false, false) => violation < self.violation,
        }
    }
}

struct Lagrangian<'a> {
    problem: &'a Problem,
    mu: &'a [f64],
    rho: f64,
    scratch: &'a mut Scratch,
    last_f: f64,
    last_violation: f64,
    best: &'a mut Best,
    best_x: &'a mut [f64],
}

impl BoxObjective for Lagrangian<'_> {
    fn eval(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        let p = self.problem;
        let sc = &mut *self.scratch;
        p.predict(x, &mut sc.pred);
        grad.iter_mut().for_each(|g| *g = 0.0);
        sc.gs.iter_mut().for_each(|g| *g = 0.0);
        sc.gv.iter_mut().for_each(|g| *g = 0.0);
        let f = p.cost(x, &sc.pred, Some((&mut *grad, &mut sc.gs, &mut sc.gv)));
        let mut penalty = 0.0;
        let mut violation = 0.0f64;
        let inv = 1.0 / (2.0 * self.rho);
        for (row, &mu) in p.rows.iter().zip(self.mu) {
            let rv = p.row(row, &sc.pred);
            violation = violation.max(rv.value);
            let shifted = mu + self.rho * rv.value;
            if shifted > 0.0 {
                penalty += (shifted * shifted - mu * mu) * inv;
                for q in &rv.partials[..rv.len] {
                    let idx = p.at(q.i, q.t);
                    sc.gs[idx] += shifted * q.ds;
                    sc.gv[idx] += shifted * q.dv;
                }
            } else {
                penalty -= mu * mu * inv;
            }
        }
        p.backprop(&sc.gs, &sc.gv, grad);
        self.last_f = f;
        self.last_violation = violation;
        f + penalty
    }

    fn accepted(&mut self, x: &[f64]) {
        if self.best.better(self.last_f, self.last_violation) {
            *self.best = Best {
                found: true,
                f: self.last_f,
                violation: self.last_violation,
            };
            self.best_x.copy_from_slice(x);
        }
    }
}

impl AugLag {
    /// Cost and largest row violation (>= 0) of `x`.
    fn judge(&mut self, problem: &Problem, x: &[f64]) -> (f64, f64) {
        problem.predict(x, &mut self.scratch.pred);
        let f = problem.cost(x, &self.scratch.pred, None);
        let v = problem
            .rows
            .iter()
            .map(|r| problem.row(r, &self.scratch.pred).value)
            .fold(0.0, f64::max);
        (f, v)
    }

    /// Multipliers of the rows after the last solve (same order as `problem.rows`).
    pub fn multipliers(&self) -> &[f64] {
        &self.mu
    }

    /// Penalty parameter at the end of the last solve.
    pub fn penalty(&self) -> f64 {
        self.rho
    }

    /// Solves `problem` from `x` (the warm start), writing the best iterate into `x`.
    /// `initial_mu` warm-starts the multipliers (missing or negative entries: 0) and
    /// `initial_rho` the penalty (a warm start begins with a tight inner tolerance, so
    /// that a loose first round does not spoil the multipliers);
    /// `tolerance` is the final projected-gradient tolerance; `max_iterations` bounds the
    /// inner iterations over all rounds.
    pub fn solve(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        initial_mu: &[f64],
        initial_rho: Option<f64>,
        tolerance: f64,
        max_iterations: u32,
        deadline: &Deadline<'_>,
    ) -> SolveOutcome {
        let n = problem.dim();
        problem.prepare(&mut self.scratch);
        warm_multipliers(initial_mu, problem.rows.len(), &mut self.mu);
        self.lb.clear();
        self.lb.resize(n, -ACCEL_MAX_MPS2);
        self.ub.clear();
        self.ub.resize(n, ACCEL_MAX_MPS2);
        self.best_x.clear();
        self.best_x.extend_from_slice(x);
        self.grad.resize(n, 0.0);
        let mut best = Best {
            found: false,
            f: f64::INFINITY,
            violation: f64::INFINITY,
        };
        let warm = self.mu.iter().any(|&m| m > 0.0);
        let mut rho = initial_rho
            .filter(|r| r.is_finite() && *r > 0.0)
            .unwrap_or(RHO_START)
            .clamp(RHO_START, RHO_MAX);
        let mut omega = if warm {
            tolerance * 10.0
        } else {
            tolerance * 1e3
        }
        .max(tolerance);
        let mut prev_comp = f64::INFINITY;
        let mut iterations = 0u32;
        let mut exhausted = false;
        for _ in 0..MAX_OUTER {
            let settings = BoxSettings {
                pg_tol: omega,
                f_tol: 1e-12,
                max_iterations: max_iterations.saturating_sub(iterations),
            };
            let mut lag = Lagrangian {
                problem,
                mu: &self.mu,
                rho,
                scratch: &mut self.scratch,
                last_f: f64::NAN,
                last_violation: f64::NAN,
                best: &mut best,
                best_x: &mut self.best_x,
            };
            let res = self
                .lbfgs
                .minimize(&mut lag, x, &self.lb, &self.ub, settings, deadline);
            iterations += res.iterations;
            if res.stop == BoxStop::Deadline {
                exhausted = true;
                break;
            }
            if problem.rows.is_empty() {
                break;
            }
            // Multiplier update and progress measure at the inner solution.
            problem.predict(x, &mut self.scratch.pred);
            let mut violation = 0.0f64;
            let mut comp = 0.0f64;
            for (row, mu) in problem.rows.iter().zip(self.mu.iter_mut()) {
                let g = problem.row(row, &self.scratch.pred).value;
                violation = violation.max(g);
                comp = comp.max((-g).min(*mu / rho).abs());
                *mu = (*mu + rho * g).max(0.0);
            }
            let inner_done = res.stop == BoxStop::Converged && omega <= tolerance;
            if violation <= TARGET_VIOLATION && inner_done {
                break;
            }
            if iterations >= max_iterations {
                break;
            }
            if comp > 0.25 * prev_comp {
                rho = (rho * 10.0).min(RHO_MAX);
            }
            prev_comp = comp;
            omega = (omega * 0.1).max(tolerance);
        }
        self.rho = rho;
        // Candidates: the last iterate and the best one seen (feasible ones by cost, which
        // favours points that buy cost with a little violation). Each is judged as the
        // vehicles would drive it, clamped by the prior model, so that the speed limits
        // hold exactly: the feasible one (within FEASIBILITY_TOL) of lower cost wins.
        problem.clamp_to_prior(x);
        let (mut objective, mut max_violation) = self.judge(problem, x);
        if best.found {
            problem.clamp_to_prior(&mut self.best_x);
            let (f, v) = self.judge(problem, &self.best_x.clone());
            let last_ok = max_violation <= FEASIBILITY_TOL;
            let best_ok = v <= FEASIBILITY_TOL;
            let take_best = match (best_ok, last_ok) {
                (true, false) => true,
                (false, true) => false,
                (true, true) => f < objective,
                (false, false) => v < max_violation,
            };
            if take_best {
                x.copy_from_slice(&self.best_x);
                (objective, max_violation) = (f, v);
            }
        }
        SolveOutcome {
            iterations,
            budget_exhausted: exhausted,
            objective,
            max_violation,
        }
    }
}

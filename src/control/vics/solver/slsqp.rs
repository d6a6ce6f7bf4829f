//! The paper's solver: SLSQP (crate `slsqp` 1.0.2, NLopt's port of Kraft's code, the
//! algorithm SciPy's `minimize(method="SLSQP")` wraps) on the same problem, one scalar
//! constraint per row with its analytic gradient.
//!
//! The crate has no iteration callback and cannot be interrupted inside an iteration, so
//! the wall-clock budget is kept by running it in chunks of at most `k` function
//! evaluations. NLopt checks the evaluation limit before each least-squares step, so a
//! chunk of `k` evaluations performs at most `k - 1` iterations; their time is dominated by
//! the least-squares subproblem, which grows like `n^2 (n + m)` for `n` variables and `m`
//! rows. The time per iteration per unit of `n^2 (n + m)` is calibrated when the solver is
//! made and updated by every chunk; a chunk is sized to end before the deadline, and no
//! chunk is started that is expected to overrun it. Each chunk restarts from the best
//! point of the last (NLopt keeps the best feasible point it has seen).

use super::{Limits, Solution, Termination};
use crate::control::clock::Clock;
use crate::control::vics::clock::Deadline;
use crate::control::vics::problem::{Prediction, Problem, Scratch};
use crate::scenario::params::ACCEL_MAX_MPS2;
use std::cell::{Cell, RefCell};

/// Persistent state: the measured time per iteration.
#[derive(Debug, Clone, Default)]
pub struct SlsqpSolver {
    /// Seconds per iteration per unit of `n^2 (n + m)`.
    iteration_s_per_unit: Option<f64>,
}

/// Size of a problem for the time model: `n^2 (n + m)`.
fn work_units(problem: &Problem) -> f64 {
    let n = problem.dim() as f64;
    (n * n * (n + problem.rows.len() as f64)).max(1.0)
}

/// Prediction of the last point any callback saw (SLSQP evaluates every row at one x).
struct Cached {
    x: Vec<f64>,
    pred: Prediction,
    valid: bool,
}

impl Cached {
    fn ensure(&mut self, problem: &Problem, x: &[f64]) {
        if !self.valid || self.x.as_slice() != x {
            self.x.clear();
            self.x.extend_from_slice(x);
            problem.predict(x, &mut self.pred);
            self.valid = true;
        }
    }
}

impl SlsqpSolver {
    /// Measures the time per iteration on `problem` (two evaluations: one iteration) on
    /// `clock`, so that the first real solve can be sized.
    pub fn calibrate(&mut self, problem: &Problem, clock: &dyn Clock) {
        let x = vec![0.0; problem.dim()];
        let far = Deadline::after_ms(clock, 60_000.0);
        self.iteration_s_per_unit = None;
        let limits = Limits {
            tolerance: 0.0,
            max_iterations: 2,
        };
        self.run_chunks(problem, x, limits, &far, Some(2));
    }

    /// Solves `problem` from `x` with SLSQP; `limits.tolerance` is SciPy's `ftol` (absolute
    /// change of the objective), `limits.max_iterations` bounds the objective evaluations.
    pub fn solve(
        &mut self,
        problem: &Problem,
        x: Vec<f64>,
        limits: Limits,
        deadline: &Deadline<'_>,
    ) -> Solution {
        self.run_chunks(problem, x, limits, deadline, None)
    }

    fn run_chunks(
        &mut self,
        problem: &Problem,
        mut x: Vec<f64>,
        limits: Limits,
        deadline: &Deadline<'_>,
        forced_chunk: Option<u32>,
    ) -> Solution {
        let Limits {
            tolerance,
            max_iterations: max_evaluations,
        } = limits;
        let n = problem.dim();
        let bounds = vec![(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2); n];
        for v in x.iter_mut() {
            *v = v.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2);
        }
        let mut scratch = Scratch::default();
        problem.prepare(&mut scratch);
        let cache = RefCell::new(Cached {
            x: Vec::with_capacity(n),
            pred: scratch.pred.clone(),
            valid: false,
        });
        let scratch = RefCell::new(scratch);
        let evals = Cell::new(0u32);
        let objective = |xx: &[f64], grad: Option<&mut [f64]>, _: &mut ()| -> f64 {
            evals.set(evals.get() + 1);
            match scratch.try_borrow_mut() {
                Ok(mut sc) => problem.objective(xx, grad, &mut sc),
                Err(_) => problem.objective(xx, grad, &mut Scratch::default()),
            }
        };
        let row_fns: Vec<Box<dyn slsqp::Func<()> + '_>> = problem
            .rows
            .iter()
            .map(|row| {
                let cache = &cache;
                Box::new(
                    move |xx: &[f64], grad: Option<&mut [f64]>, _: &mut ()| -> f64 {
                        let eval = |c: &Cached, grad: Option<&mut [f64]>| {
                            let rv = problem.row(row, &c.pred);
                            if let Some(g) = grad {
                                problem.row_gradient(&rv, g);
                            }
                            rv.value
                        };
                        match cache.try_borrow_mut() {
                            Ok(mut c) => {
                                c.ensure(problem, xx);
                                eval(&c, grad)
                            }
                            Err(_) => {
                                let mut c = Cached {
                                    x: Vec::new(),
                                    pred: Prediction::default(),
                                    valid: false,
                                };
                                let mut sc = Scratch::default();
                                problem.prepare(&mut sc);
                                c.pred = sc.pred;
                                c.ensure(problem, xx);
                                eval(&c, grad)
                            }
                        }
                    },
                ) as Box<dyn slsqp::Func<()> + '_>
            })
            .collect();
        let cons: Vec<&dyn slsqp::Func<()>> = row_fns.iter().map(|f| f.as_ref()).collect();
        let units = work_units(problem);
        let mut termination = Termination::IterationLimit;
        loop {
            let used = evals.get();
            if used >= max_evaluations {
                termination = Termination::IterationLimit;
                break;
            }
            let remaining = deadline.remaining_s();
            // Iterations that fit in 70% of the time left (the rest covers the spread of
            // iteration times); a chunk of k evaluations makes k - 1 iterations.
            let chunk = match (forced_chunk, self.iteration_s_per_unit) {
                (Some(k), _) => k,
                // (`as` saturates; a clock that stood still gives an unbounded chunk.)
                (None, Some(per)) => {
                    (((0.7 * remaining) / (per * units)).floor() as u32).saturating_add(1)
                }
                // Never calibrated: one iteration.
                (None, None) => 2,
            };
            let chunk = chunk.min(max_evaluations - used);
            if chunk < 2 || remaining <= 0.0 {
                termination = Termination::Deadline;
                break;
            }
            let t0_s = deadline.elapsed_s();
            let before = evals.get();
            let stop = slsqp::StopTols {
                ftol_abs: tolerance,
                ..slsqp::StopTols::default()
            };
            let result = slsqp::minimize(
                objective,
                &x,
                &bounds,
                &cons,
                (),
                chunk as usize,
                Some(stop),
            );
            let iterations = evals.get().saturating_sub(before).saturating_sub(1);
            if iterations > 0 {
                let per = (deadline.elapsed_s() - t0_s) / iterations as f64 / units;
                // A slowly decaying maximum: slower iterations count at once.
                self.iteration_s_per_unit = Some(match self.iteration_s_per_unit {
                    Some(old) => per.max(0.98 * old),
                    None => per,
                });
            }
            let (more, xr) = match result {
                Ok((slsqp::SuccessStatus::MaxEvalReached, xr, _)) => (true, xr),
                Ok((_, xr, _)) => {
                    termination = Termination::Converged;
                    (false, xr)
                }
                Err((_, xr, _)) => {
                    termination = Termination::Stalled;
                    (false, xr)
                }
            };
            if xr.len() == n && xr.iter().all(|v| v.is_finite()) {
                x.copy_from_slice(&xr);
            }
            if !more {
                break;
            }
        }
        let mut sc = Scratch::default();
        let objective_value = problem.objective(&x, None, &mut sc);
        let max_violation = problem
            .rows
            .iter()
            .map(|r| problem.row(r, &sc.pred).value)
            .fold(0.0, f64::max);
        Solution {
            x,
            multipliers: Vec::new(),
            penalty: None,
            termination,
            iterations: evals.get(),
            objective: objective_value,
            max_violation,
        }
    }
}

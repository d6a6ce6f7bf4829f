//! The first inner solver: projected L-BFGS ([`super::lbfgs`]) on the augmented
//! Lagrangian of the constraint rows (speed limits, car following, stretch exclusion) on
//! the acceleration box. Every accepted L-BFGS iterate is offered to the best-iterate rule.
//! Kept beside block Newton for the ablation benchmark (`SolverKind::AugLagLbfgs`).

use super::best::BestIterate;
use super::lbfgs::{BoxObjective, BoxSettings, BoxStop, Lbfgs};
use super::outer::{InnerResult, InnerSolver, InnerStop, Subproblem};
use crate::control::vics::clock::Deadline;
use crate::control::vics::problem::{Problem, Scratch};
use crate::scenario::params::ACCEL_MAX_MPS2;

/// Correction pairs L-BFGS keeps.
const LBFGS_MEMORY: usize = 8;
/// An accepted step that lowers the Lagrangian by less than this share ends the round.
const F_TOL: f64 = 1e-12;

/// Buffers kept between solves.
#[derive(Debug, Clone)]
pub struct LbfgsInner {
    lbfgs: Lbfgs,
    scratch: Scratch,
    lb: Vec<f64>,
    ub: Vec<f64>,
}

impl Default for LbfgsInner {
    fn default() -> Self {
        Self {
            lbfgs: Lbfgs::new(LBFGS_MEMORY),
            scratch: Scratch::default(),
            lb: Vec::new(),
            ub: Vec::new(),
        }
    }
}

/// The augmented Lagrangian of one round as a function on the box.
struct Lagrangian<'a> {
    problem: &'a Problem,
    mu: &'a [f64],
    rho: f64,
    scratch: &'a mut Scratch,
    last_f: f64,
    last_violation: f64,
    best: &'a mut BestIterate,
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
        self.best.offer(self.last_f, self.last_violation, x);
    }
}

impl InnerSolver for LbfgsInner {
    fn begin(&mut self, problem: &Problem, _x: &mut [f64], _best: &mut BestIterate) {
        let n = problem.dim();
        problem.prepare(&mut self.scratch);
        self.lb.clear();
        self.lb.resize(n, -ACCEL_MAX_MPS2);
        self.ub.clear();
        self.ub.resize(n, ACCEL_MAX_MPS2);
    }

    fn minimize(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        sub: &Subproblem<'_>,
        best: &mut BestIterate,
        deadline: &Deadline<'_>,
    ) -> InnerResult {
        let settings = BoxSettings {
            pg_tol: sub.tolerance,
            f_tol: F_TOL,
            max_iterations: sub.max_iterations,
        };
        let mut lag = Lagrangian {
            problem,
            mu: sub.mu,
            rho: sub.rho,
            scratch: &mut self.scratch,
            last_f: f64::NAN,
            last_violation: f64::NAN,
            best,
        };
        let res = self
            .lbfgs
            .minimize(&mut lag, x, &self.lb, &self.ub, settings, deadline);
        InnerResult {
            iterations: res.iterations,
            stop: match res.stop {
                BoxStop::Converged => InnerStop::Converged,
                BoxStop::Iterations => InnerStop::IterationLimit,
                BoxStop::Deadline => InnerStop::Deadline,
            },
        }
    }
}

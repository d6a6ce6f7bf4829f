//! Projected L-BFGS for smooth functions on a box `lb <= x <= ub`: the inner solver of the
//! augmented Lagrangian. Variables at a bound whose gradient pushes outward are held fixed;
//! the others move along the two-loop L-BFGS direction, projected back into the box, with an
//! Armijo backtracking search along the projection arc. The clock is checked before every
//! function evaluation, so a solve stops within one evaluation of its deadline.

use crate::control::vics::clock::Deadline;

/// A function minimised on the box.
pub trait BoxObjective {
    /// Value at `x`; writes the gradient into `grad`.
    fn eval(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
    /// Called with every accepted iterate (the point of the last `eval`).
    fn accepted(&mut self, _x: &[f64]) {}
}

/// Why an inner solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxStop {
    /// Projected gradient below tolerance, or no further decrease possible.
    Converged,
    /// Iteration limit.
    Iterations,
    /// Wall-clock deadline.
    Deadline,
}

/// Outcome of one inner solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxResult {
    /// Objective at the returned point.
    pub f: f64,
    /// Iterations (accepted steps).
    pub iterations: u32,
    /// Why it stopped.
    pub stop: BoxStop,
}

/// Memory and buffers of the solver (kept between solves to avoid allocation).
#[derive(Debug, Clone, Default)]
pub struct Lbfgs {
    memory: usize,
    s: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    head: usize,
    stored: usize,
    g: Vec<f64>,
    g_new: Vec<f64>,
    d: Vec<f64>,
    x_new: Vec<f64>,
    free: Vec<bool>,
}

/// Stopping settings of one inner solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSettings {
    /// Stop when the largest component of the projected gradient step is below this.
    pub pg_tol: f64,
    /// Stop when an accepted step lowers `f` by less than `f_tol * max(1, |f|)`.
    pub f_tol: f64,
    /// Most iterations.
    pub max_iterations: u32,
}

const ARMIJO_C1: f64 = 1e-4;
const MAX_BACKTRACKS: usize = 30;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Lbfgs {
    /// A solver keeping the last `memory` correction pairs.
    pub fn new(memory: usize) -> Self {
        Self {
            memory: memory.max(1),
            ..Self::default()
        }
    }

    fn resize(&mut self, n: usize) {
        if self.g.len() != n || self.s.len() != self.memory {
            self.s = vec![vec![0.0; n]; self.memory];
            self.y = vec![vec![0.0; n]; self.memory];
            self.rho = vec![0.0; self.memory];
            self.alpha = vec![0.0; self.memory];
            self.g = vec![0.0; n];
            self.g_new = vec![0.0; n];
            self.d = vec![0.0; n];
            self.x_new = vec![0.0; n];
            self.free = vec![true; n];
        }
        self.head = 0;
        self.stored = 0;
    }

    /// Two-loop recursion on the free variables: `d = -H g`.
    fn direction(&mut self) {
        let n = self.g.len();
        for k in 0..n {
            self.d[k] = if self.free[k] { -self.g[k] } else { 0.0 };
        }
        let m = self.memory;
        for c in 0..self.stored {
            let idx = (self.head + m - 1 - c) % m;
            let a = self.rho[idx] * dot(&self.s[idx], &self.d);
            self.alpha[idx] = a;
            for k in 0..n {
                self.d[k] -= a * self.y[idx][k];
            }
        }
        if self.stored > 0 {
            let idx = (self.head + m - 1) % m;
            let yy = dot(&self.y[idx], &self.y[idx]);
            if yy > 0.0 {
                let gamma = 1.0 / (self.rho[idx] * yy);
                self.d.iter_mut().for_each(|v| *v *= gamma);
            }
        }
        for c in (0..self.stored).rev() {
            let idx = (self.head + m - 1 - c) % m;
            let b = self.rho[idx] * dot(&self.y[idx], &self.d);
            let a = self.alpha[idx];
            for k in 0..n {
                self.d[k] += (a - b) * self.s[idx][k];
            }
        }
        for k in 0..n {
            if !self.free[k] {
                self.d[k] = 0.0;
            }
        }
    }

    /// Minimises `obj` over the box from `x` (projected into the box first); `x` holds the
    /// result.
    pub fn minimize<O: BoxObjective>(
        &mut self,
        obj: &mut O,
        x: &mut [f64],
        lb: &[f64],
        ub: &[f64],
        settings: BoxSettings,
        deadline: &Deadline<'_>,
    ) -> BoxResult {
        let n = x.len();
        self.resize(n);
        for k in 0..n {
            x[k] = x[k].clamp(lb[k], ub[k]);
        }
        if deadline.expired() {
            return BoxResult {
                f: f64::NAN,
                iterations: 0,
                stop: BoxStop::Deadline,
            };
        }
        let mut f = obj.eval(x, &mut self.g);
        obj.accepted(x);
        let mut iterations = 0;
        loop {
            let mut pg = 0.0f64;
            for k in 0..n {
                let step = (x[k] - self.g[k]).clamp(lb[k], ub[k]) - x[k];
                pg = pg.max(step.abs());
                self.free[k] =
                    !((x[k] <= lb[k] && self.g[k] > 0.0) || (x[k] >= ub[k] && self.g[k] < 0.0));
            }
            if pg <= settings.pg_tol {
                return BoxResult {
                    f,
                    iterations,
                    stop: BoxStop::Converged,
                };
            }
            if iterations >= settings.max_iterations {
                return BoxResult {
                    f,
                    iterations,
                    stop: BoxStop::Iterations,
                };
            }
            self.direction();
            let slope = dot(&self.g, &self.d);
            if slope >= 0.0 || !slope.is_finite() {
                // Not a descent direction: forget the memory, take the projected gradient.
                self.stored = 0;
                self.direction();
            }
            // The first step of a fresh memory is scaled to move at most one unit.
            let mut step = if self.stored == 0 {
                let dmax = self.d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if dmax > 1.0 {
                    1.0 / dmax
                } else {
                    1.0
                }
            } else {
                1.0
            };
            let mut accepted = false;
            let mut f_new = f;
            for _ in 0..MAX_BACKTRACKS {
                if deadline.expired() {
                    return BoxResult {
                        f,
                        iterations,
                        stop: BoxStop::Deadline,
                    };
                }
                for k in 0..n {
                    self.x_new[k] = (x[k] + step * self.d[k]).clamp(lb[k], ub[k]);
                }
                let mut decrease = 0.0;
                for k in 0..n {
                    decrease += self.g[k] * (self.x_new[k] - x[k]);
                }
                f_new = obj.eval(&self.x_new, &mut self.g_new);
                if f_new.is_finite() && f_new <= f + ARMIJO_C1 * decrease {
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            if !accepted {
                if self.stored > 0 {
                    // Retry from the projected gradient with an empty memory.
                    self.stored = 0;
                    continue;
                }
                return BoxResult {
                    f,
                    iterations,
                    stop: BoxStop::Converged,
                };
            }
            iterations += 1;
            obj.accepted(&self.x_new);
            // Correction pair.
            let m = self.memory;
            let idx = self.head;
            let mut sy = 0.0;
            for k in 0..n {
                let sk = self.x_new[k] - x[k];
                let yk = self.g_new[k] - self.g[k];
                self.s[idx][k] = sk;
                self.y[idx][k] = yk;
                sy += sk * yk;
            }
            let yy = dot(&self.y[idx], &self.y[idx]);
            if sy > 1e-12 * yy.max(1e-300) && sy > 0.0 {
                self.rho[idx] = 1.0 / sy;
                self.head = (self.head + 1) % m;
                self.stored = (self.stored + 1).min(m);
            }
            let small = (f - f_new).abs() <= settings.f_tol * f.abs().max(1.0);
            x.copy_from_slice(&self.x_new);
            std::mem::swap(&mut self.g, &mut self.g_new);
            f = f_new;
            if small {
                return BoxResult {
                    f,
                    iterations,
                    stop: BoxStop::Converged,
                };
            }
        }
    }
}

//! The fallback's solver: an augmented Lagrangian on the constraint rows whose inner
//! problem (smooth, with the acceleration box) is minimised by block-coordinate projected
//! Newton, one group of vehicles at a time.
//!
//! Why this structure: with the priority order, every row is a vehicle's own (speed
//! limits, "past"/"before"/"can stop" conditions) or ties a follower to its leader (car
//! following, on an approach lane or after a merge), and each pair's risk depends on the
//! yielding vehicle alone. So the only coupling between vehicles is car following, and a
//! group is a connected set of vehicles tied by car-following rows (mostly one or two
//! vehicles): a follower and its leader must move together, or coordinate descent stalls
//! at a point where neither can improve alone. Groups are swept in priority order (then
//! back), each seeing the latest plans of the others. Each group is small enough for an
//! exact Newton step: its Hessian is the constant quadratic part
//! `2 w_a I + 2 w_v sum_t V_t V_t^T` per vehicle, plus the positive part of the risk's
//! curvature, plus `rho q q^T` for every active row (its gradient `q`), plus the curvature
//! of the convex stopping rows. Box bounds are handled by Bertsekas' projected Newton
//! (variables at a bound whose gradient points out are held; Armijo search along the
//! projection arc). The clock is checked before every group iteration.
//!
//! Outer loop as in [`super::auglag`]: `mu <- max(0, mu + rho g)`, `rho` tenfold when the
//! violation did not fall to a quarter; warm multipliers and penalty from the last cycle.

use super::auglag::{warm_multipliers, SolveOutcome, FEASIBILITY_TOL};
use super::clock::Deadline;
use super::problem::{Prediction, Problem, Row};
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};

const RHO_START: f64 = 1e4;
const RHO_MAX: f64 = 1e6;
/// Highest penalty a warm start begins with.
const RHO_WARM_MAX: f64 = 1e5;
const MAX_OUTER: usize = 12;
const MAX_SWEEPS: usize = 10;
const MAX_BLOCK_ITERATIONS: usize = 12;
/// Violation (m or m/s) at which the outer loop counts as converged.
const TARGET_VIOLATION: f64 = 1e-4;
const ARMIJO_C1: f64 = 1e-4;
/// A car-following row within this much (m) of binding at the warm start, or with a
/// positive multiplier, puts its two vehicles in one group.
const NEAR_ACTIVE_M: f64 = 0.3;
/// Largest distance to a bound (m/s^2) at which a variable pushed against it is held.
const EPS_ACTIVE_MPS2: f64 = 0.1;
/// Sweeps stop when no acceleration moved by more than this (m/s^2); the first outer
/// round stops at 100 times this, each further round at a tenth of the last.
const SWEEP_TOL_MPS2: f64 = 1e-4;

/// Per-problem tables and buffers, kept between solves.
#[derive(Debug, Clone, Default)]
pub struct BlockNewton {
    t_n: usize,
    /// `P[t][k] = d s(t) / d a(k)` for `t = 1..=T` (row `t - 1`), T x T.
    p: Vec<f64>,
    /// Constant per-vehicle Hessian of the quadratic cost, T x T.
    q: Vec<f64>,
    /// Groups of vehicles tied by car following, members in priority order.
    groups: Vec<Vec<usize>>,
    /// Groups in priority order (by their first member).
    group_order: Vec<usize>,
    group_rows: Vec<Vec<usize>>,
    group_risk: Vec<Vec<usize>>,
    mu: Vec<f64>,
    rho: f64,
    pred: Prediction,
    // Group buffers (sized for the largest group).
    g: Vec<f64>,
    h: Vec<f64>,
    d: Vec<f64>,
    xb: Vec<f64>,
    xt: Vec<f64>,
    x0: Vec<f64>,
    gs: Vec<f64>,
    gv: Vec<f64>,
    hs: Vec<f64>,
    free: Vec<bool>,
    chol: Vec<f64>,
    y: Vec<f64>,
    free_idx: Vec<usize>,
    nz: Vec<(usize, f64)>,
    best_x: Vec<f64>,
    last_x: Vec<f64>,
}

impl BlockNewton {
    /// Multipliers of the rows after the last solve (same order as `problem.rows`).
    pub fn multipliers(&self) -> &[f64] {
        &self.mu
    }

    /// Penalty parameter at the end of the last solve.
    pub fn penalty(&self) -> f64 {
        self.rho
    }

    /// The groups of the last solve (vehicle indices).
    pub fn groups(&self) -> &[Vec<usize>] {
        &self.groups
    }

    fn prepare(&mut self, problem: &Problem, order: &[usize]) {
        let t_n = problem.horizon;
        if self.t_n != t_n || self.p.len() != t_n * t_n {
            self.t_n = t_n;
            self.p = vec![0.0; t_n * t_n];
            for t in 1..=t_n {
                for k in 0..t {
                    self.p[(t - 1) * t_n + k] = DT_S * DT_S * (t as f64 - k as f64 - 0.5);
                }
            }
        }
        // 2 w_a I + 2 w_v sum_t V_t V_t^T with V_t[k] = tau for k < t: entry (k, l) has
        // (T - max(k, l)) steps t > max(k, l).
        self.q.clear();
        self.q.resize(t_n * t_n, 0.0);
        for k in 0..t_n {
            for l in 0..t_n {
                let steps = (t_n - k.max(l)) as f64;
                self.q[k * t_n + l] = 2.0 * problem.w_v * DT_S * DT_S * steps;
            }
            self.q[k * t_n + k] += 2.0 * problem.w_a;
        }
        self.regroup(problem, order);
    }

    /// Groups: connected components of the car-following rows that bind or nearly bind at
    /// the current prediction and multipliers (recomputed every outer round, as rows come
    /// and go with the iterate).
    fn regroup(&mut self, problem: &Problem, order: &[usize]) {
        let t_n = problem.horizon;
        let n = problem.start.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut a: usize) -> usize {
            while parent[a] != a {
                parent[a] = parent[parent[a]];
                a = parent[a];
            }
            a
        }
        for (r, row) in problem.rows.iter().enumerate() {
            if let (a, Some(b)) = row_vehicles(row) {
                // Only rows that bind, or nearly, lock a leader and its follower together.
                let near = self.mu.get(r).is_some_and(|&m| m > 0.0)
                    || problem.row(row, &self.pred).value > -NEAR_ACTIVE_M;
                if near {
                    let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                    parent[ra] = rb;
                }
            }
        }
        let position: Vec<usize> = {
            let mut pos = vec![usize::MAX; n];
            for (k, &i) in order.iter().enumerate() {
                if i < n {
                    pos[i] = k;
                }
            }
            pos
        };
        let mut group_of = vec![usize::MAX; n];
        self.groups.clear();
        let mut by_priority: Vec<usize> = (0..n).collect();
        by_priority.sort_by_key(|&i| (position[i], i));
        for &i in &by_priority {
            let root = find(&mut parent, i);
            if group_of[root] == usize::MAX {
                group_of[root] = self.groups.len();
                self.groups.push(Vec::new());
            }
            let g = group_of[root];
            group_of[i] = g;
            self.groups[g].push(i);
        }
        self.group_order.clear();
        self.group_order.extend(0..self.groups.len());
        let ng = self.groups.len();
        self.group_rows.resize(ng, Vec::new());
        self.group_rows.truncate(ng);
        self.group_rows.iter_mut().for_each(Vec::clear);
        self.group_risk.resize(ng, Vec::new());
        self.group_risk.truncate(ng);
        self.group_risk.iter_mut().for_each(Vec::clear);
        for (r, row) in problem.rows.iter().enumerate() {
            let (a, b) = row_vehicles(row);
            self.group_rows[group_of[a]].push(r);
            if let Some(b) = b {
                if group_of[b] != group_of[a] {
                    self.group_rows[group_of[b]].push(r);
                }
            }
        }
        for (k, pair) in problem.risk_pairs.iter().enumerate() {
            let gj = group_of[pair.j];
            self.group_risk[gj].push(k);
            if pair.fixed_i.is_none() && group_of[pair.i] != gj {
                self.group_risk[group_of[pair.i]].push(k);
            }
        }
        let largest = self.groups.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let nv = largest * t_n;
        for buf in [
            &mut self.g,
            &mut self.d,
            &mut self.xb,
            &mut self.xt,
            &mut self.x0,
            &mut self.y,
        ] {
            buf.resize(nv, 0.0);
        }
        for buf in [&mut self.gs, &mut self.gv, &mut self.hs] {
            buf.resize(largest * (t_n + 1), 0.0);
        }
        self.free.resize(nv, true);
        self.h.resize(nv * nv, 0.0);
        self.chol.resize(nv * nv, 0.0);
    }

    /// Solves `problem` from `x`, writing the result (clamped by the prior model) into
    /// `x`. `initial_mu` / `initial_rho` warm-start the multipliers and the penalty;
    /// `order` is the priority order of the vehicles; `tolerance` bounds the projected
    /// gradient of a group (per acceleration) at convergence.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        initial_mu: &[f64],
        initial_rho: Option<f64>,
        order: &[usize],
        tolerance: f64,
        max_iterations: u32,
        deadline: &Deadline<'_>,
    ) -> SolveOutcome {
        let n = problem.start.len();
        let t_n = problem.horizon;
        for v in x.iter_mut() {
            *v = if v.is_finite() {
                v.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
            } else {
                0.0
            };
        }
        warm_multipliers(initial_mu, problem.rows.len(), &mut self.mu);
        self.rho = initial_rho
            .filter(|r| r.is_finite() && *r > 0.0)
            .unwrap_or(RHO_START)
            .clamp(RHO_START, RHO_WARM_MAX);
        let len = n * (t_n + 1);
        self.pred.s_m.resize(len, 0.0);
        self.pred.v_mps.resize(len, 0.0);
        problem.predict(x, &mut self.pred);
        self.prepare(problem, order);
        self.best_x.clear();
        self.best_x.extend_from_slice(x);
        let mut best = judge(problem, &self.pred, x);
        let mut iterations = 0u32;
        let mut exhausted = false;
        let mut prev_violation = f64::INFINITY;
        let mut sweep_tol = 100.0 * SWEEP_TOL_MPS2;
        'outer: for round in 0..MAX_OUTER {
            if round > 0 {
                self.regroup(problem, order);
            }
            let ng = self.groups.len();
            for sweep in 0..MAX_SWEEPS {
                let mut moved = 0.0f64;
                // Symmetric Gauss-Seidel: priority order, then back.
                for idx in 0..ng {
                    let g = if sweep % 2 == 0 {
                        self.group_order[idx]
                    } else {
                        self.group_order[ng - 1 - idx]
                    };
                    if deadline.expired() {
                        exhausted = true;
                        break 'outer;
                    }
                    let (step, its) = self.block(problem, x, g, tolerance, deadline);
                    iterations += its;
                    moved = moved.max(step);
                }
                let (f, v) = judge(problem, &self.pred, x);
                if better(f, v, best) {
                    best = (f, v);
                    self.best_x.copy_from_slice(x);
                }
                if moved < sweep_tol || iterations >= max_iterations {
                    break;
                }
            }
            let mut violation = 0.0f64;
            for (row, mu) in problem.rows.iter().zip(self.mu.iter_mut()) {
                let g = problem.row(row, &self.pred).value;
                violation = violation.max(g);
                *mu = (*mu + self.rho * g).max(0.0);
            }
            // Done when converged, or acceptable and no longer falling (a row left a
            // little infeasible by noise, e.g. a commitment a vehicle at full speed misses
            // by a centimetre, cannot be fixed by more iterations).
            let stalled = violation <= FEASIBILITY_TOL && violation > 0.9 * prev_violation;
            if violation <= TARGET_VIOLATION || stalled || iterations >= max_iterations {
                break;
            }
            // A stiffer penalty while the violation falls too slowly, up to RHO_MAX: beyond
            // it, rows left a little infeasible by noise make the inner problem too stiff
            // for the line search at the kinks of max(0, .)^2.
            if violation > 0.25 * prev_violation {
                self.rho = (self.rho * 10.0).min(RHO_MAX);
            }
            prev_violation = violation;
            sweep_tol = (0.1 * sweep_tol).max(SWEEP_TOL_MPS2);
        }
        // The last iterate against the best seen, each as the vehicles would drive it.
        problem.clamp_to_prior(x);
        problem.predict(x, &mut self.pred);
        let (mut f, mut v) = judge(problem, &self.pred, x);
        self.last_x.clear();
        self.last_x.extend_from_slice(&self.best_x);
        problem.clamp_to_prior(&mut self.last_x);
        problem.predict(&self.last_x, &mut self.pred);
        let (fb, vb) = judge(problem, &self.pred, &self.last_x);
        // A converged last iterate stands; otherwise the better of the two.
        if v > TARGET_VIOLATION && better(fb, vb, (f, v)) {
            x.copy_from_slice(&self.last_x);
            (f, v) = (fb, vb);
        }
        SolveOutcome {
            iterations,
            budget_exhausted: exhausted,
            objective: f,
            max_violation: v,
        }
    }

    /// Projected Newton on group `g`; returns the largest change of an acceleration and
    /// the iterations used. `self.pred` is kept current.
    fn block(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        g: usize,
        tolerance: f64,
        deadline: &Deadline<'_>,
    ) -> (f64, u32) {
        let t_n = self.t_n;
        let m = self.groups[g].len();
        let nv = m * t_n;
        for a in 0..m {
            let i = self.groups[g][a];
            self.xb[a * t_n..(a + 1) * t_n].copy_from_slice(&x[i * t_n..(i + 1) * t_n]);
        }
        self.x0[..nv].copy_from_slice(&self.xb[..nv]);
        let mut its = 0;
        let mut value = self.block_value(problem, g);
        for _ in 0..MAX_BLOCK_ITERATIONS {
            if deadline.expired() {
                break;
            }
            its += 1;
            self.block_derivatives(problem, g);
            // Projected-gradient test, then Bertsekas' epsilon-active set: variables within
            // epsilon of a bound that the gradient pushes against are held (moved along the
            // scaled gradient, i.e. onto the bound), the others take the Newton step.
            let mut pg = 0.0f64;
            for k in 0..nv {
                let a = self.xb[k];
                let step = (a - self.g[k]).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2) - a;
                pg = pg.max(step.abs());
            }
            if pg <= tolerance {
                break;
            }
            let eps = pg.min(EPS_ACTIVE_MPS2);
            for k in 0..nv {
                let (a, gk) = (self.xb[k], self.g[k]);
                let near_lo = a <= -ACCEL_MAX_MPS2 + eps && gk > 0.0;
                let near_hi = a >= ACCEL_MAX_MPS2 - eps && gk < 0.0;
                self.free[k] = !(near_lo || near_hi);
            }
            if !self.newton_direction(nv) {
                // Not positive definite even with damping: steepest descent.
                for k in 0..nv {
                    self.d[k] = if self.free[k] { -self.g[k] } else { 0.0 };
                }
            }
            for k in 0..nv {
                if !self.free[k] {
                    self.d[k] = -self.g[k] / self.h[k * nv + k].max(1e-12);
                }
            }
            // Armijo along the projection arc.
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                if deadline.expired() {
                    break;
                }
                let mut decrease = 0.0;
                for k in 0..nv {
                    self.xt[k] =
                        (self.xb[k] + alpha * self.d[k]).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2);
                    decrease += self.g[k] * (self.xt[k] - self.xb[k]);
                }
                self.set_group(problem, g, true);
                let trial = self.block_value(problem, g);
                if trial.is_finite() && trial <= value + ARMIJO_C1 * decrease {
                    value = trial;
                    std::mem::swap(&mut self.xb, &mut self.xt);
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                self.set_group(problem, g, false);
                break;
            }
        }
        for a in 0..m {
            let i = self.groups[g][a];
            x[i * t_n..(i + 1) * t_n].copy_from_slice(&self.xb[a * t_n..(a + 1) * t_n]);
        }
        self.set_group(problem, g, false);
        let moved = self.xb[..nv]
            .iter()
            .zip(&self.x0[..nv])
            .fold(0.0f64, |mx, (a, b)| mx.max((a - b).abs()));
        (moved, its)
    }

    /// Writes the trajectories of group `g` for `xt` (trial) or `xb` into the prediction.
    fn set_group(&mut self, problem: &Problem, g: usize, trial: bool) {
        let t_n = self.t_n;
        for a in 0..self.groups[g].len() {
            let i = self.groups[g][a];
            let v0 = problem.start[i];
            let base = problem.at(i, 0);
            let (mut s, mut v) = (v0.s_m, v0.speed_mps);
            for k in 0..t_n {
                let acc = if trial {
                    self.xt[a * t_n + k]
                } else {
                    self.xb[a * t_n + k]
                };
                s += DT_S * v + 0.5 * DT_S * DT_S * acc;
                v += DT_S * acc;
                self.pred.s_m[base + k + 1] = s;
                self.pred.v_mps[base + k + 1] = v;
            }
        }
    }

    /// The part of the augmented Lagrangian that depends on group `g`, at the current
    /// prediction (the acceleration term is read off the predicted speeds, `a = dv / tau`,
    /// so that it matches whichever vector produced the prediction).
    fn block_value(&self, problem: &Problem, g: usize) -> f64 {
        let t_n = self.t_n;
        let mut f = 0.0;
        for &i in &self.groups[g] {
            let base = problem.at(i, 0);
            let mut v_prev = self.pred.v_mps[base];
            for k in 0..t_n {
                let v = self.pred.v_mps[base + k + 1];
                let dv = v - problem.v_d_mps;
                let a = (v - v_prev) / DT_S;
                f += problem.w_v * dv * dv + problem.w_a * a * a;
                v_prev = v;
            }
            if problem.progress_weight != 0.0 {
                let idx = base + t_n;
                f -= problem.progress_weight
                    * (self.pred.s_m[idx] + problem.progress_lookahead_s * self.pred.v_mps[idx]);
            }
        }
        for &k in &self.group_risk[g] {
            f += problem.pair_risk(&problem.risk_pairs[k], &self.pred, None);
        }
        let inv = 1.0 / (2.0 * self.rho);
        for &r in &self.group_rows[g] {
            let gr = problem.row(&problem.rows[r], &self.pred).value;
            let mu = self.mu[r];
            let shifted = mu + self.rho * gr;
            f += if shifted > 0.0 {
                (shifted * shifted - mu * mu) * inv
            } else {
                -mu * mu * inv
            };
        }
        f
    }

    /// Gradient `self.g` and Hessian `self.h` of group `g` at `self.xb` (prediction
    /// current).
    fn block_derivatives(&mut self, problem: &Problem, g: usize) {
        let t_n = self.t_n;
        let m = self.groups[g].len();
        let nv = m * t_n;
        let stride = t_n + 1;
        self.gs[..m * stride].iter_mut().for_each(|v| *v = 0.0);
        self.gv[..m * stride].iter_mut().for_each(|v| *v = 0.0);
        self.hs[..m * stride].iter_mut().for_each(|v| *v = 0.0);
        self.h[..nv * nv].iter_mut().for_each(|v| *v = 0.0);
        for a in 0..m {
            let i = self.groups[g][a];
            let base = problem.at(i, 0);
            for t in 1..=t_n {
                self.gv[a * stride + t] +=
                    2.0 * problem.w_v * (self.pred.v_mps[base + t] - problem.v_d_mps);
            }
            if problem.progress_weight != 0.0 {
                self.gs[a * stride + t_n] -= problem.progress_weight;
                self.gv[a * stride + t_n] -= problem.progress_weight * problem.progress_lookahead_s;
            }
            for k in 0..t_n {
                for l in 0..t_n {
                    self.h[(a * t_n + k) * nv + a * t_n + l] = self.q[k * t_n + l];
                }
            }
        }
        for idx in 0..self.group_risk[g].len() {
            let pair = &problem.risk_pairs[self.group_risk[g][idx]];
            for a in 0..m {
                let i = self.groups[g][a];
                let depends = i == pair.j || (i == pair.i && pair.fixed_i.is_none());
                if depends {
                    let (gs, hs) = (
                        &mut self.gs[a * stride..(a + 1) * stride],
                        &mut self.hs[a * stride..(a + 1) * stride],
                    );
                    problem.pair_risk(pair, &self.pred, Some((i, gs, hs)));
                }
            }
        }
        // Rows: gradient into gs/gv, rho q q^T and the stopping rows' curvature into h.
        for idx in 0..self.group_rows[g].len() {
            let r = self.group_rows[g][idx];
            let row = &problem.rows[r];
            let rv = problem.row(row, &self.pred);
            let shifted = self.mu[r] + self.rho * rv.value;
            if shifted <= 0.0 {
                continue;
            }
            // The row's gradient q is non-zero on the first t entries of at most two
            // members: collect those indices and update h on them only.
            self.nz.clear();
            for p in &rv.partials[..rv.len] {
                let Some(a) = self.groups[g].iter().position(|&i| i == p.i) else {
                    continue;
                };
                self.gs[a * stride + p.t] += shifted * p.ds;
                self.gv[a * stride + p.t] += shifted * p.dv;
                for k in 0..p.t {
                    let idx = a * t_n + k;
                    let value = p.ds * self.p[(p.t - 1) * t_n + k] + p.dv * DT_S;
                    match self.nz.iter_mut().find(|(j, _)| *j == idx) {
                        Some((_, q)) => *q += value,
                        None => self.nz.push((idx, value)),
                    }
                }
            }
            for &(k, qk) in &self.nz {
                let rq = self.rho * qk;
                for &(l, ql) in &self.nz {
                    self.h[k * nv + l] += rq * ql;
                }
            }
            if let Some((i, c)) = quadratic_curvature(row, &self.pred, problem) {
                if let Some(a) = self.groups[g].iter().position(|&v| v == i) {
                    // d^2/da^2 of v(T)^2 / (2b): (1/b) V_T V_T^T with V_T[k] = tau.
                    let add = shifted * c * DT_S * DT_S;
                    for k in 0..t_n {
                        for l in 0..t_n {
                            self.h[(a * t_n + k) * nv + a * t_n + l] += add;
                        }
                    }
                }
            }
        }
        for a in 0..m {
            // Gradient through the dynamics (single-vehicle adjoint) and the direct term.
            let (mut sum_s, mut moment_s, mut sum_v) = (0.0, 0.0, 0.0);
            for k in (0..t_n).rev() {
                let gs1 = self.gs[a * stride + k + 1];
                moment_s += sum_s + 0.5 * gs1;
                sum_s += gs1;
                sum_v += self.gv[a * stride + k + 1];
                self.g[a * t_n + k] = DT_S * sum_v
                    + DT_S * DT_S * moment_s
                    + 2.0 * problem.w_a * self.xb[a * t_n + k];
            }
            // Risk curvature in s(t): hs[t] P_t P_t^T.
            for t in 1..=t_n {
                let c = self.hs[a * stride + t];
                if c <= 0.0 {
                    continue;
                }
                let row = (t - 1) * t_n;
                for k in 0..t {
                    let pk = c * self.p[row + k];
                    for l in 0..t {
                        self.h[(a * t_n + k) * nv + a * t_n + l] += pk * self.p[row + l];
                    }
                }
            }
        }
    }

    /// Newton direction on the free variables (`h_FF d_F = -g_F`, `d` = 0 elsewhere) by
    /// Cholesky, with growing diagonal damping if needed. False if that fails.
    fn newton_direction(&mut self, nv: usize) -> bool {
        self.free_idx.clear();
        self.free_idx.extend((0..nv).filter(|&k| self.free[k]));
        let m = self.free_idx.len();
        self.d[..nv].iter_mut().for_each(|v| *v = 0.0);
        if m == 0 {
            return true;
        }
        let diag_max = self
            .free_idx
            .iter()
            .map(|&k| self.h[k * nv + k].abs())
            .fold(1.0, f64::max);
        let mut damping = 0.0;
        for _ in 0..8 {
            for a in 0..m {
                let ka = self.free_idx[a];
                for b in 0..=a {
                    self.chol[a * m + b] = self.h[ka * nv + self.free_idx[b]];
                }
                self.chol[a * m + a] += damping;
            }
            if cholesky_in_place(&mut self.chol[..m * m], m) {
                for a in 0..m {
                    let mut sum = -self.g[self.free_idx[a]];
                    for b in 0..a {
                        sum -= self.chol[a * m + b] * self.y[b];
                    }
                    self.y[a] = sum / self.chol[a * m + a];
                }
                for a in (0..m).rev() {
                    let mut sum = self.y[a];
                    for b in a + 1..m {
                        sum -= self.chol[b * m + a] * self.y[b];
                    }
                    self.y[a] = sum / self.chol[a * m + a];
                }
                for a in 0..m {
                    self.d[self.free_idx[a]] = self.y[a];
                }
                return true;
            }
            damping = if damping == 0.0 {
                1e-8 * diag_max
            } else {
                damping * 100.0
            };
        }
        false
    }
}

/// The vehicles a row concerns.
fn row_vehicles(row: &Row) -> (usize, Option<usize>) {
    match *row {
        Row::SpeedMax { i, .. }
        | Row::SpeedMin { i, .. }
        | Row::Past { i, .. }
        | Row::Before { i, .. }
        | Row::StopBefore { i, .. } => (i, None),
        Row::Follow { lead, follow, .. } | Row::FollowStop { lead, follow, .. } => {
            (follow, Some(lead))
        }
    }
}

/// The vehicle and `d^2 g / d v(T)^2` of a stopping row (`None` for affine rows).
fn quadratic_curvature(row: &Row, pred: &Prediction, problem: &Problem) -> Option<(usize, f64)> {
    match *row {
        Row::StopBefore {
            i, t, decel_mps2, ..
        } if pred.v_mps[problem.at(i, t)] > 0.0 => Some((i, 1.0 / decel_mps2)),
        Row::FollowStop {
            follow,
            t,
            decel_mps2,
            ..
        } if pred.v_mps[problem.at(follow, t)] > 0.0 => Some((follow, 1.0 / decel_mps2)),
        _ => None,
    }
}

/// Cost and largest violation (>= 0) at the prediction of `x`.
fn judge(problem: &Problem, pred: &Prediction, x: &[f64]) -> (f64, f64) {
    let f = problem.cost(x, pred, None);
    let v = problem
        .rows
        .iter()
        .map(|r| problem.row(r, pred).value)
        .fold(0.0, f64::max);
    (f, v)
}

/// Feasible (within [`FEASIBILITY_TOL`]) beats infeasible; then lower cost, or lower
/// violation among infeasible points.
fn better(f: f64, v: f64, than: (f64, f64)) -> bool {
    if !f.is_finite() || !v.is_finite() {
        return false;
    }
    match (v <= FEASIBILITY_TOL, than.1 <= FEASIBILITY_TOL) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => f < than.0,
        (false, false) => v < than.1,
    }
}

/// In-place Cholesky of a symmetric `m x m` matrix (lower triangle `L`, row-major);
/// false if not positive definite.
fn cholesky_in_place(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let d = a[j * m + j] - dot4(&a[j * m..j * m + j], &a[j * m..j * m + j]);
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let (upper, lower) = a.split_at_mut(i * m);
            let row_j = &upper[j * m..j * m + j];
            let s = lower[j] - dot4(&lower[..j], row_j);
            lower[j] = s / d;
        }
    }
    true
}

/// Dot product with four independent accumulators (the one-accumulator loop is bound by
/// the latency of the additions).
#[inline]
fn dot4(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (mut s0, mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0, 0.0);
    let chunks = n / 4;
    for c in 0..chunks {
        let k = 4 * c;
        s0 += x[k] * y[k];
        s1 += x[k + 1] * y[k + 1];
        s2 += x[k + 2] * y[k + 2];
        s3 += x[k + 3] * y[k + 3];
    }
    for k in 4 * chunks..n {
        s0 += x[k] * y[k];
    }
    (s0 + s1) + (s2 + s3)
}

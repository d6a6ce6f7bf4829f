//! The fallback's inner solver: block-coordinate projected Newton on the augmented
//! Lagrangian of one outer round ([`super::outer`]), one group of vehicles at a time.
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
//! projection arc). The clock is checked before every group iteration. Groups are formed
//! again at the start of every outer round, as rows come and go with the iterate.

use super::best::BestIterate;
use super::cholesky::cholesky_in_place;
use super::judge;
use super::outer::{InnerResult, InnerSolver, InnerStop, Subproblem};
use crate::control::vics::clock::Deadline;
use crate::control::vics::problem::{Prediction, Problem, Row};
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};

/// Most sweeps over the groups in one outer round.
const MAX_SWEEPS: usize = 10;
/// Most Newton iterations on one group in one sweep.
const MAX_BLOCK_ITERATIONS: usize = 12;
/// Sufficient-decrease constant of the Armijo search.
const ARMIJO_C1: f64 = 1e-4;
/// A car-following row within this much (m) of binding at the warm start, or with a
/// positive multiplier, puts its two vehicles in one group.
const NEAR_ACTIVE_M: f64 = 0.3;
/// Largest distance to a bound (m/s^2) at which a variable pushed against it is held.
const EPS_ACTIVE_MPS2: f64 = 0.1;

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
}

impl BlockNewton {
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

impl InnerSolver for BlockNewton {
    /// Projects `x` into the box (non-finite entries: 0), predicts it and offers it as
    /// the first candidate of the best iterate.
    fn begin(&mut self, problem: &Problem, x: &mut [f64], best: &mut BestIterate) {
        for v in x.iter_mut() {
            *v = if v.is_finite() {
                v.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
            } else {
                0.0
            };
        }
        let len = problem.start.len() * (problem.horizon + 1);
        self.pred.s_m.resize(len, 0.0);
        self.pred.v_mps.resize(len, 0.0);
        problem.predict(x, &mut self.pred);
        let (f, v) = judge(problem, &self.pred, x);
        best.offer(f, v, x);
    }

    /// Symmetric Gauss-Seidel sweeps over the groups (priority order, then back) until no
    /// acceleration moves by more than the round's tolerance; each sweep's point is offered
    /// to `best`.
    fn minimize(
        &mut self,
        problem: &Problem,
        x: &mut [f64],
        sub: &Subproblem<'_>,
        best: &mut BestIterate,
        deadline: &Deadline<'_>,
    ) -> InnerResult {
        self.mu.clear();
        self.mu.extend_from_slice(sub.mu);
        self.rho = sub.rho;
        if sub.round == 0 {
            self.prepare(problem, &problem.order);
        } else {
            self.regroup(problem, &problem.order);
        }
        let ng = self.groups.len();
        let mut iterations = 0u32;
        for sweep in 0..MAX_SWEEPS {
            let mut moved = 0.0f64;
            for idx in 0..ng {
                let g = if sweep % 2 == 0 {
                    self.group_order[idx]
                } else {
                    self.group_order[ng - 1 - idx]
                };
                if deadline.expired() {
                    return InnerResult {
                        iterations,
                        stop: InnerStop::Deadline,
                    };
                }
                let (step, its) = self.block(problem, x, g, sub.final_tolerance, deadline);
                iterations += its;
                moved = moved.max(step);
            }
            let (f, v) = judge(problem, &self.pred, x);
            best.offer(f, v, x);
            if moved < sub.tolerance {
                return InnerResult {
                    iterations,
                    stop: InnerStop::Converged,
                };
            }
            if iterations >= sub.max_iterations {
                break;
            }
        }
        InnerResult {
            iterations,
            stop: InnerStop::IterationLimit,
        }
    }
}
